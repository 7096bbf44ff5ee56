/* GainScheduledARX - ARX model-set gain-scheduled LQR of Wu et al. 2013, section 3 (eq. 15-23).
 *
 * C twin of controller_fmu/gain_scheduled_arx.py (GainScheduledARXController and its base
 * IncrementalLQRCore) behind fmu_support/testbed_controller_shell.py, same names, same order of operations
 * (the Python law runs in plain floats, controller_fmu/plainla.py). Per sample:
 *
 *   y_hist <- [y] + y_hist                         (newest first, n rows)
 *   ref_f  = a ref_f + (1 - a) ref, a = exp(-Ts/ref_tau)   (snaps to ref within 1e-6 deg)
 *   region: relay with hysteresis - kept until (pitch, roll) leaves its eq. (15) box widened by
 *           `threshold`; then region_of(pitch, roll); on a switch the integral states are reset
 *           so the new law gives the old law's command (bumpless, least squares)
 *   Us     = minimum-norm solution of (sum B_i) Us = (I + sum A_k) Ys - Y0, Ys = ref_f
 *   dY     = y_hist - Ys,  dU = u_hist - Us
 *   X      = [x^l_1 = dY(t), x^l_k = sum_{i=0}^{n-k} F_{k+i} dY(t-1-i) + G_{k+i} dU(t-1-i), s^l]  (eq. 19)
 *   U      = sat(Us - K_region X, +-Vmax)          (eq. 23, U = Us + dU)
 *   s      <- s + dY(t)                            unless some |U_i| > Vmax (anti-windup)
 *
 * At the first sample the integral states are set so that U = u_start (bumpless start).
 * Models and gains: resources/gain_scheduled_arx_design.json (the pythonfmu flavour's resource). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include "GainScheduledARX.h"
#include "mat.h"
#include "qjson.h"

#define DESIGN_FILE "gain_scheduled_arx_design.json"
#define PITCH_LO 2.0
#define PITCH_STEP 10.0
#define ROLL_LO 5.0
#define ROLL_STEP 7.5

const size_t QF_DATA_SIZE = sizeof(ModelData);

void qf_set_start_values(void *data) {
    ModelData *m = (ModelData *)data;
    m->pitch = 0.0; m->roll = 0.0; m->yaw = 0.0;
    m->pitch_ref = 22.0; m->roll_ref = 20.0; m->yaw_ref = 0.0;
    m->Vf = 0.0; m->Vr = 0.0; m->Vl = 0.0; m->Vb = 0.0;
    m->region = 0.0;
    m->u_start_Vf = 0.0; m->u_start_Vr = 0.0; m->u_start_Vl = 0.0; m->u_start_Vb = 0.0;
    m->threshold = 1.0;
}

/* ------------------------------------------------------------------ design resource
 *
 * GainScheduledDesign.from_json in named steps: the scalars, then per region its orders, its ARX
 * arrays, its gain and the derived matrices. Every fault is logged as a corrupt resource. */
static void corrupt(const qf_env *env, const char *what) {
    env->log(env, QF_ERROR, "ModelError: resource '%s' of GainScheduledARX is "
             "corrupt: %s", DESIGN_FILE, what);
}

static void corruptf(const qf_env *env, const char *fmt, ...) {
    char msg[768];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    corrupt(env, msg);
}

static int get_int(const qj_value *o, const char *key, int *out) {
    const qj_value *v = qj_get(o, key);
    if (!v || v->kind != QJ_NUMBER || v->number != floor(v->number) || fabs(v->number) > 1e6) return -1;
    *out = (int)v->number;
    return 0;
}

static int all_finite(const double *a, int n) {
    for (int i = 0; i < n; i++) if (!isfinite(a[i])) return 0;
    return 1;
}

