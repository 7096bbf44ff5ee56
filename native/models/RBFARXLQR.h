/* RBFARXLQR - MIMO RBF-ARX model-based global LQR of Wu et al. 2013 (eq. 24-31), the C twin of
 * controller_fmu/rbfarx_lqr.py (RbfArxLQRController) in the shell fmu_sources/RBFARXLQR.py
 * (fmu_support/testbed_controller_shell.py TestbedControllerShell). One ModelData holds a whole instance. */
#ifndef RBFARXLQR_H
#define RBFARXLQR_H

#include "ctlshell.h"
#include "dare.h"   /* native/common/ (on the include path) */

#define RBFARX_MAX_H 8      /* RBF centres per group */
#define RBFARX_MAX_D 3      /* dimension of the model index w */
#define RBFARX_MAX_NY 8     /* AR order */
#define RBFARX_MAX_NU 8     /* input order */
#define RBFARX_MAX_LAG 8    /* n = max(ny, nu + nk - 1): lag states per output */
#define RBFARX_MAX_NX (3 * (RBFARX_MAX_LAG + 1))   /* states, integral states included */
#define RBFARX_P 3          /* outputs pitch, roll, yaw */
#define RBFARX_M 4          /* inputs Vf, Vr, Vl, Vb */

#if RBFARX_MAX_NX > QF_DARE_MAX_N || RBFARX_M > QF_DARE_MAX_M
#error "RBFARXLQR state larger than the DARE solver's limits"
#endif

typedef struct {
    /* ---- FMU variables (names as in the pythonfmu twin) ---- */
    double pitch, roll, yaw;                      /* inputs [deg] */
    double pitch_ref, roll_ref, yaw_ref;          /* inputs [deg] */
    double Vf, Vr, Vl, Vb;                        /* outputs [V] */
    double u_start_Vf, u_start_Vr, u_start_Vl, u_start_Vb;  /* parameters [V] */

    /* ---- design (resources/rbfarx_lqr_design.json: RbfArxLqrDesign) ---- */
    int ny, nu, nk, h, dim_w;
    int w_index[RBFARX_MAX_D];
    double Z_Y[RBFARX_MAX_H][RBFARX_MAX_D], lam_Y[RBFARX_MAX_H][RBFARX_MAX_D];
    double Z_U[RBFARX_MAX_H][RBFARX_MAX_D], lam_U[RBFARX_MAX_H][RBFARX_MAX_D];
    double Cw[RBFARX_MAX_H + 1][RBFARX_P];
    double Aw[RBFARX_MAX_H + 1][RBFARX_MAX_NY][RBFARX_P][RBFARX_P];
    double Bw[RBFARX_MAX_H + 1][RBFARX_MAX_NU][RBFARX_P][RBFARX_M];
    double q_y[RBFARX_P], q_i[RBFARX_P], r[RBFARX_M];
    double Ts, Vmax, ref_tau;
    int fold_dc;
    int n, nx;                                    /* lag states per output, states */
    double Q[RBFARX_MAX_NX * RBFARX_MAX_NX], R[RBFARX_M * RBFARX_M];

    /* ---- shell (TestbedControllerShell): the sample clock; ready = the controller exists ---- */
    qf_ctl_clock clock;

    /* ---- controller state (RbfArxLQRController / IncrementalLQRCore) ---- */
    int have_P;                                   /* solver.P is not None */
    double P[RBFARX_MAX_NX * RBFARX_MAX_NX];
    int have_K;
    double K[RBFARX_M * RBFARX_MAX_NX];
    int have_y;                                   /* y_hist is not None */
    double y_hist[RBFARX_MAX_LAG][RBFARX_P];      /* newest first, n entries */
    double u_hist[RBFARX_MAX_LAG][RBFARX_M];      /* newest first, max(1, n - 1) entries */
    double s[RBFARX_P];                           /* integral states */
    double u[RBFARX_M];                           /* last command */
    int init_integral;
    int have_ref_f;
    double ref_f[RBFARX_P];                       /* prefiltered setpoint */
    int have_steady;                              /* cache of the last setpoint's steady state */
    double steady_key[RBFARX_P], Us[RBFARX_M], C_s[RBFARX_P];
    long n_calls, n_fallback;                     /* DareSolver counters */
    qf_dare_info dare_info;                       /* of the last sample's DARE */
} ModelData;

#endif
