/* Trajectory - native twin of signals/trajectory.py (Trajectory) behind fmu_sources/Trajectory.py. */
#ifndef QF_TRAJECTORY_H
#define QF_TRAJECTORY_H
#include "qfmu.h"

typedef struct {
    /* outputs */
    double x_ref, y_ref, z_ref, psi_ref;
    /* parameters */
    char kind[QF_STRING_MAX];
    double radius, period, z0, climb_rate, psi;
    int kind_code;  /* 0: use kind; 1 circle, 2 helix (signals/numeric.py) */
    /* internal */
    int ready;
    int helix;   /* kind == "helix" */
} ModelData;

#endif
