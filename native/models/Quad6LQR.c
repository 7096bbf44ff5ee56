/* Quad6LQR - Islam et al.'s LQR for the 6-DOF quadrotor, sampled every Ts and held.
 * Mirrors controller_fmu/quad6.py (Quad6LQR.step, ReferenceFeedforward, SampledController)
 * and the shell fmu_support/quad6_controller_shell.py:
 *   u = u_ss - K (y - x_ref),   x_ref from [x_ref, y_ref, z_ref, psi_ref] with differentiated rates
 * K @ v is summed in the order of controller_fmu.lqg.matvec (sequential per row). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "Quad6LQR.h"
#include "ctlshell.h"
#include "qjson.h"

const size_t QF_DATA_SIZE = sizeof(ModelData);

#define DESIGN_FILE "quad6_lqr_design.json"

void qf_set_start_values(void *data) {
    ModelData *d = (ModelData *)data;
    d->x_meas = d->y_meas = d->z_meas = d->xdot_meas = d->ydot_meas = d->zdot_meas = 0.0;
    d->phi_meas = d->theta_meas = d->psi_meas = d->p_meas = d->q_meas = d->r_meas = 0.0;
    d->z_meas = 1.0;
    d->x_ref = 0.0; d->y_ref = 0.0; d->z_ref = 1.0; d->psi_ref = 0.0;
    d->U1 = d->U2 = d->U3 = d->U4 = 0.0;
    d->feedforward = 1;
    d->ready = 0;
}

/* Quad6LQRDesign.from_dict: K (48 numbers), u_ss (4), Ts */
static int read_design(ModelData *d, const qf_env *env, char *err, size_t n) {
    char e[512];
    char *text = qf6_read_resource(env->resource_dir, DESIGN_FILE, e, sizeof e);
    if (!text) { snprintf(err, n, "cannot read the design: %s", e); return -1; }
    qj_value root;
    int rc = qj_parse(text, &root, e, sizeof e);
    free(text);
    if (rc) { snprintf(err, n, "cannot read the design: %s: %s", DESIGN_FILE, e); return -1; }
    const qj_value *K = qj_get(&root, "K"), *u = qj_get(&root, "u_ss"), *Ts = qj_get(&root, "Ts");
    rc = -1;
    if (!K || !u || !Ts) snprintf(err, n, "design %s: needs K, u_ss and Ts", DESIGN_FILE);
    else if (qj_read_doubles(K, d->K, 48, e, sizeof e)) snprintf(err, n, "design K (4 x 12): %s", e);
    else if (qj_read_doubles(u, d->u_ss, 4, e, sizeof e)) snprintf(err, n, "design u_ss (4): %s", e);
    else if (Ts->kind != QJ_NUMBER || !(Ts->number > 0.0)) snprintf(err, n, "design Ts must be a number > 0");
    else { d->Ts = Ts->number; rc = 0; }
    qj_free(&root);
    return rc;
}

static void publish(ModelData *d) {
    d->U1 = d->sampled.u[0]; d->U2 = d->sampled.u[1]; d->U3 = d->sampled.u[2]; d->U4 = d->sampled.u[3];
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env) {
    ModelData *d = (ModelData *)data;
    char err[1024];
    d->ready = 0;
    if (read_design(d, env, err, sizeof err)) {
        env->log(env, QF_ERROR, "%s", err);
        return QF_ERROR;
    }
    qf6_ref_ff_init(&d->ref, d->Ts, d->feedforward);              /* Quad6LQR(design, feedforward) */
    qf6_sampled_init(&d->sampled, d->Ts, d->u_ss, start_time);    /* SampledController(law, Ts, u_ss, t0) */
    publish(d);
    d->ready = 1;
    return QF_OK;
}

/* Quad6LQR.step: u = u_ss - K @ (y - ref(r)) */
static void law_step(ModelData *d, const double y[12], const double r[4], double u[4]) {
    double xr[12], v[12], Kv[4];
    qf6_ref_ff_call(&d->ref, r, xr);
    for (int i = 0; i < 12; i++) v[i] = y[i] - xr[i];
    qf6_matvec(d->K, 4, 12, v, Kv);
    for (int j = 0; j < 4; j++) u[j] = d->u_ss[j] - Kv[j];
}

static qf_status sample_step(void *data, double t, double h, const qf_env *env) {
    ModelData *d = (ModelData *)data;
    (void)h;  /* one sample step: qf_ctl_multi_step checked h */
    const double y[12] = {d->x_meas, d->y_meas, d->z_meas, d->xdot_meas, d->ydot_meas, d->zdot_meas,
                          d->phi_meas, d->theta_meas, d->psi_meas, d->p_meas, d->q_meas, d->r_meas};
    const double r[4] = {d->x_ref, d->y_ref, d->z_ref, d->psi_ref};
    if (qf6_sampled_due(&d->sampled, t)) {
        double u[4];
        d->sampled.started = 1;  /* bumpless_start: nothing to initialise (no integrator) */
        law_step(d, y, r, u);
        if (qf6_sampled_commit(&d->sampled, t, u, env) != QF_OK) return QF_ERROR;
    }
    publish(d);
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env) {
    const ModelData *d = (const ModelData *)data;
    return qf_ctl_multi_step(sample_step, data, d->ready, d->sampled.Ts, t, h, env);
}