/* Ts, Vmax (required) and ref_tau (default 0.7): finite, Ts and Vmax > 0, ref_tau >= 0 */
static int read_scalars(ModelData *m, const qj_value *root, const qf_env *env) {
    const char *scal[3] = {"Ts", "Vmax", "ref_tau"};
    double *sdst[3] = {&m->Ts, &m->Vmax, &m->ref_tau};
    m->ref_tau = 0.7;  /* DEFAULT_REF_TAU when absent */
    for (int i = 0; i < 3; i++) {
        const qj_value *v = qj_get(root, scal[i]);
        if (!v && i == 2) continue;
        if (!v || v->kind != QJ_NUMBER || !isfinite(v->number)) {
            corruptf(env, "malformed design (field '%s' must be a finite number)", scal[i]);
            return -1;
        }
        *sdst[i] = v->number;
    }
    if (!(m->Ts > 0.0) || !(m->Vmax > 0.0) || !(m->ref_tau >= 0.0)) {
        corrupt(env, "Ts and Vmax must be > 0 and ref_tau >= 0");
        return -1;
    }
    return 0;
}

/* one ArxModel's orders (>= 1); its n = max(ny, nu + nk - 1) within the arrays and equal to region 1's */
static int read_orders(ModelData *m, const qj_value *md, int r, int *ny, int *nu, int *nk, const qf_env *env) {
    if (md->kind != QJ_OBJECT || get_int(md, "ny", ny) || get_int(md, "nu", nu) || get_int(md, "nk", nk)) {
        corruptf(env, "malformed design (region %d: an ArxModel needs integer ny, nu, nk)", r + 1);
        return -1;
    }
    if (*ny < 1 || *nu < 1 || *nk < 1) {
        corruptf(env, "region %d: orders ny = %d, nu = %d, nk = %d must be >= 1", r + 1, *ny, *nu, *nk);
        return -1;
    }
    int n = *ny > *nu + *nk - 1 ? *ny : *nu + *nk - 1;
    if (n > GS_N_MAX) {
        corruptf(env, "region %d: n = max(ny, nu + nk - 1) = %d lag states is larger than the "
                 "native arrays (n <= %d)", r + 1, n, GS_N_MAX);
        return -1;
    }
    if (r == 0) m->n = n;
    else if (n != m->n) {
        corrupt(env, "region models must share the state dimension n");
        return -1;
    }
    return 0;
}

/* one ArxModel's A (ny x 3 x 3), B (nu x 3 x 4) and Y0 (3), all finite */
static int read_arrays(const qj_value *md, int r, int ny, int nu, double *A, double *B, double *Y0,
                       const qf_env *env) {
    char err[256];
    const char *names[3] = {"A", "B", "Y0"};
    double *dst[3] = {A, B, Y0};
    size_t cnt[3] = {(size_t)ny * 9, (size_t)nu * 12, 3};
    for (int f = 0; f < 3; f++) {
        const qj_value *v = qj_get(md, names[f]);
        if (!v || qj_read_doubles(v, dst[f], cnt[f], err, sizeof err) != 0) {
            corruptf(env, "malformed design (region %d: %s: %s)", r + 1, names[f], v ? err : "missing");
            return -1;
        }
        if (!all_finite(dst[f], (int)cnt[f])) {
            corruptf(env, "region %d: %s has non-finite values", r + 1, names[f]);
            return -1;
        }
    }
    return 0;
}

/* one region's gain: a (4, nx) list of finite numbers, nx = 3 (n + 1) */
static int read_gain(const qj_value *kv, int r, int nx, double *K, const qf_env *env) {
    char err[256];
    int shape_ok = kv->kind == QJ_ARRAY && kv->n == 4;
    for (size_t i = 0; shape_ok && i < 4; i++)
        shape_ok = kv->items[i].kind == QJ_ARRAY && qj_count_numbers(&kv->items[i]) == nx
                   && (long)kv->items[i].n == nx;
    if (!shape_ok || qj_read_doubles(kv, K, (size_t)(4 * nx), err, sizeof err) != 0) {
        corruptf(env, "region %d: gain shape is not (4, %d)", r + 1, nx);
        return -1;
    }
    if (!all_finite(K, 4 * nx)) {
        corruptf(env, "region %d: K has non-finite values", r + 1);
        return -1;
    }
    return 0;
}

