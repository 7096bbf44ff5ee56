/* LQG - LQG servo (1-DOF / 2-DOF) for the 3-DOF testbed, sampled at Ts.
 *
 * C twin of controller_fmu/testbed_lqg.py (TestbedLQGController, the runtime of
 * controller_fmu/lqg.py's LQGDesign) behind fmu_support/testbed_controller_shell.py, same names, same
 * order of operations (the Python law runs in plain floats, controller_fmu/plainla.py):
 *
 *   dy = y DEG - y_op,  dr = ref DEG - y_op,  ym = dy (dof 2) or -(dr - dy) (dof 1)
 *   innov = ym - C xhat
 *   current:  xh = xhat + M innov          (xhat[n|n]);   delayed: xh = xhat
 *   u   = sat((u_op - Kx xh) - Ki xi, +-Vmax)
 *   du  = u - u_op
 *   current:  xhat <- Ad xh + Bd du;       delayed: xhat <- (Ad xhat + Bd du) + L innov
 *   xi  <- xi + Ts (Cr (dr - dy))          unless some |u_i| > Vmax
 *
 * u_op = u_start (bumpless start), Vmax = 24 V. The design for the `dof` parameter is
 * designs[str(dof)] of resources/testbed_lqg_designs.json (the pythonfmu flavour's resource). */
#include <math.h>
#include <string.h>
#include "LQG.h"
#include "mat.h"
#include "qjson.h"

#define DEG (3.14159265358979323846 / 180.0)
#define DESIGN_FILE "testbed_lqg_designs.json"

const size_t QF_DATA_SIZE = sizeof(ModelData);

void qf_set_start_values(void *data) {
    ModelData *m = (ModelData *)data;
    m->pitch = 0.0; m->roll = 0.0; m->yaw = 0.0;
    m->pitch_ref = 22.0; m->roll_ref = 20.0; m->yaw_ref = 0.0;
    m->Vf = 0.0; m->Vr = 0.0; m->Vl = 0.0; m->Vb = 0.0;
    m->u_start_Vf = 0.0; m->u_start_Vr = 0.0; m->u_start_Vl = 0.0; m->u_start_Vb = 0.0;
    m->dof = 2;
}

static qf_status corrupt(const qf_env *env, const char *what) {
    env->log(env, QF_ERROR, "resource '%s' of LQG is corrupt: %s", DESIGN_FILE, what);
    return QF_ERROR;
}

/* rows x cols numbers of field `key` into dst (row stride `stride`) */
static int read_matrix(const qj_value *d, const char *key, int rows, int cols, double *dst, int stride,
                       const qf_env *env) {
    double tmp[LQG_NX_MAX * LQG_NX_MAX];
    char err[256], msg[512];
    const qj_value *v = qj_get(d, key);
    if (!v) {
        snprintf(msg, sizeof msg, "missing field '%s'", key);
        corrupt(env, msg);
        return -1;
    }
    if (qj_read_doubles(v, tmp, (size_t)(rows * cols), err, sizeof err) != 0) {
        snprintf(msg, sizeof msg, "field '%s' must be %d x %d: %s", key, rows, cols, err);
        corrupt(env, msg);
        return -1;
    }
    for (int i = 0; i < rows; i++)
        for (int j = 0; j < cols; j++) {
            if (!isfinite(tmp[i * cols + j])) {
                snprintf(msg, sizeof msg, "field '%s' has non-finite values", key);
                corrupt(env, msg);
                return -1;
            }
            dst[i * stride + j] = tmp[i * cols + j];
        }
    return 0;
}

/* LQGDesign's structure: dof, estimator, reference and their consistency (D = 0 for 'current'),
 * Ts > 0; 0 or -1 (logged) */
static int check_structure(ModelData *m, const qj_value *d, double D[LQG_NY][LQG_NU], const qf_env *env) {
    const qj_value *v = qj_get(d, "dof");
    if (!v || v->kind != QJ_NUMBER || (v->number != 1.0 && v->number != 2.0)) {
        env->log(env, QF_ERROR, "LQGDesignError: dof must be 1 or 2");
        return -1;
    }
    m->design_dof = (int)v->number;
    v = qj_get(d, "estimator");
    if (!v || v->kind != QJ_STRING || (strcmp(v->string, "current") && strcmp(v->string, "delayed"))) {
        env->log(env, QF_ERROR, "LQGDesignError: estimator must be 'delayed' or 'current'");
        return -1;
    }
    m->current = !strcmp(v->string, "current");
    v = qj_get(d, "reference");
    if (v && (v->kind != QJ_STRING || (strcmp(v->string, "integrator") && strcmp(v->string, "state")))) {
        env->log(env, QF_ERROR, "LQGDesignError: reference must be one of "
                 "('integrator', 'state')");
        return -1;
    }
    if (v && !strcmp(v->string, "state") && m->design_dof != 2) {
        env->log(env, QF_ERROR, "LQGDesignError: reference='state' is a 2-DOF structure "
                 "(dof=1 feeds the error to the estimator); use reference='integrator' with dof=1");
        return -1;
    }
    if (m->current)
        for (int i = 0; i < LQG_NY * LQG_NU; i++)
            if (D[i / LQG_NU][i % LQG_NU] != 0.0) {
                env->log(env, QF_ERROR, "LQGDesignError: estimator='current' needs D = 0 "
                         "(no algebraic loop)");
                return -1;
            }
    if (!(m->Ts > 0.0)) {
        char b[32];
        env->log(env, QF_ERROR, "LQGDesignError: Ts must be positive, got %s",
                 qf_repr_double(m->Ts, b, 32));
        return -1;
    }
    return 0;
}

