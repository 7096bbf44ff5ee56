/* PhysicalLQR - the physical-model LQR of Wu et al. 2013, section 2, sampled at Ts.
 *
 * C twin of controller_fmu/physical_lqr.py (PhysicalLQRController) behind the shell
 * fmu_support/testbed_controller_shell.py (TestbedControllerShell), same names, same order of operations:
 *
 *   y = y_deg DEG, e = y - ref DEG
 *   rate = (y - y_prev) / Ts            (0 at the first sample; low-pass if rate_filter_tau > 0)
 *   x = [e_p, rate_p, z_p, e_r, rate_r, z_r, e_y, rate_y, z_y]
 *   u = sat(-K x, +-Vmax)               (Us = 0)
 *   z <- z + Ts e                       unless some |u_i| > Vmax (conditional integration)
 *
 * Integrators start at the least-squares fit of -K[:, (2, 5, 8)] z0 = u_start (bumpless start).
 * The gain comes from resources/physical_lqr_design.json (the pythonfmu flavour's resource). */
#include <math.h>
#include <string.h>
#include "PhysicalLQR.h"
#include "mat.h"
#include "qjson.h"

#define DEG (3.14159265358979323846 / 180.0)
#define DESIGN_FILE "physical_lqr_design.json"

const size_t QF_DATA_SIZE = sizeof(ModelData);

void qf_set_start_values(void *data) {
    ModelData *m = (ModelData *)data;
    m->pitch = 0.0; m->roll = 0.0; m->yaw = 0.0;
    m->pitch_ref = 22.0; m->roll_ref = 20.0; m->yaw_ref = 0.0;
    m->Vf = 0.0; m->Vr = 0.0; m->Vl = 0.0; m->Vb = 0.0;
    m->u_start_Vf = 0.0; m->u_start_Vr = 0.0; m->u_start_Vl = 0.0; m->u_start_Vb = 0.0;
}

static qf_status design_error(const qf_env *env, const char *what) {
    env->log(env, QF_ERROR, "resource '%s' of PhysicalLQR is corrupt: %s",
             DESIGN_FILE, what);
    return QF_ERROR;
}

static qf_status read_design(ModelData *m, const qf_env *env) {
    qj_value root;
    char err[256], msg[512];
    qf_status st = qf_ctl_read_json(env, "PhysicalLQR", DESIGN_FILE, &root);
    if (st != QF_OK) return st;
    st = QF_OK;
    const char *names[4] = {"K", "Ts", "Vmax", "rate_filter_tau"};
    double *dst[4] = {&m->K[0][0], &m->Ts, &m->Vmax, &m->rate_filter_tau};
    size_t count[4] = {36, 1, 1, 1};
    if (root.kind != QJ_OBJECT) st = design_error(env, "not a JSON object");
    for (int i = 0; st == QF_OK && i < 4; i++) {
        const qj_value *v = qj_get(&root, names[i]);
        if (!v) {
            snprintf(msg, sizeof msg, "missing field '%s'", names[i]);
            st = design_error(env, msg);
        } else if (qj_read_doubles(v, dst[i], count[i], err, sizeof err) != 0) {
            snprintf(msg, sizeof msg, "field '%s': %s%s", names[i], err,
                     i == 0 ? " (K must be 4 x 9)" : "");
            st = design_error(env, msg);
        }
    }
    qj_free(&root);
    if (st != QF_OK) return st;
    for (int i = 0; i < 36; i++)
        if (!isfinite(m->K[i / 9][i % 9])) return design_error(env, "K has non-finite values");
    if (!(isfinite(m->Ts) && m->Ts > 0.0)) return design_error(env, "Ts must be finite and > 0");
    if (!(isfinite(m->Vmax) && m->Vmax > 0.0)) return design_error(env, "Vmax must be finite and > 0");
    if (!(isfinite(m->rate_filter_tau) && m->rate_filter_tau >= 0.0))
        return design_error(env, "rate_filter_tau must be finite and >= 0");
    return QF_OK;
}