/* region r's law data: F, G (predictor form), I + sum A_k, sum B_i and K, zero-padded */
static void store_region(ModelData *m, int r, int ny, int nu, int nk, const double *A, const double *B,
                         const double *K) {
    int n = m->n, nx = 3 * (n + 1);
    m->ny[r] = ny; m->nu[r] = nu; m->nk[r] = nk;
    /* F_k = -A_k for k < ny, else 0; G_k = B_{k-nk+1} for nk-1 <= k < nk-1+nu, else 0 */
    for (int k = 0; k < GS_N_MAX; k++)
        for (int i = 0; i < 3; i++) {
            for (int j = 0; j < 3; j++) m->F[r][k][i][j] = k < ny && k < n ? -A[k * 9 + i * 3 + j] : 0.0;
            for (int j = 0; j < 4; j++)
                m->G[r][k][i][j] = (k < n && k >= nk - 1 && k < nk - 1 + nu) ? B[(k - nk + 1) * 12 + i * 4 + j] : 0.0;
        }
    /* I + sum A_k and sum B_i, summed from 0.0 in order */
    double IA[3][3] = {{0.0}}, Bs[3][4] = {{0.0}};
    for (int k = 0; k < ny; k++)
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) IA[i][j] = IA[i][j] + A[k * 9 + i * 3 + j];
    for (int k = 0; k < nu; k++)
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 4; j++) Bs[i][j] = Bs[i][j] + B[k * 12 + i * 4 + j];
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) m->IA[r][i][j] = (i == j ? 1.0 : 0.0) + IA[i][j];
        for (int j = 0; j < 4; j++) m->Bsum[r][i][j] = Bs[i][j];
    }
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < GS_NX_MAX; j++) m->K[r][i][j] = j < nx ? K[i * nx + j] : 0.0;
}

/* region r (0-based) from its ArxModel dictionary md and its gain kv */
static int read_region(ModelData *m, int r, const qj_value *md, const qj_value *kv, const qf_env *env) {
    double A[GS_N_MAX * 9], B[GS_N_MAX * 12], K[4 * GS_NX_MAX];
    int ny, nu, nk;
    if (read_orders(m, md, r, &ny, &nu, &nk, env) || read_arrays(md, r, ny, nu, A, B, m->Y0[r], env)
        || read_gain(kv, r, 3 * (m->n + 1), K, env))
        return -1;
    store_region(m, r, ny, nu, nk, A, B, K);
    return 0;
}

/* kind = 'GainScheduledDesign' with 16 region models and 16 gains, then the scalars and the regions */
static int read_root(ModelData *m, const qj_value *root, const qf_env *env) {
    const qj_value *kind = root->kind == QJ_OBJECT ? qj_get(root, "kind") : NULL;
    if (!kind || kind->kind != QJ_STRING || strcmp(kind->string, "GainScheduledDesign")) {
        corrupt(env, "not a GainScheduledDesign (missing kind='GainScheduledDesign')");
        return -1;
    }
    const qj_value *models = qj_get(root, "models"), *gains = qj_get(root, "K");
    if (!models || models->kind != QJ_ARRAY || !gains || gains->kind != QJ_ARRAY) {
        corrupt(env, "malformed design (KeyError: the design needs 'models' and 'K' lists)");
        return -1;
    }
    if (models->n != GS_NREG || gains->n != GS_NREG) {
        corruptf(env, "needs 16 region models and gains, has %zu and %zu", models->n, gains->n);
        return -1;
    }
    if (read_scalars(m, root, env)) return -1;
    for (int r = 0; r < GS_NREG; r++)
        if (read_region(m, r, &models->items[r], &gains->items[r], env)) return -1;
    return 0;
}

static qf_status read_design(ModelData *m, const qf_env *env) {
    qj_value root;
    qf_status st = qf_ctl_read_json(env, "GainScheduledARX", DESIGN_FILE, &root);
    if (st != QF_OK) return st;
    st = read_root(m, &root, env) ? QF_ERROR : QF_OK;
    qj_free(&root);
    return st;
}

/* ------------------------------------------------------------------ regions (sysid/regions.py) */
static int clamp03(double v) { return v < 0.0 ? 0 : (v > 3.0 ? 3 : (int)v); }

/* region_of: fix((p - 2) / 10) * 4 + fix((r - 5) / 7.5) + 1, nearest region outside the envelope */
static int region_of(double pitch, double roll) {
    int i = clamp03(floor((pitch - PITCH_LO) / PITCH_STEP));
    int j = clamp03(floor((roll - ROLL_LO) / ROLL_STEP));
    return 4 * i + j + 1;
}

