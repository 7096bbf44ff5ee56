/* MbGain: y = k u + b + a sin(w t), direct feedthrough (masterbench cases
 * algebraic-loop, feedthrough-chain). Fields named as the FMU variables (qfmu.h). */
#ifndef MBGAIN_H
#define MBGAIN_H

typedef struct {
    double k, b, a, w;  /* parameters */
    double u;           /* input */
    double y;           /* output, depends on u */
    double t_now;       /* current communication time */
} ModelData;

#endif