/* PhysicalLQRController.reset(u_start): Ki = -K[:, (2, 5, 8)], z0 = lstsq(Ki, u_start), u = Ki z0 */
static qf_status reset(ModelData *m, const double u_start[4], const qf_env *env) {
    double Ki[4 * 3];
    for (int i = 0; i < 4; i++) {
        Ki[i * 3 + 0] = -m->K[i][2];
        Ki[i * 3 + 1] = -m->K[i][5];
        Ki[i * 3 + 2] = -m->K[i][8];
    }
    m->have_y_prev = 0;
    for (int i = 0; i < 3; i++) { m->y_prev[i] = 0.0; m->rate[i] = 0.0; }
    if (qf_lstsq(Ki, 4, 3, u_start, m->z) != 0) {
        env->log(env, QF_ERROR, "the integral columns of K are rank deficient "
                 "(no bumpless start)");
        return QF_ERROR;
    }
    qf_matvec(Ki, 4, 3, m->z, m->u);
    return QF_OK;
}

static void publish(ModelData *m) {
    m->Vf = m->u[0]; m->Vr = m->u[1]; m->Vl = m->u[2]; m->Vb = m->u[3];
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env) {
    ModelData *m = (ModelData *)data;
    m->clock.ready = 0;
    qf_status st = read_design(m, env);
    if (st != QF_OK) return st;
    double u0[4] = {m->u_start_Vf, m->u_start_Vr, m->u_start_Vl, m->u_start_Vb};
    st = reset(m, u0, env);
    if (st != QF_OK) return st;
    qf_ctl_clock_init(&m->clock, start_time, m->Ts);
    publish(m);
    return QF_OK;
}

/* PhysicalLQRController.step */
static void control_step(ModelData *m, const double y_deg[3], const double ref_deg[3]) {
    double Ts = m->Ts, y[3], e[3], raw[3], x[9], u[4];
    for (int i = 0; i < 3; i++) y[i] = y_deg[i] * DEG;
    for (int i = 0; i < 3; i++) e[i] = y[i] - ref_deg[i] * DEG;
    for (int i = 0; i < 3; i++) raw[i] = m->have_y_prev ? (y[i] - m->y_prev[i]) / Ts : 0.0;
    if (m->rate_filter_tau > 0.0) {
        double a = exp(-Ts / m->rate_filter_tau);
        for (int i = 0; i < 3; i++) m->rate[i] = a * m->rate[i] + (1.0 - a) * raw[i];
    } else {
        for (int i = 0; i < 3; i++) m->rate[i] = raw[i];
    }
    for (int i = 0; i < 3; i++) { x[3 * i] = e[i]; x[3 * i + 1] = m->rate[i]; x[3 * i + 2] = m->z[i]; }
    for (int i = 0; i < 4; i++) u[i] = -qf_dot(m->K[i], x, 9);       /* u = -K x */
    double vm = m->Vmax;
    int saturated = 0;
    for (int i = 0; i < 4; i++) if (fabs(u[i]) > vm) saturated = 1;
    for (int i = 0; i < 4; i++) u[i] = u[i] > vm ? vm : (u[i] < -vm ? -vm : u[i]);
    if (!saturated)
        for (int i = 0; i < 3; i++) m->z[i] = m->z[i] + Ts * e[i];
    for (int i = 0; i < 3; i++) m->y_prev[i] = y[i];
    m->have_y_prev = 1;
    for (int i = 0; i < 4; i++) m->u[i] = u[i];
}

static qf_status sample_step(void *data, double t, double h, const qf_env *env) {
    ModelData *m = (ModelData *)data;
    int due;
    qf_status st = qf_ctl_begin(&m->clock, t, h, env, &due);
    if (st != QF_OK || !due) return st;
    double y[3] = {m->pitch, m->roll, m->yaw}, r[3] = {m->pitch_ref, m->roll_ref, m->yaw_ref};
    control_step(m, y, r);
    st = qf_ctl_end(&m->clock, t, h, m->u, 4, env);
    if (st != QF_OK) return st;
    publish(m);
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env) {
    const ModelData *m = (const ModelData *)data;
    return qf_ctl_multi_step(sample_step, data, m->clock.ready, m->clock.Ts, t, h, env);
}