/* GainScheduledARXController.schedule: relay with hysteresis */
static int schedule(ModelData *m, double pitch, double roll) {
    if (m->iregion == 0) {
        m->iregion = region_of(pitch, roll);
        return m->iregion;
    }
    int i = (m->iregion - 1) / 4, j = (m->iregion - 1) % 4;
    double p0 = PITCH_LO + PITCH_STEP * (double)i, p1 = PITCH_LO + PITCH_STEP * (double)(i + 1);
    double r0 = ROLL_LO + ROLL_STEP * (double)j, r1 = ROLL_LO + ROLL_STEP * (double)(j + 1);
    double th = m->threshold;
    if (!(p0 - th <= pitch && pitch <= p1 + th && r0 - th <= roll && roll <= r1 + th)) {
        int nw = region_of(pitch, roll);
        if (nw != m->iregion) {
            m->iregion = nw;
            m->n_switches += 1;
            return nw;
        }
    }
    return m->iregion;
}

/* ------------------------------------------------------------------ law */
/* steady_input: minimum-norm Us of (sum B_i) Us = (I + sum A_k) Ys - Y0, residual <= 1e-6 max(1, |rhs|) */
static int steady(const ModelData *m, int region, const double Ys[3], double Us[4], char *why, size_t len) {
    int r = region - 1;
    double iy[3], rhs[3], bu[3];
    qf_matvec(&m->IA[r][0][0], 3, 3, Ys, iy);
    for (int i = 0; i < 3; i++) rhs[i] = iy[i] - m->Y0[r][i];
    if (qf_lstsq(&m->Bsum[r][0][0], 3, 4, rhs, Us) != 0) {
        snprintf(why, len, "steady state unreachable in region %d: sum of B is rank deficient", region);
        return -1;
    }
    qf_matvec(&m->Bsum[r][0][0], 3, 4, Us, bu);
    double emax = 0.0, rmax = 0.0;
    for (int i = 0; i < 3; i++) {
        double e = fabs(bu[i] - rhs[i]);
        if (e > emax) emax = e;
        if (fabs(rhs[i]) > rmax) rmax = fabs(rhs[i]);
    }
    if (emax > 1e-6 * (rmax > 1.0 ? rmax : 1.0)) {
        char b[32];
        snprintf(why, len, "steady state unreachable in region %d: equation residual %s", region, qf_repr_double(emax, b, 32));
        return -1;
    }
    return 0;
}

/* _state: X of sysid.statespace.observer_state from dY (n rows, newest first) and u_hist about Us */
static void state(const ModelData *m, int region, double dY[GS_N_MAX][3], const double Us[4], double *X) {
    int n = m->n, r = region - 1;
    double dU[GS_N_MAX][4], f[3], g[3];
    for (int i = 0; i < n - 1; i++)
        for (int j = 0; j < 4; j++) dU[i][j] = m->u_hist[i][j] - Us[j];
    for (int i = 0; i < 3 * (n + 1); i++) X[i] = 0.0;
    for (int l = 0; l < 3; l++) X[l * (n + 1)] = dY[0][l];
    for (int k = 2; k <= n; k++) {
        double acc[3] = {0.0, 0.0, 0.0};
        for (int i = 0; i < n - k + 1; i++) {
            qf_matvec(&m->F[r][k - 1 + i][0][0], 3, 3, dY[1 + i], f);
            qf_matvec(&m->G[r][k - 1 + i][0][0], 3, 4, dU[i], g);
            for (int l = 0; l < 3; l++) acc[l] = acc[l] + (f[l] + g[l]);
        }
        for (int l = 0; l < 3; l++) X[l * (n + 1) + k - 1] = acc[l];
    }
    for (int l = 0; l < 3; l++) X[l * (n + 1) + n] = m->s[l];
}

static void deviations(const ModelData *m, const double ref[3], double dY[GS_N_MAX][3]) {
    for (int i = 0; i < m->n; i++)
        for (int l = 0; l < 3; l++) dY[i][l] = m->y_hist[i][l] - ref[l];
}

/* Ki = K[:, integral states] negated (4 x 3) */
static void minus_ki(const ModelData *m, int region, double *nKi) {
    int n = m->n;
    for (int i = 0; i < 4; i++)
        for (int l = 0; l < 3; l++) nKi[i * 3 + l] = -m->K[region - 1][i][l * (n + 1) + n];
}

