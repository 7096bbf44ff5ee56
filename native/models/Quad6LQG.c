/* Quad6LQG - Islam et al.'s 1-DOF / 2-DOF LQG servo for the 6-DOF quadrotor, sampled every Ts.
 * Mirrors controller_fmu/quad6.py (Quad6LQG: ReferenceFeedforward, bumpless_start) on
 * controller_fmu/lqg.py (LQGController.step) in SampledController, and the shells
 * fmu_sources/Quad6LQG.py, fmu_support/quad6_controller_shell.py. Per sample (delayed estimator):
 *   u    = u_op - Kx (xhat - x_ref) - Ki xi
 *   xhat <- Ad xhat + Bd du + L (ym - C xhat - D du)
 *   xi   <- xi + Ts (r - Cr y)
 * ym = y - y_op (dof 2) or -(r_full - (y - y_op)) (dof 1); x_ref = C^+ r_full (reference
 * "state"; C = I here, so x_ref = r_full) or 0. Every matrix-vector product is summed in the
 * order of controller_fmu.lqg.matvec. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "Quad6LQG.h"
#include "ctlshell.h"
#include "qjson.h"
#include "schedule.h"

const size_t QF_DATA_SIZE = sizeof(ModelData);

#define DESIGN_FILE "quad6_lqg_designs.json"
#define NX Q6G_NX
#define NU Q6G_NU
#define NY Q6G_NY
#define NR Q6G_NR

void qf_set_start_values(void *data) {
    ModelData *d = (ModelData *)data;
    d->x_meas = d->y_meas = d->z_meas = d->xdot_meas = d->ydot_meas = d->zdot_meas = 0.0;
    d->phi_meas = d->theta_meas = d->psi_meas = d->p_meas = d->q_meas = d->r_meas = 0.0;
    d->z_meas = 1.0;
    d->x_ref = 0.0; d->y_ref = 0.0; d->z_ref = 1.0; d->psi_ref = 0.0;
    d->U1 = d->U2 = d->U3 = d->U4 = 0.0;
    d->dof = 2;
    snprintf(d->reading, sizeof d->reading, "state_reference");
    d->feedforward = 1;
    d->reading_code = 0;
    d->ready = 0;
}

static int cmp_str(const void *a, const void *b) { return strcmp(*(const char *const *)a, *(const char *const *)b); }

/* LQGDesign.from_dict and its __post_init__ checks (those that apply to this model) */
static int read_lqg_design(ModelData *d, const qj_value *o, char *err, size_t n) {
    static const struct { const char *name; size_t off; int count; const char *shape; } A[] = {
        {"Ad", offsetof(ModelData, Ad), NX * NX, "12 x 12"}, {"Bd", offsetof(ModelData, Bd), NX * NU, "12 x 4"},
        {"C", offsetof(ModelData, C), NY * NX, "12 x 12"}, {"D", offsetof(ModelData, D), NY * NU, "12 x 4"},
        {"Kx", offsetof(ModelData, Kx), NU * NX, "4 x 12"}, {"Ki", offsetof(ModelData, Ki), NU * NR, "4 x 4"},
        {"L", offsetof(ModelData, L), NX * NY, "12 x 12"}, {"M", offsetof(ModelData, M), NX * NY, "12 x 12"},
        {"Cr", offsetof(ModelData, Cr), NR * NY, "4 x 12"}, {"u_op", offsetof(ModelData, u_op), NU, "4"},
        {"y_op", offsetof(ModelData, y_op), NY, "12"}};
    char e[256];
    if (o->kind != QJ_OBJECT) { snprintf(err, n, "design is not a JSON object"); return -1; }
    for (size_t i = 0; i < sizeof A / sizeof A[0]; i++) {
        const qj_value *v = qj_get(o, A[i].name);
        if (!v) { snprintf(err, n, "design has no %s", A[i].name); return -1; }
        if (qj_read_doubles(v, (double *)((char *)d + A[i].off), (size_t)A[i].count, e, sizeof e)) {
            snprintf(err, n, "design %s (%s, the size this native FMU is built for): %s", A[i].name, A[i].shape, e);
            return -1;
        }
    }
    const qj_value *Ts = qj_get(o, "Ts"), *dof = qj_get(o, "dof"), *est = qj_get(o, "estimator"),
                   *ref = qj_get(o, "reference");
    if (!Ts || Ts->kind != QJ_NUMBER || !(Ts->number > 0.0)) { snprintf(err, n, "design Ts must be > 0"); return -1; }
    if (!dof || dof->kind != QJ_NUMBER || (dof->number != 1.0 && dof->number != 2.0)) {
        snprintf(err, n, "design dof must be 1 or 2");
        return -1;
    }
    if (!est || est->kind != QJ_STRING || (strcmp(est->string, "delayed") && strcmp(est->string, "current"))) {
        snprintf(err, n, "design estimator must be 'delayed' or 'current'");
        return -1;
    }
    if (ref && (ref->kind != QJ_STRING || (strcmp(ref->string, "integrator") && strcmp(ref->string, "state")))) {
        snprintf(err, n, "design reference must be one of ('integrator', 'state')");
        return -1;
    }
    d->Ts = Ts->number;
    d->design_dof = (int)dof->number;
    d->current = strcmp(est->string, "current") == 0;
    d->state_ref = ref && strcmp(ref->string, "state") == 0;
    if (d->state_ref && d->design_dof != 2) {
        snprintf(err, n, "reference='state' is a 2-DOF structure (dof=1 feeds the error to the estimator); use "
                 "reference='integrator' with dof=1");
        return -1;
    }
    if (d->current)
        for (int i = 0; i < NY * NU; i++)
            if (d->D[i] != 0.0) { snprintf(err, n, "estimator='current' needs D = 0 (no algebraic loop)"); return -1; }
    /* C^+ (reference "state") and lstsq(C, ym) (bumpless start) are exact only for C = I: the
     * shipped designs measure every state; anything else is refused, not approximated. */
    for (int i = 0; i < NY; i++)
        for (int j = 0; j < NX; j++)
            if (d->C[i * NX + j] != (i == j ? 1.0 : 0.0)) {
                snprintf(err, n, "design C must be the 12 x 12 identity (full-state measurement) in the "
                         "native Quad6LQG");
                return -1;
            }
    return 0;
}

