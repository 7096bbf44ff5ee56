/* MbRamp: y = slope t, asks to end the simulation at t_end (masterbench case terminate). */
#ifndef MBRAMP_H
#define MBRAMP_H

typedef struct {
    double slope, t_end;  /* parameters */
    double y;             /* output, depends on no input */
} ModelData;

#endif
