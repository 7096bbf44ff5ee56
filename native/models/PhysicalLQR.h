/* PhysicalLQR - ModelData of the physical-model LQR (controller_fmu/physical_lqr.py). */
#ifndef PHYSICALLQR_H
#define PHYSICALLQR_H
#include "ctlshell.h"

typedef struct {
    /* FMU variables (names as in the pythonfmu twin) */
    double pitch, roll, yaw, pitch_ref, roll_ref, yaw_ref;   /* inputs [deg] */
    double Vf, Vr, Vl, Vb;                                   /* outputs [V] */
    double u_start_Vf, u_start_Vr, u_start_Vl, u_start_Vb;   /* parameters [V] */
    /* PhysicalLQRDesign (resource physical_lqr_design.json) */
    double K[4][9];
    double Ts, Vmax, rate_filter_tau;
    /* PhysicalLQRController state */
    int have_y_prev;       /* y_prev is not None */
    double y_prev[3];      /* [rad] */
    double rate[3];        /* [rad/s] */
    double z[3];           /* integrators [rad s] */
    double u[4];           /* last command [V] */
    /* TestbedControllerShell */
    qf_ctl_clock clock;
} ModelData;

#endif