static int read_design(ModelData *d, const char *reading, const qf_env *env, char *err, size_t n) {
    char e[512];
    char *text = qf6_read_resource(env->resource_dir, DESIGN_FILE, e, sizeof e);
    if (!text) { snprintf(err, n, "cannot read the designs: %s", e); return -1; }
    qj_value root;
    int rc = qj_parse(text, &root, e, sizeof e);
    free(text);
    if (rc) { snprintf(err, n, "cannot read the designs: %s: %s", DESIGN_FILE, e); return -1; }
    rc = -1;
    const qj_value *byreading = root.kind == QJ_OBJECT ? qj_get(&root, reading) : NULL;
    if (root.kind != QJ_OBJECT) {
        snprintf(err, n, "cannot read the designs: %s is not a JSON object", DESIGN_FILE);
    } else if (!byreading) {
        /* f"parameter reading = {reading!r}: expected one of {sorted(designs)}" */
        char rr[QF_STRING_MAX + 16];
        qf6_repr_str(reading, rr, sizeof rr);
        const char **keys = malloc((root.n ? root.n : 1) * sizeof *keys);
        size_t k = (size_t)snprintf(err, n, "parameter reading = %s: expected one of [", rr);
        if (keys) {
            for (size_t i = 0; i < root.n; i++) keys[i] = root.keys[i];
            qsort(keys, root.n, sizeof *keys, cmp_str);
            for (size_t i = 0; i < root.n && k < n; i++) {
                char kr[512];
                qf6_repr_str(keys[i], kr, sizeof kr);
                k += (size_t)snprintf(err + k, n - k, "%s%s", i ? ", " : "", kr);
            }
            free(keys);
        }
        if (k < n) snprintf(err + k, n - k, "]");
    } else if (d->dof != 1 && d->dof != 2) {
        snprintf(err, n, "parameter dof = %d: expected 1 or 2", d->dof);
    } else {
        const qj_value *des = qj_get(byreading, d->dof == 1 ? "1" : "2");
        if (!des) snprintf(err, n, "designs: reading '%s' has no dof %d design", reading, d->dof);
        else rc = read_lqg_design(d, des, err, n);
    }
    qj_free(&root);
    return rc;
}

