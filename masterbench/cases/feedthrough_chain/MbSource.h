/* MbSource: y = b + a sin(w t), no inputs (masterbench case feedthrough-chain). */
#ifndef MBSOURCE_H
#define MBSOURCE_H

typedef struct {
    double b, a, w;  /* parameters */
    double y;        /* output, depends on no input */
} ModelData;

#endif
