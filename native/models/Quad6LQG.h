/* Quad6LQG - native twin of controller_fmu/quad6.py (Quad6LQG on the controller_fmu/lqg.py
 * LQGController, in a SampledController) behind fmu_sources/Quad6LQG.py. */
#ifndef QF_QUAD6LQG_H
#define QF_QUAD6LQG_H
#include "qfmu.h"
#include "quad6_util.h"

#define Q6G_NX 12   /* estimator states */
#define Q6G_NU 4    /* inputs U1..U4 */
#define Q6G_NY 12   /* measured outputs (all states) */
#define Q6G_NR 4    /* tracked outputs x, y, z, psi */

typedef struct {
    /* inputs */
    double x_meas, y_meas, z_meas, xdot_meas, ydot_meas, zdot_meas;
    double phi_meas, theta_meas, psi_meas, p_meas, q_meas, r_meas;
    double x_ref, y_ref, z_ref, psi_ref;
    /* outputs */
    double U1, U2, U3, U4;
    /* parameters */
    int dof;
    char reading[QF_STRING_MAX];
    int feedforward;
    int reading_code;     /* 0: use reading; 1 state_reference, 2 matlab, 3 matlab_qxu_neg (signals/numeric.py) */
    /* internal: the LQGDesign of (reading, dof) from resources/quad6_lqg_designs.json */
    int ready;
    double Ts;
    double Ad[Q6G_NX * Q6G_NX], Bd[Q6G_NX * Q6G_NU], C[Q6G_NY * Q6G_NX], D[Q6G_NY * Q6G_NU];
    double Kx[Q6G_NU * Q6G_NX], Ki[Q6G_NU * Q6G_NR], L[Q6G_NX * Q6G_NY], M[Q6G_NX * Q6G_NY];
    double Cr[Q6G_NR * Q6G_NY], u_op[Q6G_NU], y_op[Q6G_NY];
    int design_dof;       /* the design's dof (1 or 2) */
    int current;          /* estimator "current" (1) or "delayed" (0) */
    int state_ref;        /* reference "state" (1) or "integrator" (0) */
    /* LQGController state */
    double xhat[Q6G_NX];
    double xi[Q6G_NR];
    qf6_ref_ff ref;       /* ReferenceFeedforward */
    qf6_sampled sampled;  /* SampledController */
} ModelData;

#endif