static void publish(ModelData *d) {
    d->U1 = d->sampled.u[0]; d->U2 = d->sampled.u[1]; d->U3 = d->sampled.u[2]; d->U4 = d->sampled.u[3];
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env) {
    ModelData *d = (ModelData *)data;
    char err[2 * QF_STRING_MAX];
    static const char *const readings[3] = {"state_reference", "matlab", "matlab_qxu_neg"};
    d->ready = 0;
    int code = qf_choice_from_code("reading_code", d->reading_code, readings, 3, "reading", err, sizeof err);
    if (code == -2) {
        env->log(env, QF_ERROR, "%s", err);
        return QF_ERROR;
    }
    if (read_design(d, code >= 0 ? readings[code] : d->reading, env, err, sizeof err)) {
        env->log(env, QF_ERROR, "%s", err);
        return QF_ERROR;
    }
    /* Quad6LQG(design, feedforward): ReferenceFeedforward, LQGController.reset() */
    qf6_ref_ff_init(&d->ref, d->Ts, d->feedforward);
    for (int i = 0; i < NX; i++) d->xhat[i] = 0.0;
    for (int i = 0; i < NR; i++) d->xi[i] = 0.0;
    qf6_sampled_init(&d->sampled, d->Ts, d->u_op, start_time);
    publish(d);
    d->ready = 1;
    return QF_OK;
}

/* controller_fmu.quad6.solve_small: Gaussian elimination with partial pivoting (first largest
 * |pivot|), row operations on [A | b], back substitution; -1 if singular. */
static int solve_small(const double *A, const double *b, int n, double *x) {
    double M[NR][NR + 1];
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < n; j++) M[i][j] = A[i * n + j];
        M[i][n] = b[i];
    }
    for (int k = 0; k < n; k++) {
        int p = k;
        for (int i = k + 1; i < n; i++)
            if (fabs(M[i][k]) > fabs(M[p][k])) p = i;
        if (M[p][k] == 0.0) return -1;
        if (p != k)
            for (int j = 0; j <= n; j++) { double t = M[k][j]; M[k][j] = M[p][j]; M[p][j] = t; }
        for (int i = k + 1; i < n; i++) {
            double f = M[i][k] / M[k][k];
            for (int j = k; j <= n; j++) M[i][j] -= f * M[k][j];
        }
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = M[i][n];
        for (int j = i + 1; j < n; j++) s -= M[i][j] * x[j];
        x[i] = s / M[i][i];
    }
    return 0;
}

/* Quad6LQG.bumpless_start(y0, r0): xhat from the first measurement, integrators at trim */
static int bumpless_start(ModelData *d, const double y0[NY], const double r0[NR]) {
    double dy[NY], Cry[NR], r_dev[NR], e[NY], ym[NY], x_ref[NX], v[NX], Kv[NU], b[NU];
    for (int i = 0; i < NY; i++) dy[i] = y0[i] - d->y_op[i];                 /* dy = y0 - y_op */
    qf6_matvec(d->Cr, NR, NY, d->y_op, Cry);
    for (int k = 0; k < NR; k++) r_dev[k] = r0[k] - Cry[k];                  /* r_dev = r0 - Cr y_op */
    qf6_embed_reference(r_dev, e);
    for (int i = 0; i < NY; i++) ym[i] = d->design_dof == 2 ? dy[i] : dy[i] - e[i];
    for (int i = 0; i < NX; i++) d->xhat[i] = ym[i];                         /* lstsq(C, ym), C = I */
    for (int i = 0; i < NX; i++) x_ref[i] = d->state_ref ? e[i] : 0.0;      /* state_reference(embed(r_dev)) */
    for (int i = 0; i < NX; i++) v[i] = d->xhat[i] - x_ref[i];
    qf6_matvec(d->Kx, NU, NX, v, Kv);
    for (int j = 0; j < NU; j++) b[j] = -Kv[j];                               /* -Kx (xhat - x_ref) */
    return solve_small(d->Ki, b, NU, d->xi);                                /* xi = Ki^-1 b */
}