static qf_status read_design(ModelData *m, const qf_env *env) {
    qj_value root;
    char key[16], msg[512];
    qf_status st = qf_ctl_read_json(env, "LQG", DESIGN_FILE, &root);
    if (st != QF_OK) return st;
    snprintf(key, sizeof key, "%d", m->dof);
    const qj_value *d = root.kind == QJ_OBJECT ? qj_get(&root, key) : NULL;
    if (!d) {
        qj_free(&root);
        env->log(env, QF_ERROR, "ModelError: parameter dof = %d: expected 1 or 2", m->dof);
        return QF_ERROR;
    }
    st = QF_ERROR;
    const qj_value *ad = qj_get(d, "Ad"), *cr = qj_get(d, "Cr");
    if (d->kind != QJ_OBJECT || !ad || ad->kind != QJ_ARRAY || !cr || cr->kind != QJ_ARRAY) {
        corrupt(env, "a design needs the matrices Ad and Cr");
        goto done;
    }
    m->nx = (int)ad->n;
    m->nr = (int)cr->n;
    if (m->nx < 1 || m->nx > LQG_NX_MAX || m->nr < 1 || m->nr > LQG_NR_MAX) {
        snprintf(msg, sizeof msg, "design with nx = %d states and nr = %d tracked outputs is larger than the "
                 "native arrays (nx <= %d, nr <= %d)", m->nx, m->nr, LQG_NX_MAX, LQG_NR_MAX);
        corrupt(env, msg);
        goto done;
    }
    int nx = m->nx, nr = m->nr;
    double D[LQG_NY][LQG_NU];
    if (read_matrix(d, "Ad", nx, nx, &m->Ad[0][0], LQG_NX_MAX, env) || read_matrix(d, "Bd", nx, LQG_NU, &m->Bd[0][0], LQG_NU, env)
        || read_matrix(d, "C", LQG_NY, nx, &m->C[0][0], LQG_NX_MAX, env)
        || read_matrix(d, "D", LQG_NY, LQG_NU, &D[0][0], LQG_NU, env)
        || read_matrix(d, "Kx", LQG_NU, nx, &m->Kx[0][0], LQG_NX_MAX, env)
        || read_matrix(d, "Ki", LQG_NU, nr, &m->Ki[0][0], LQG_NR_MAX, env)
        || read_matrix(d, "L", nx, LQG_NY, &m->L[0][0], LQG_NY, env)
        || read_matrix(d, "M", nx, LQG_NY, &m->M[0][0], LQG_NY, env)
        || read_matrix(d, "Cr", nr, LQG_NY, &m->Cr[0][0], LQG_NY, env)
        || read_matrix(d, "y_op", 1, LQG_NY, m->y_op, LQG_NY, env)
        || read_matrix(d, "Ts", 1, 1, &m->Ts, 1, env))
        goto done;
    if (check_structure(m, d, D, env)) goto done;
    st = QF_OK;
done:
    qj_free(&root);
    return st;
}

static void publish(ModelData *m) {
    m->Vf = m->u[0]; m->Vr = m->u[1]; m->Vl = m->u[2]; m->Vb = m->u[3];
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env) {
    ModelData *m = (ModelData *)data;
    m->clock.ready = 0;
    qf_status st = read_design(m, env);
    if (st != QF_OK) return st;
    /* TestbedLQGController(design, u_start): u_op = u_start, Vmax = 24; reset() */
    m->Vmax = 24.0;
    m->u_op[0] = m->u_start_Vf; m->u_op[1] = m->u_start_Vr; m->u_op[2] = m->u_start_Vl; m->u_op[3] = m->u_start_Vb;
    for (int i = 0; i < LQG_NX_MAX; i++) m->xhat[i] = 0.0;
    for (int i = 0; i < LQG_NR_MAX; i++) m->xi[i] = 0.0;
    for (int i = 0; i < LQG_NU; i++) m->u[i] = m->u_op[i];
    qf_ctl_clock_init(&m->clock, start_time, m->Ts);
    publish(m);
    return QF_OK;
}