/* _bumpless: s' = s + lstsq(-Ki_new, u_old - u_new) */
static int bumpless(ModelData *m, int old, int nw, const double ref[3], char *why, size_t len) {
    double dY[GS_N_MAX][3], X[GS_NX_MAX], Us[4], kx[4], u_old[4], u_new[4], d[4], nKi[12], ds[3];
    int nx = 3 * (m->n + 1);
    deviations(m, ref, dY);
    int regs[2] = {old, nw};
    double *outs[2] = {u_old, u_new};
    for (int q = 0; q < 2; q++) {
        if (steady(m, regs[q], ref, Us, why, len) != 0) return -1;
        state(m, regs[q], dY, Us, X);
        for (int i = 0; i < 4; i++) kx[i] = qf_dot(m->K[regs[q] - 1][i], X, nx);
        for (int i = 0; i < 4; i++) outs[q][i] = Us[i] - kx[i];
    }
    minus_ki(m, nw, nKi);
    for (int i = 0; i < 4; i++) d[i] = u_old[i] - u_new[i];
    if (qf_lstsq(nKi, 4, 3, d, ds) != 0) {
        snprintf(why, len, "bumpless transfer: the integral columns of region %d's gain are rank deficient", nw);
        return -1;
    }
    for (int l = 0; l < 3; l++) m->s[l] = m->s[l] + ds[l];
    return 0;
}

/* _apply: U = Us - K X, bumpless start, saturation, anti-windup, input history */
static int apply(ModelData *m, int region, const double Us[4], const double ref[3], char *why, size_t len) {
    int n = m->n, nx = 3 * (n + 1), r = region - 1;
    double dY[GS_N_MAX][3], X[GS_NX_MAX], kx[4], u[4];
    deviations(m, ref, dY);
    state(m, region, dY, Us, X);
    if (m->init_integral) {
        double nKi[12], xi[3], kix[4], rest[4], b[4], z[3];
        for (int l = 0; l < 3; l++) xi[l] = X[l * (n + 1) + n];
        for (int i = 0; i < 4; i++) kx[i] = qf_dot(m->K[r][i], X, nx);
        for (int i = 0; i < 4; i++) {
            double s = 0.0;
            for (int l = 0; l < 3; l++) s += m->K[r][i][l * (n + 1) + n] * xi[l];
            kix[i] = s;
        }
        for (int i = 0; i < 4; i++) rest[i] = (Us[i] - kx[i]) + kix[i];
        minus_ki(m, region, nKi);
        for (int i = 0; i < 4; i++) b[i] = m->u[i] - rest[i];
        if (qf_lstsq(nKi, 4, 3, b, z) != 0) {
            snprintf(why, len, "bumpless start: the integral columns of region %d's gain are rank deficient", region);
            return -1;
        }
        for (int l = 0; l < 3; l++) { X[l * (n + 1) + n] = z[l]; m->s[l] = z[l]; }
        m->init_integral = 0;
    }
    for (int i = 0; i < 4; i++) kx[i] = qf_dot(m->K[r][i], X, nx);
    for (int i = 0; i < 4; i++) u[i] = Us[i] - kx[i];
    double vm = m->Vmax;
    int saturated = 0;
    for (int i = 0; i < 4; i++) if (fabs(u[i]) > vm) saturated = 1;
    for (int i = 0; i < 4; i++) u[i] = u[i] > vm ? vm : (u[i] < -vm ? -vm : u[i]);
    if (!saturated)
        for (int l = 0; l < 3; l++) m->s[l] = m->s[l] + dY[0][l];
    for (int i = 0; i < 4; i++) m->u[i] = u[i];
    if (n > 1) {
        for (int k = n - 2; k >= 1; k--)
            for (int j = 0; j < 4; j++) m->u_hist[k][j] = m->u_hist[k - 1][j];
        for (int j = 0; j < 4; j++) m->u_hist[0][j] = u[j];
    }
    return 0;
}

