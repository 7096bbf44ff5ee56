/* MbBlocker: a doStep that blocks (masterbench case timeout). */
#ifndef MBBLOCKER_H
#define MBBLOCKER_H

typedef struct {
    double block_at, block_seconds;  /* parameters */
    double y;                        /* output: time, depends on no input */
    int blocked;                     /* has blocked once */
} ModelData;

#endif