/* y = A x for a fixed-stride matrix (rows m, cols n, row stride s), summed left to right */
static void mv(const double *A, int rows, int cols, int stride, const double *x, double *y) {
    for (int i = 0; i < rows; i++) y[i] = qf_dot(A + i * stride, x, cols);
}

/* TestbedLQGController.step */
static void control_step(ModelData *m, const double y_deg[3], const double ref_deg[3]) {
    int nx = m->nx, nr = m->nr;
    double dy[LQG_NY], dr[LQG_NY], ym[LQG_NY], cx[LQG_NY], innov[LQG_NY];
    double mi[LQG_NX_MAX], xh[LQG_NX_MAX], kx[LQG_NU], ki[LQG_NU], u[LQG_NU], du[LQG_NU];
    double a[LQG_NX_MAX], b[LQG_NX_MAX], l[LQG_NX_MAX], rmy[LQG_NY], e[LQG_NR_MAX];
    for (int i = 0; i < LQG_NY; i++) dy[i] = y_deg[i] * DEG - m->y_op[i];
    for (int i = 0; i < LQG_NY; i++) dr[i] = ref_deg[i] * DEG - m->y_op[i];
    for (int i = 0; i < LQG_NY; i++) ym[i] = m->design_dof == 2 ? dy[i] : -(dr[i] - dy[i]);
    mv(&m->C[0][0], LQG_NY, nx, LQG_NX_MAX, m->xhat, cx);
    for (int i = 0; i < LQG_NY; i++) innov[i] = ym[i] - cx[i];
    if (m->current) {
        mv(&m->M[0][0], nx, LQG_NY, LQG_NY, innov, mi);
        for (int i = 0; i < nx; i++) xh[i] = m->xhat[i] + mi[i];
    } else {
        for (int i = 0; i < nx; i++) xh[i] = m->xhat[i];
    }
    mv(&m->Kx[0][0], LQG_NU, nx, LQG_NX_MAX, xh, kx);
    mv(&m->Ki[0][0], LQG_NU, nr, LQG_NR_MAX, m->xi, ki);
    for (int i = 0; i < LQG_NU; i++) u[i] = (m->u_op[i] - kx[i]) - ki[i];
    double vm = m->Vmax;
    int saturated = 0;
    for (int i = 0; i < LQG_NU; i++) if (fabs(u[i]) > vm) saturated = 1;
    for (int i = 0; i < LQG_NU; i++) u[i] = u[i] > vm ? vm : (u[i] < -vm ? -vm : u[i]);
    for (int i = 0; i < LQG_NU; i++) du[i] = u[i] - m->u_op[i];
    if (m->current) {
        mv(&m->Ad[0][0], nx, nx, LQG_NX_MAX, xh, a);
        mv(&m->Bd[0][0], nx, LQG_NU, LQG_NU, du, b);
        for (int i = 0; i < nx; i++) m->xhat[i] = a[i] + b[i];
    } else {
        mv(&m->Ad[0][0], nx, nx, LQG_NX_MAX, m->xhat, a);
        mv(&m->Bd[0][0], nx, LQG_NU, LQG_NU, du, b);
        mv(&m->L[0][0], nx, LQG_NY, LQG_NY, innov, l);
        for (int i = 0; i < nx; i++) m->xhat[i] = (a[i] + b[i]) + l[i];
    }
    if (!saturated) {
        for (int i = 0; i < LQG_NY; i++) rmy[i] = dr[i] - dy[i];
        mv(&m->Cr[0][0], nr, LQG_NY, LQG_NY, rmy, e);
        for (int i = 0; i < nr; i++) m->xi[i] = m->xi[i] + m->Ts * e[i];
    }
    for (int i = 0; i < LQG_NU; i++) m->u[i] = u[i];
}

static qf_status sample_step(void *data, double t, double h, const qf_env *env) {
    ModelData *m = (ModelData *)data;
    int due;
    qf_status st = qf_ctl_begin(&m->clock, t, h, env, &due);
    if (st != QF_OK || !due) return st;
    double y[3] = {m->pitch, m->roll, m->yaw}, r[3] = {m->pitch_ref, m->roll_ref, m->yaw_ref};
    control_step(m, y, r);
    st = qf_ctl_end(&m->clock, t, h, m->u, LQG_NU, env);
    if (st != QF_OK) return st;
    publish(m);
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env) {
    const ModelData *m = (const ModelData *)data;
    return qf_ctl_multi_step(sample_step, data, m->clock.ready, m->clock.Ts, t, h, env);
}