/* _filter_ref: ref_f = a ref_f + (1 - a) ref, snapping to ref within 1e-6 */
static void filter_ref(ModelData *m, const double ref[3]) {
    if (!m->have_ref_f || m->ref_tau <= 0.0) {
        for (int l = 0; l < 3; l++) m->ref_f[l] = ref[l];
        m->have_ref_f = 1;
        return;
    }
    double a = exp(-m->Ts / m->ref_tau), f[3], dmax = 0.0;
    for (int l = 0; l < 3; l++) f[l] = a * m->ref_f[l] + (1.0 - a) * ref[l];
    for (int l = 0; l < 3; l++) if (fabs(f[l] - ref[l]) > dmax) dmax = fabs(f[l] - ref[l]);
    for (int l = 0; l < 3; l++) m->ref_f[l] = dmax < 1e-6 ? ref[l] : f[l];
}

static void push_y(ModelData *m, const double y[3]) {
    if (!m->have_y_hist) {
        for (int i = 0; i < m->n; i++)
            for (int l = 0; l < 3; l++) m->y_hist[i][l] = y[l];
        m->have_y_hist = 1;
        return;
    }
    for (int i = m->n - 1; i >= 1; i--)
        for (int l = 0; l < 3; l++) m->y_hist[i][l] = m->y_hist[i - 1][l];
    for (int l = 0; l < 3; l++) m->y_hist[0][l] = y[l];
}

/* GainScheduledARXController.step */
static int control_step(ModelData *m, const double y[3], const double ref[3], char *why, size_t len) {
    double Us[4], rf[3];
    push_y(m, y);
    filter_ref(m, ref);
    for (int l = 0; l < 3; l++) rf[l] = m->ref_f[l];
    int old = m->iregion;
    int i = schedule(m, y[0], y[1]);
    if (old && i != old && bumpless(m, old, i, rf, why, len) != 0) return -1;
    if (steady(m, i, rf, Us, why, len) != 0) return -1;
    return apply(m, i, Us, rf, why, len);
}

/* reset(u_start) / _reset_history */
static void reset(ModelData *m, const double u_start[4]) {
    m->iregion = 0;
    m->n_switches = 0;
    m->have_y_hist = 0;
    memset(m->y_hist, 0, sizeof m->y_hist);
    memset(m->u_hist, 0, sizeof m->u_hist);
    int rows = m->n - 1 > 1 ? m->n - 1 : 1;
    for (int k = 0; k < rows; k++)
        for (int j = 0; j < 4; j++) m->u_hist[k][j] = u_start[j];
    for (int l = 0; l < 3; l++) m->s[l] = 0.0;
    for (int j = 0; j < 4; j++) m->u[j] = u_start[j];
    m->init_integral = 1;
    m->have_ref_f = 0;
    for (int l = 0; l < 3; l++) m->ref_f[l] = 0.0;
}

static void publish(ModelData *m) {
    m->Vf = m->u[0]; m->Vr = m->u[1]; m->Vl = m->u[2]; m->Vb = m->u[3];
    m->region = (double)m->iregion;
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env) {
    ModelData *m = (ModelData *)data;
    m->clock.ready = 0;
    qf_status st = read_design(m, env);
    if (st != QF_OK) return st;
    if (!(isfinite(m->threshold) && m->threshold >= 0.0)) {
        char b[32];
        env->log(env, QF_ERROR, "ValueError: threshold must be finite and >= 0, got %s",
                 qf_repr_double(m->threshold, b, 32));
        return QF_ERROR;
    }
    double u0[4] = {m->u_start_Vf, m->u_start_Vr, m->u_start_Vl, m->u_start_Vb};
    reset(m, u0);
    qf_ctl_clock_init(&m->clock, start_time, m->Ts);
    publish(m);
    return QF_OK;
}

static qf_status sample_step(void *data, double t, double h, const qf_env *env) {
    ModelData *m = (ModelData *)data;
    int due;
    char why[256];
    qf_status st = qf_ctl_begin(&m->clock, t, h, env, &due);
    if (st != QF_OK || !due) return st;
    double y[3] = {m->pitch, m->roll, m->yaw}, r[3] = {m->pitch_ref, m->roll_ref, m->yaw_ref};
    if (control_step(m, y, r, why, sizeof why) != 0) {
        env->log(env, QF_ERROR, "SteadyStateError: %s", why);
        return QF_ERROR;
    }
    st = qf_ctl_end(&m->clock, t, h, m->u, 4, env);
    if (st != QF_OK) return st;
    publish(m);
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env) {
    const ModelData *m = (const ModelData *)data;
    return qf_ctl_multi_step(sample_step, data, m->clock.ready, m->clock.Ts, t, h, env);
}
