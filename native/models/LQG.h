/* LQG - ModelData of the testbed LQG servo (controller_fmu/testbed_lqg.py). */
#ifndef LQG_H
#define LQG_H
#include "ctlshell.h"

#define LQG_NX_MAX 16   /* estimator states (the shipped design has 10) */
#define LQG_NU 4        /* Vf, Vr, Vl, Vb */
#define LQG_NY 3        /* pitch, roll, yaw */
#define LQG_NR_MAX 3    /* tracked outputs */

typedef struct {
    /* FMU variables (names as in the pythonfmu twin) */
    double pitch, roll, yaw, pitch_ref, roll_ref, yaw_ref;   /* inputs [deg] */
    double Vf, Vr, Vl, Vb;                                   /* outputs [V] */
    double u_start_Vf, u_start_Vr, u_start_Vl, u_start_Vb;   /* parameters [V] */
    int dof;                                                 /* parameter: 1 or 2 */
    /* LQGDesign designs[str(dof)] (resource testbed_lqg_designs.json) */
    int nx, nr;
    int design_dof;        /* the design's own dof (1: ym = -(r - y), 2: ym = y) */
    int current;           /* estimator: 1 "current" (xhat[n|n]), 0 "delayed" */
    double Ts;
    double Ad[LQG_NX_MAX][LQG_NX_MAX], Bd[LQG_NX_MAX][LQG_NU], C[LQG_NY][LQG_NX_MAX];
    double Kx[LQG_NU][LQG_NX_MAX], Ki[LQG_NU][LQG_NR_MAX];
    double L[LQG_NX_MAX][LQG_NY], M[LQG_NX_MAX][LQG_NY], Cr[LQG_NR_MAX][LQG_NY];
    double y_op[LQG_NY];
    /* TestbedLQGController state */
    double Vmax;
    double u_op[LQG_NU];
    double xhat[LQG_NX_MAX];
    double xi[LQG_NR_MAX];
    double u[LQG_NU];
    /* TestbedControllerShell */
    qf_ctl_clock clock;
} ModelData;

#endif
