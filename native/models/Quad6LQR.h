/* Quad6LQR - native twin of controller_fmu/quad6.py (Quad6LQR in a SampledController) behind
 * fmu_sources/Quad6LQR.py and fmu_support/quad6_controller_shell.py. */
#ifndef QF_QUAD6LQR_H
#define QF_QUAD6LQR_H
#include "qfmu.h"
#include "quad6_util.h"

typedef struct {
    /* inputs: the 12 measured states and the references */
    double x_meas, y_meas, z_meas, xdot_meas, ydot_meas, zdot_meas;
    double phi_meas, theta_meas, psi_meas, p_meas, q_meas, r_meas;
    double x_ref, y_ref, z_ref, psi_ref;
    /* outputs */
    double U1, U2, U3, U4;
    /* parameters */
    int feedforward;
    /* internal: design (resources/quad6_lqr_design.json) and law state */
    int ready;
    double K[4 * 12];   /* row-major 4 x 12 */
    double u_ss[4];
    double Ts;
    qf6_ref_ff ref;     /* ReferenceFeedforward */
    qf6_sampled sampled;
} ModelData;

#endif