/* LQGController.step(y, r_full) with r_full = ReferenceFeedforward(r) (12 entries) */
static void law_step(ModelData *d, const double y[NY], const double r[NR], double u[NU]) {
    double xr[NY], dy[NY], r_full[NY], ym[NY], tmp[NY], track_err[NR], x_ref[NX], v[NX];
    double a[NU], b[NU], du[NU], e1[NX], e2[NX], c[NY], dd[NY], inn[NY], e3[NX];
    qf6_ref_ff_call(&d->ref, r, xr);
    for (int i = 0; i < NY; i++) dy[i] = y[i] - d->y_op[i];
    for (int i = 0; i < NY; i++) r_full[i] = xr[i] - d->y_op[i];            /* r.size == ny */
    for (int i = 0; i < NY; i++) ym[i] = d->design_dof == 2 ? dy[i] : -(r_full[i] - dy[i]);  /* -e */
    for (int i = 0; i < NY; i++) tmp[i] = r_full[i] - dy[i];
    qf6_matvec(d->Cr, NR, NY, tmp, track_err);                               /* Cr (r_full - dy) */
    for (int i = 0; i < NX; i++) x_ref[i] = d->state_ref ? r_full[i] : 0.0; /* C^+ r_full, C = I */
    if (d->current) {
        double xh[NX];
        qf6_matvec(d->C, NY, NX, d->xhat, c);
        for (int i = 0; i < NY; i++) inn[i] = ym[i] - c[i];
        qf6_matvec(d->M, NX, NY, inn, e3);
        for (int i = 0; i < NX; i++) xh[i] = d->xhat[i] + e3[i];           /* xhat[n|n] */
        for (int i = 0; i < NX; i++) v[i] = xh[i] - x_ref[i];
        qf6_matvec(d->Kx, NU, NX, v, a);
        qf6_matvec(d->Ki, NU, NR, d->xi, b);
        for (int j = 0; j < NU; j++) du[j] = -a[j] - b[j];
        qf6_matvec(d->Ad, NX, NX, xh, e1);
        qf6_matvec(d->Bd, NX, NU, du, e2);
        for (int i = 0; i < NX; i++) d->xhat[i] = e1[i] + e2[i];
    } else {
        for (int i = 0; i < NX; i++) v[i] = d->xhat[i] - x_ref[i];
        qf6_matvec(d->Kx, NU, NX, v, a);
        qf6_matvec(d->Ki, NU, NR, d->xi, b);
        for (int j = 0; j < NU; j++) du[j] = -a[j] - b[j];                   /* -Kx (xhat - x_ref) - Ki xi */
        qf6_matvec(d->Ad, NX, NX, d->xhat, e1);
        qf6_matvec(d->Bd, NX, NU, du, e2);
        qf6_matvec(d->C, NY, NX, d->xhat, c);
        qf6_matvec(d->D, NY, NU, du, dd);
        for (int i = 0; i < NY; i++) inn[i] = ym[i] - c[i] - dd[i];
        qf6_matvec(d->L, NX, NY, inn, e3);
        for (int i = 0; i < NX; i++) d->xhat[i] = e1[i] + e2[i] + e3[i];   /* Ad xhat + Bd du + L (...) */
    }
    for (int k = 0; k < NR; k++) d->xi[k] = d->xi[k] + d->Ts * track_err[k];
    for (int j = 0; j < NU; j++) u[j] = d->u_op[j] + du[j];
}

static qf_status sample_step(void *data, double t, double h, const qf_env *env) {
    ModelData *d = (ModelData *)data;
    (void)h;  /* one sample step: qf_ctl_multi_step checked h */
    const double y[12] = {d->x_meas, d->y_meas, d->z_meas, d->xdot_meas, d->ydot_meas, d->zdot_meas,
                          d->phi_meas, d->theta_meas, d->psi_meas, d->p_meas, d->q_meas, d->r_meas};
    const double r[4] = {d->x_ref, d->y_ref, d->z_ref, d->psi_ref};
    if (qf6_sampled_due(&d->sampled, t)) {
        double u[4];
        if (!d->sampled.started) {
            if (bumpless_start(d, y, r)) {
                env->log(env, QF_ERROR, "bumpless start: the integrator gain Ki is singular");
                return QF_ERROR;
            }
            d->sampled.started = 1;
        }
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
