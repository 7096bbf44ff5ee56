/* GainScheduledARX - ModelData of the ARX model-set gain-scheduled LQR
 * (controller_fmu/gain_scheduled_arx.py). */
#ifndef GAINSCHEDULEDARX_H
#define GAINSCHEDULEDARX_H
#include "ctlshell.h"

#define GS_NREG 16                      /* working regions of eq. (15) */
#define GS_N_MAX 8                      /* lag states per output, n = max(ny, nu + nk - 1) */
#define GS_NX_MAX (3 * (GS_N_MAX + 1))  /* state X: 3 (n + 1) */

typedef struct {
    /* FMU variables (names as in the pythonfmu twin) */
    double pitch, roll, yaw, pitch_ref, roll_ref, yaw_ref;   /* inputs [deg] */
    double Vf, Vr, Vl, Vb;                                   /* outputs [V] */
    double region;                                           /* output: active region 1..16 (0 before) */
    double u_start_Vf, u_start_Vr, u_start_Vl, u_start_Vb;   /* parameters [V] */
    double threshold;                                        /* parameter: relay hysteresis [deg] */
    /* GainScheduledDesign (resource gain_scheduled_arx_design.json), per region */
    int n;                                   /* shared lag-state count */
    int ny[GS_NREG], nu[GS_NREG], nk[GS_NREG];
    double F[GS_NREG][GS_N_MAX][3][3];       /* F_k = -A_k (0 beyond ny) */
    double G[GS_NREG][GS_N_MAX][3][4];       /* G_k = B_{k-nk+1} (0 elsewhere) */
    double IA[GS_NREG][3][3];                /* I + sum A_k */
    double Bsum[GS_NREG][3][4];              /* sum B_i */
    double Y0[GS_NREG][3];
    double K[GS_NREG][4][GS_NX_MAX];         /* LQR gain, 4 x 3 (n + 1) */
    double Ts, Vmax, ref_tau;
    /* GainScheduledARXController state */
    int iregion;                             /* self.region (0: not yet chosen) */
    int n_switches;
    int have_y_hist;
    double y_hist[GS_N_MAX][3];              /* newest first, n rows */
    double u_hist[GS_N_MAX][4];              /* newest first, max(1, n - 1) rows */
    double s[3];                             /* integral states */
    double u[4];
    int init_integral;
    int have_ref_f;
    double ref_f[3];
    /* TestbedControllerShell */
    qf_ctl_clock clock;
} ModelData;

#endif
