/* RBFARXLQR - MIMO RBF-ARX model-based global LQR of Wu et al. 2013, section 4 (eq. 24-31).
 *
 * C twin of controller_fmu/rbfarx_lqr.py (RbfArxLQRController, with IncrementalLQRCore of
 * controller_fmu/gain_scheduled_arx.py, sysid/rbfarx.py local(), sysid/statespace.py
 * incremental_state_space, observer_state, DareSolver) inside the shell of
 * fmu_support/testbed_controller_shell.py (TestbedControllerShell; its sample clock is the shared
 * native/common/ctlshell.h of every testbed controller): same names, same order of operations.
 *
 * Every sample t:
 *   1. prefilter the setpoint: ref_f(t) = a ref_f(t-1) + (1 - a) ref(t), a = exp(-Ts / ref_tau);
 *   2. steady state (eq. 25) at w_s = ref_f[w_index]: Us = minimum-norm solution of
 *      (sum_i B_i(w_s)) Us = (I - sum_k A_k(w_s)) Ys - C(w_s)   (numpy lstsq; here Householder QR);
 *   3. freeze the model at w = [pitch(t), roll(t)] (eq. 26): every coefficient
 *      c0 + sum_m c_m exp(-||w - Z_m||^2_lambda_m);
 *   4. incremental state space with integral states (eq. 27) and the DARE (eq. 22), warm-started
 *      from the previous sample's P (native/common/dare.c: Newton-Kleinman; cold start by SDA where
 *      Python calls scipy.linalg.solve_discrete_are);
 *   5. U = Us - K X (eq. 29-31), X rebuilt from the last outputs and inputs, x1 = Y - Ys - dC with
 *      dC = C(w) - C(w_s) (fold_dc), integral states frozen while the command saturates.
 * Design data: resources/rbfarx_lqr_design.json (the pythonfmu flavour's file), read by qjson.
 *
 * Where C cannot follow numpy's rounding, it solves the same equations: the DARE (Newton-Kleinman
 * warm start, SDA cold start where Python uses scipy's Schur solver), Us (Householder QR for the
 * minimum-norm solution where numpy's lstsq uses the SVD), the bumpless start (QR least squares).
 * Measured: commands equal to the Python core's to about 1e-12 V (tests/test_native_rbfarx.py).
 * Stricter than Python: Ts <= 0 or a non-finite Ts/Vmax/ref_tau/weight in the design is refused
 * at initialization (Python would fail, or misbehave, later). */
#include "RBFARXLQR.h"
#include "ctlshell.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lu.h"
#include "qfmu.h"
#include "qjson.h"

#define DESIGN_FILE "rbfarx_lqr_design.json"
#define DEFAULT_REF_TAU 0.7
#define STEADY_ATOL 1e-6

const size_t QF_DATA_SIZE = sizeof(ModelData);

void qf_set_start_values(void *data)
{
    ModelData *d = (ModelData *)data;
    d->pitch = 0.0; d->roll = 0.0; d->yaw = 0.0;
    d->pitch_ref = 22.0; d->roll_ref = 20.0; d->yaw_ref = 0.0;
    d->Vf = 0.0; d->Vr = 0.0; d->Vl = 0.0; d->Vb = 0.0;
    d->u_start_Vf = 0.0; d->u_start_Vr = 0.0; d->u_start_Vl = 0.0; d->u_start_Vb = 0.0;
    d->clock.ready = 0;
}

/* ------------------------------------------------------------------ design resource
 *
 * RbfArxLqrDesign.from_json + RbfArxModel.from_dict in named steps, run by read_design in this
 * order; the first fault found is the message (e->msg). */

typedef struct { char msg[512]; } err_t;

static int fail(err_t *e, const char *msg)
{
    snprintf(e->msg, sizeof e->msg, "%s", msg);
    return -1;
}

static int get_int(const qj_value *obj, const char *key, int *out, err_t *e)
{
    const qj_value *v = qj_get(obj, key);
    if (!v) { snprintf(e->msg, sizeof e->msg, "malformed design (KeyError: '%s')", key); return -1; }
    if (v->kind != QJ_NUMBER || v->number != floor(v->number) || fabs(v->number) > 1e6) {
        snprintf(e->msg, sizeof e->msg, "malformed design (%s must be an integer)", key);
        return -1;
    }
    *out = (int)v->number;
    return 0;
}

static int get_num(const qj_value *obj, const char *key, double dflt, int required, double *out, err_t *e)
{
    const qj_value *v = qj_get(obj, key);
    if (!v) {
        if (required) { snprintf(e->msg, sizeof e->msg, "malformed design (KeyError: '%s')", key); return -1; }
        *out = dflt;
        return 0;
    }
    if (v->kind != QJ_NUMBER || !isfinite(v->number)) {
        snprintf(e->msg, sizeof e->msg, "malformed design (%s must be a finite number)", key);
        return -1;
    }
    *out = v->number;
    return 0;
}

static int get_array(const qj_value *obj, const char *key, double *out, size_t n, err_t *e)
{
    char err[200];
    const qj_value *v = qj_get(obj, key);
    if (!v) { snprintf(e->msg, sizeof e->msg, "malformed design (KeyError: '%s')", key); return -1; }
    if (qj_read_doubles(v, out, n, err, sizeof err)) {
        snprintf(e->msg, sizeof e->msg, "malformed design (%s: %s)", key, err);
        return -1;
    }
    return 0;
}

static int all_finite(const double *a, size_t n)
{
    for (size_t i = 0; i < n; i++) if (!isfinite(a[i])) return 0;
    return 1;
}

/* kind = 'RbfArxLqrDesign' holding model = {kind: 'RbfArxModel', ...}: the model object, or NULL */
static const qj_value *design_model(const qj_value *root, err_t *e)
{
    const qj_value *kind = qj_get(root, "kind");
    if (root->kind != QJ_OBJECT || !kind || kind->kind != QJ_STRING || strcmp(kind->string, "RbfArxLqrDesign")) {
        fail(e, "not an RbfArxLqrDesign (missing kind='RbfArxLqrDesign')");
        return NULL;
    }
    const qj_value *m = qj_get(root, "model");
    if (!m) { fail(e, "malformed design (KeyError: 'model')"); return NULL; }
    const qj_value *mk = qj_get(m, "kind");
    if (m->kind != QJ_OBJECT || !mk || mk->kind != QJ_STRING || strcmp(mk->string, "RbfArxModel")) {
        fail(e, "malformed design (ValueError: not an RbfArxModel dictionary)");
        return NULL;
    }
    return m;
}

/* w_index: which outputs form the model index w (1 to RBFARX_MAX_D of pitch, roll, yaw) */
static int read_w_index(ModelData *d, const qj_value *m, err_t *e)
{
    const qj_value *wi = qj_get(m, "w_index");
    if (!wi || wi->kind != QJ_ARRAY) return fail(e, "malformed design (KeyError: 'w_index')");
    if (wi->n < 1 || wi->n > RBFARX_MAX_D) {
        snprintf(e->msg, sizeof e->msg, "model index of %zu outputs: the native FMU takes 1 to %d", wi->n, RBFARX_MAX_D);
        return -1;
    }
    d->dim_w = (int)wi->n;
    for (int i = 0; i < d->dim_w; i++) {
        const qj_value *v = &wi->items[i];
        if (v->kind != QJ_NUMBER || v->number != floor(v->number) || v->number < 0 || v->number >= RBFARX_P)
            return fail(e, "malformed design (w_index entries must be output numbers 0..2)");
        d->w_index[i] = (int)v->number;
    }
    return 0;
}

/* orders ny, nu, nk, h and the model index; n = max(ny, nu + nk - 1) lag states, within the arrays */
static int read_orders(ModelData *d, const qj_value *m, err_t *e)
{
    if (get_int(m, "ny", &d->ny, e) || get_int(m, "nu", &d->nu, e) || get_int(m, "nk", &d->nk, e)
        || get_int(m, "h", &d->h, e))
        return -1;
    if (read_w_index(d, m, e)) return -1;
    if (d->ny < 1 || d->nu < 1 || d->nk < 1 || d->h < 1) {
        snprintf(e->msg, sizeof e->msg, "malformed design (need ny, nu, nk, h >= 1, got %d, %d, %d, %d)",
                 d->ny, d->nu, d->nk, d->h);
        return -1;
    }
    d->n = d->ny > d->nu + d->nk - 1 ? d->ny : d->nu + d->nk - 1;
    if (d->h > RBFARX_MAX_H || d->ny > RBFARX_MAX_NY || d->nu > RBFARX_MAX_NU || d->n > RBFARX_MAX_LAG) {
        snprintf(e->msg, sizeof e->msg, "model too large for the native FMU: h=%d ny=%d nu=%d nk=%d (n=%d); "
                 "limits h<=%d ny<=%d nu<=%d n=max(ny, nu+nk-1)<=%d", d->h, d->ny, d->nu, d->nk, d->n,
                 RBFARX_MAX_H, RBFARX_MAX_NY, RBFARX_MAX_NU, RBFARX_MAX_LAG);
        return -1;
    }
    d->nx = RBFARX_P * (d->n + 1);
    return 0;
}

/* the RBF centres Z_Y, Z_U and scalings lam_Y, lam_U (h x dim_w each; lambda > 0) */
static int read_centres(ModelData *d, const qj_value *m, err_t *e)
{
    int h = d->h, dw = d->dim_w;
    double buf[RBFARX_MAX_H * RBFARX_MAX_D];
    const char *names[4] = {"Z_Y", "lam_Y", "Z_U", "lam_U"};
    double (*dst[4])[RBFARX_MAX_D] = {d->Z_Y, d->lam_Y, d->Z_U, d->lam_U};
    for (int a = 0; a < 4; a++) {
        if (get_array(m, names[a], buf, (size_t)(h * dw), e)) return -1;
        for (int i = 0; i < h; i++)
            for (int j = 0; j < dw; j++) dst[a][i][j] = buf[i * dw + j];
    }
    for (int i = 0; i < h; i++)
        for (int j = 0; j < dw; j++)
            if (!(d->lam_Y[i][j] > 0.0) || !(d->lam_U[i][j] > 0.0)) {
                if (isnan(d->lam_Y[i][j]) || isnan(d->lam_U[i][j])) continue;  /* reported as non-finite later */
                return fail(e, "malformed design (ValueError: scaling factors lambda must be positive)");
            }
    return 0;
}

/* the coefficient weights Cw (h+1, 3), Aw (h+1, ny, 3, 3), Bw (h+1, nu, 3, 4), row-major */
static int read_coefficients(ModelData *d, const qj_value *m, err_t *e)
{
    int hp = d->h + 1;
    double buf[(RBFARX_MAX_H + 1) * RBFARX_MAX_NU * RBFARX_P * RBFARX_M];
    if (get_array(m, "Cw", buf, (size_t)(hp * RBFARX_P), e)) return -1;
    for (int mm = 0; mm < hp; mm++)
        for (int l = 0; l < RBFARX_P; l++) d->Cw[mm][l] = buf[mm * RBFARX_P + l];
    if (get_array(m, "Aw", buf, (size_t)(hp * d->ny * RBFARX_P * RBFARX_P), e)) return -1;
    for (int mm = 0, q = 0; mm < hp; mm++)
        for (int k = 0; k < d->ny; k++)
            for (int l = 0; l < RBFARX_P; l++)
                for (int j = 0; j < RBFARX_P; j++) d->Aw[mm][k][l][j] = buf[q++];
    if (get_array(m, "Bw", buf, (size_t)(hp * d->nu * RBFARX_P * RBFARX_M), e)) return -1;
    for (int mm = 0, q = 0; mm < hp; mm++)
        for (int k = 0; k < d->nu; k++)
            for (int l = 0; l < RBFARX_P; l++)
                for (int j = 0; j < RBFARX_M; j++) d->Bw[mm][k][l][j] = buf[q++];
    return 0;
}

/* every model array finite, else the names of those that are not (as Python lists them) */
static int check_model_finite(const ModelData *d, err_t *e)
{
    char bad[128] = "";
    const struct { const char *name; const double *p; size_t n; } arrs[7] = {
        {"Z_Y", &d->Z_Y[0][0], sizeof d->Z_Y / sizeof(double)}, {"lam_Y", &d->lam_Y[0][0], sizeof d->lam_Y / sizeof(double)},
        {"Z_U", &d->Z_U[0][0], sizeof d->Z_U / sizeof(double)}, {"lam_U", &d->lam_U[0][0], sizeof d->lam_U / sizeof(double)},
        {"Cw", &d->Cw[0][0], sizeof d->Cw / sizeof(double)}, {"Aw", &d->Aw[0][0][0][0], sizeof d->Aw / sizeof(double)},
        {"Bw", &d->Bw[0][0][0][0], sizeof d->Bw / sizeof(double)}};
    for (int a = 0; a < 7; a++)
        if (!all_finite(arrs[a].p, arrs[a].n)) {
            if (bad[0]) strcat(bad, ", ");
            strcat(bad, arrs[a].name);
        }
    if (bad[0]) { snprintf(e->msg, sizeof e->msg, "model arrays with non-finite values: %s", bad); return -1; }
    return 0;
}

/* the LQR weights q_y, q_i, r and the shell's numbers Ts, Vmax, ref_tau, fold_dc */
static int read_tuning(ModelData *d, const qj_value *root, err_t *e)
{
    const char *wn[3] = {"q_y", "q_i", "r"};
    double *wd[3] = {d->q_y, d->q_i, d->r};
    size_t wl[3] = {RBFARX_P, RBFARX_P, RBFARX_M};
    for (int a = 0; a < 3; a++) {
        if (get_array(root, wn[a], wd[a], wl[a], e)) return -1;
        if (!all_finite(wd[a], wl[a])) {
            snprintf(e->msg, sizeof e->msg, "malformed design (%s has non-finite values)", wn[a]);
            return -1;
        }
    }
    if (get_num(root, "Ts", 0.0, 1, &d->Ts, e) || get_num(root, "Vmax", 0.0, 1, &d->Vmax, e)
        || get_num(root, "ref_tau", DEFAULT_REF_TAU, 0, &d->ref_tau, e))
        return -1;
    if (!(d->Ts > 0.0)) return fail(e, "malformed design (Ts must be > 0)");
    const qj_value *fd = qj_get(root, "fold_dc");
    d->fold_dc = 1;
    if (fd) {
        if (fd->kind == QJ_BOOL || fd->kind == QJ_NUMBER) d->fold_dc = fd->number != 0.0;
        else if (fd->kind == QJ_NULL) d->fold_dc = 0;
        else return fail(e, "malformed design (fold_dc must be a boolean)");
    }
    return 0;
}

/* weights(): Q diagonal (q_y on x1, q_i on the integral, 0 on lag states), R = diag(r) */
static void build_weights(ModelData *d)
{
    int n = d->n, nx = d->nx;
    memset(d->Q, 0, sizeof d->Q);
    memset(d->R, 0, sizeof d->R);
    for (int l = 0; l < RBFARX_P; l++) {
        d->Q[(l * (n + 1)) * nx + l * (n + 1)] = d->q_y[l];
        d->Q[(l * (n + 1) + n) * nx + l * (n + 1) + n] = d->q_i[l];
    }
    for (int j = 0; j < RBFARX_M; j++) d->R[j * RBFARX_M + j] = d->r[j];
}

/* RbfArxLqrDesign.from_json + RbfArxModel.from_dict, into d (design part). */
static int read_design(ModelData *d, const qj_value *root, err_t *e)
{
    const qj_value *m = design_model(root, e);
    if (!m || read_orders(d, m, e) || read_centres(d, m, e) || read_coefficients(d, m, e)
        || check_model_finite(d, e) || read_tuning(d, root, e))
        return -1;
    build_weights(d);
    return 0;
}

/* ------------------------------------------------------------------ the RBF-ARX model */

typedef struct {
    double C[RBFARX_P];
    double A[RBFARX_MAX_NY][RBFARX_P][RBFARX_P];
    double B[RBFARX_MAX_NU][RBFARX_P][RBFARX_M];
} local_arx;

/* rbf_basis: g = [1, exp(-||w - Z_m||^2_lam_m)],  ||v||^2_lam = sum_d lam_d v_d^2 */
static void rbf_basis(const ModelData *d, const double *w, double Z[][RBFARX_MAX_D], double lam[][RBFARX_MAX_D],
                      double *g)
{
    g[0] = 1.0;
    for (int m = 0; m < d->h; m++) {
        double d2 = 0.0;
        for (int k = 0; k < d->dim_w; k++) {
            double v = w[k] - Z[m][k];
            d2 += v * v * lam[m][k];
        }
        g[m + 1] = exp(-d2);
    }
}

/* RbfArxModel.local(w): C = gY Cw, A_k = sum_m gY_m Aw[m, k], B_i = sum_m gU_m Bw[m, i] */
static void local_model(const ModelData *d, const double *w, local_arx *loc)
{
    double gY[RBFARX_MAX_H + 1], gU[RBFARX_MAX_H + 1];
    rbf_basis(d, w, (double (*)[RBFARX_MAX_D])d->Z_Y, (double (*)[RBFARX_MAX_D])d->lam_Y, gY);
    rbf_basis(d, w, (double (*)[RBFARX_MAX_D])d->Z_U, (double (*)[RBFARX_MAX_D])d->lam_U, gU);
    int hp = d->h + 1;
    for (int l = 0; l < RBFARX_P; l++) {
        double s = 0.0;
        for (int m = 0; m < hp; m++) s += gY[m] * d->Cw[m][l];
        loc->C[l] = s;
    }
    for (int k = 0; k < d->ny; k++)
        for (int l = 0; l < RBFARX_P; l++)
            for (int j = 0; j < RBFARX_P; j++) {
                double s = 0.0;
                for (int m = 0; m < hp; m++) s += gY[m] * d->Aw[m][k][l][j];
                loc->A[k][l][j] = s;
            }
    for (int k = 0; k < d->nu; k++)
        for (int l = 0; l < RBFARX_P; l++)
            for (int j = 0; j < RBFARX_M; j++) {
                double s = 0.0;
                for (int m = 0; m < hp; m++) s += gU[m] * d->Bw[m][k][l][j];
                loc->B[k][l][j] = s;
            }
}

/* Predictor-form lag matrices padded to n: F_k = A_k (k < ny) else 0; G_k = B_{k-nk+1} on
 * nk-1 <= k < nk-1+nu else 0 (0-based k). */
static const double *F_of(const ModelData *d, const local_arx *loc, int k)
{
    static const double zero[RBFARX_P][RBFARX_P];
    return k < d->ny ? &loc->A[k][0][0] : &zero[0][0];
}

static const double *G_of(const ModelData *d, const local_arx *loc, int k)
{
    static const double zero[RBFARX_P][RBFARX_M];
    int i = k - (d->nk - 1);
    return (i >= 0 && i < d->nu) ? &loc->B[i][0][0] : &zero[0][0];
}

/* incremental_state_space (eq. 27): per output l a block of n + 1 states [x_1..x_n, s] */
static void state_space(const ModelData *d, const local_arx *loc, double *Ass, double *Bss)
{
    int n = d->n, nb = n + 1, nx = d->nx;
    memset(Ass, 0, sizeof(double) * (size_t)(nx * nx));
    memset(Bss, 0, sizeof(double) * (size_t)(nx * RBFARX_M));
    for (int k = 0; k < n; k++) {
        const double *F = F_of(d, loc, k), *G = G_of(d, loc, k);
        for (int l = 0; l < RBFARX_P; l++) {
            int row = l * nb + k;
            for (int j = 0; j < RBFARX_P; j++) Ass[row * nx + j * nb] = F[l * RBFARX_P + j];
            for (int j = 0; j < RBFARX_M; j++) Bss[row * RBFARX_M + j] = G[l * RBFARX_M + j];
            if (k + 1 < n) Ass[row * nx + row + 1] = 1.0;
        }
    }
    for (int l = 0; l < RBFARX_P; l++) {
        Ass[(l * nb + n) * nx + l * nb] = 1.0;       /* s(t+1) = s(t) + x1(t) */
        Ass[(l * nb + n) * nx + l * nb + n] = 1.0;
    }
}

/* ------------------------------------------------------------------ controller core */

static void reset_history(ModelData *d, const double *u_start)
{
    d->have_y = 0;
    int nh = d->n - 1 > 1 ? d->n - 1 : 1;
    for (int i = 0; i < nh; i++)
        for (int j = 0; j < RBFARX_M; j++) d->u_hist[i][j] = u_start[j];
    for (int l = 0; l < RBFARX_P; l++) d->s[l] = 0.0;
    for (int j = 0; j < RBFARX_M; j++) d->u[j] = u_start[j];
    d->init_integral = 1;
    d->have_ref_f = 0;
}

static void push_y(ModelData *d, const double *y)
{
    if (!d->have_y) {
        for (int i = 0; i < d->n; i++) memcpy(d->y_hist[i], y, sizeof(double) * RBFARX_P);
        d->have_y = 1;
    } else {
        memmove(d->y_hist[1], d->y_hist[0], sizeof(double) * RBFARX_P * (size_t)(d->n - 1));
        memcpy(d->y_hist[0], y, sizeof(double) * RBFARX_P);
    }
}

/* _filter_ref: ref_f = a ref_f + (1 - a) ref, a = exp(-Ts/ref_tau); snaps to ref within 1e-6 */
static void filter_ref(ModelData *d, const double *ref)
{
    if (!d->have_ref_f || d->ref_tau <= 0.0) {
        memcpy(d->ref_f, ref, sizeof(double) * RBFARX_P);
        d->have_ref_f = 1;
        return;
    }
    double a = exp(-d->Ts / d->ref_tau), f[RBFARX_P], big = 0.0;
    for (int l = 0; l < RBFARX_P; l++) {
        f[l] = a * d->ref_f[l] + (1.0 - a) * ref[l];
        double e = fabs(f[l] - ref[l]);
        if (e > big) big = e;
    }
    memcpy(d->ref_f, big < 1e-6 ? ref : f, sizeof(double) * RBFARX_P);
}

/* steady(ref) = RbfArxModel.steady_state(ref, atol=1e-6): Us and C(w_s) */
static int steady(ModelData *d, const double *ref, char *msg, size_t len)
{
    if (d->have_steady && memcmp(d->steady_key, ref, sizeof d->steady_key) == 0) return 0;
    double ws[RBFARX_MAX_D];
    for (int k = 0; k < d->dim_w; k++) ws[k] = ref[d->w_index[k]];
    local_arx loc;
    local_model(d, ws, &loc);
    /* rhs = (I - sum_k A_k) Ys - C;  Bsum = sum_i B_i */
    double Asum[RBFARX_P][RBFARX_P], Bsum[RBFARX_P * RBFARX_M], rhs[RBFARX_P], Us[RBFARX_M];
    for (int l = 0; l < RBFARX_P; l++)
        for (int j = 0; j < RBFARX_P; j++) {
            double s = loc.A[0][l][j];
            for (int k = 1; k < d->ny; k++) s += loc.A[k][l][j];
            Asum[l][j] = (l == j ? 1.0 : 0.0) - s;
        }
    for (int l = 0; l < RBFARX_P; l++)
        for (int j = 0; j < RBFARX_M; j++) {
            double s = loc.B[0][l][j];
            for (int k = 1; k < d->nu; k++) s += loc.B[k][l][j];
            Bsum[l * RBFARX_M + j] = s;
        }
    double rmax = 0.0;
    for (int l = 0; l < RBFARX_P; l++) {
        double s = 0.0;
        for (int j = 0; j < RBFARX_P; j++) s += Asum[l][j] * ref[j];
        rhs[l] = s - loc.C[l];
        if (fabs(rhs[l]) > rmax) rmax = fabs(rhs[l]);
    }
    int rc = qf_lu_minnorm(RBFARX_P, RBFARX_M, Bsum, rhs, Us);
    double emax = 0.0, err[RBFARX_P];
    for (int l = 0; l < RBFARX_P; l++) {
        double s = 0.0;
        for (int j = 0; j < RBFARX_M; j++) s += Bsum[l * RBFARX_M + j] * Us[j];
        err[l] = s - rhs[l];
        if (!(fabs(err[l]) <= emax)) emax = fabs(err[l]);
    }
    if (rc != 0 || !(emax <= STEADY_ATOL * (rmax > 1.0 ? rmax : 1.0)) || !all_finite(Us, RBFARX_M)) {
        char b[6][32];
        snprintf(msg, len, "SteadyStateError: steady state unreachable for the setpoint (%s, %s, %s): "
                 "sum of B is rank deficient, equation residual [%s %s %s]", qf_repr_double(ref[0], b[0], 32),
                 qf_repr_double(ref[1], b[1], 32), qf_repr_double(ref[2], b[2], 32),
                 qf_repr_double(err[0], b[3], 32), qf_repr_double(err[1], b[4], 32), qf_repr_double(err[2], b[5], 32));
        return -1;
    }
    memcpy(d->steady_key, ref, sizeof d->steady_key);
    memcpy(d->Us, Us, sizeof d->Us);
    memcpy(d->C_s, loc.C, sizeof d->C_s);
    d->have_steady = 1;
    return 0;
}

/* observer_state: x_1 = dY(t), x_k = sum_{i=0}^{n-k} F_{k+i} dY(t-1-i) + G_{k+i} dU(t-1-i), s */
static void observer_state(const ModelData *d, const local_arx *loc, double dY[][RBFARX_P],
                           double dU[][RBFARX_M], double *X)
{
    int n = d->n, nb = n + 1;
    for (int l = 0; l < RBFARX_P; l++) X[l * nb] = dY[0][l];
    for (int k = 2; k <= n; k++) {
        double acc[RBFARX_P] = {0.0, 0.0, 0.0};
        for (int i = 0; i <= n - k; i++) {
            const double *F = F_of(d, loc, k - 1 + i), *G = G_of(d, loc, k - 1 + i);
            for (int l = 0; l < RBFARX_P; l++) {
                double fy = 0.0, gu = 0.0;
                for (int j = 0; j < RBFARX_P; j++) fy += F[l * RBFARX_P + j] * dY[1 + i][j];
                for (int j = 0; j < RBFARX_M; j++) gu += G[l * RBFARX_M + j] * dU[i][j];
                acc[l] += fy + gu;
            }
        }
        for (int l = 0; l < RBFARX_P; l++) X[l * nb + k - 1] = acc[l];
    }
    for (int l = 0; l < RBFARX_P; l++) X[l * nb + n] = d->s[l];
}

/* IncrementalLQRCore._apply: U = Us - K X, bumpless start of the integrators, anti-windup */
static int apply(ModelData *d, const local_arx *loc, const double *offset, char *msg, size_t len)
{
    int n = d->n, nb = n + 1, nx = d->nx;
    double dY[RBFARX_MAX_LAG][RBFARX_P], dU[RBFARX_MAX_LAG][RBFARX_M], X[RBFARX_MAX_NX], u[RBFARX_M];
    const double *Us = d->Us, *K = d->K, *Ys = d->ref_f;
    for (int i = 0; i < n; i++)
        for (int l = 0; l < RBFARX_P; l++) {
            dY[i][l] = d->y_hist[i][l] - Ys[l];
            if (offset) dY[i][l] = dY[i][l] - offset[l];
        }
    for (int i = 0; i < n - 1; i++)
        for (int j = 0; j < RBFARX_M; j++) dU[i][j] = d->u_hist[i][j] - Us[j];
    observer_state(d, loc, dY, dU, X);
    if (d->init_integral) {
        /* z = lstsq(-Ki, u - rest), rest = Us - K X + Ki X[idx] */
        double mKi[RBFARX_M * RBFARX_P], b[RBFARX_M], z[RBFARX_P];
        for (int i = 0; i < RBFARX_M; i++) {
            double kx = 0.0, kix = 0.0;
            for (int j = 0; j < nx; j++) kx += K[i * nx + j] * X[j];
            for (int l = 0; l < RBFARX_P; l++) {
                double kil = K[i * nx + l * nb + n];
                mKi[i * RBFARX_P + l] = -kil;
                kix += kil * X[l * nb + n];
            }
            double rest = Us[i] - kx + kix;
            b[i] = d->u[i] - rest;
        }
        if (qf_lu_lstsq(RBFARX_M, RBFARX_P, mKi, b, z) != 0) {
            snprintf(msg, len, "LinAlgError: bumpless start: the integral gains are rank deficient");
            return -1;
        }
        for (int l = 0; l < RBFARX_P; l++) { X[l * nb + n] = z[l]; d->s[l] = z[l]; }
        d->init_integral = 0;
    }
    int saturated = 0;
    for (int i = 0; i < RBFARX_M; i++) {
        double kx = 0.0;
        for (int j = 0; j < nx; j++) kx += K[i * nx + j] * X[j];
        u[i] = Us[i] - kx;
        if (fabs(u[i]) > d->Vmax) saturated = 1;
    }
    for (int i = 0; i < RBFARX_M; i++) {   /* np.clip(u, -Vmax, Vmax) */
        if (u[i] < -d->Vmax) u[i] = -d->Vmax;
        if (u[i] > d->Vmax) u[i] = d->Vmax;
    }
    if (!saturated)
        for (int l = 0; l < RBFARX_P; l++) d->s[l] = d->s[l] + dY[0][l];
    memcpy(d->u, u, sizeof d->u);
    if (n > 1) {
        memmove(d->u_hist[1], d->u_hist[0], sizeof(double) * RBFARX_M * (size_t)(n - 2));
        memcpy(d->u_hist[0], u, sizeof d->u);
    }
    return 0;
}

/* RbfArxLQRController.step */
static int controller_step(ModelData *d, const double *y, const double *ref_in, char *msg, size_t len)
{
    push_y(d, y);
    filter_ref(d, ref_in);
    double ref[RBFARX_P];
    memcpy(ref, d->ref_f, sizeof ref);
    if (steady(d, ref, msg, len)) return -1;
    double w[RBFARX_MAX_D];
    for (int k = 0; k < d->dim_w; k++) w[k] = y[d->w_index[k]];
    local_arx loc;
    local_model(d, w, &loc);
    double A[RBFARX_MAX_NX * RBFARX_MAX_NX], B[RBFARX_MAX_NX * RBFARX_M];
    state_space(d, &loc, A, B);
    /* DareSolver.solve: warm from the previous P, cold when there is none or it fails */
    qf_dare_opts o;
    qf_dare_default_opts(&o);
    d->n_calls++;
    int rc = qf_dare_solve(d->nx, RBFARX_M, A, B, d->Q, d->R, d->have_P ? d->P : NULL, &o, d->P, d->K, &d->dare_info);
    if (d->dare_info.cold) d->n_fallback++;
    if (rc != QF_DARE_OK) {
        char b0[32], b1[32];
        snprintf(msg, len, "DARE of the model linearised at w = (%s, %s) not solved: %s", qf_repr_double(w[0], b0, sizeof b0),
                 qf_repr_double(d->dim_w > 1 ? w[1] : NAN, b1, sizeof b1), qf_dare_strerror(rc));
        return -1;
    }
    d->have_P = 1;
    d->have_K = 1;
    double offset[RBFARX_P];
    for (int l = 0; l < RBFARX_P; l++) offset[l] = loc.C[l] - d->C_s[l];
    return apply(d, &loc, d->fold_dc ? offset : NULL, msg, len);
}

/* ------------------------------------------------------------------ qfmu interface */

/* RBFARXLQR.make_controller's read of resources/rbfarx_lqr_design.json, checked into d */
static qf_status load_design(ModelData *d, const qf_env *env)
{
    char path[4096], err[256];
    if (!env->resource_dir) {
        env->log(env, QF_ERROR, "cannot read resource '%s' of RBFARXLQR: resource '%s': "
                 "the FMU instance has no resources folder", DESIGN_FILE, DESIGN_FILE);
        return QF_ERROR;
    }
    snprintf(path, sizeof path, "%s/%s", env->resource_dir, DESIGN_FILE);
    FILE *f = fopen(path, "rb");
    if (!f) {
        env->log(env, QF_ERROR, "cannot read resource '%s' of RBFARXLQR: resource '%s' "
                 "not found in %s", DESIGN_FILE, DESIGN_FILE, env->resource_dir);
        return QF_ERROR;
    }
    fclose(f);
    char *text = qj_read_file(path, err, sizeof err);
    if (!text) {
        env->log(env, QF_ERROR, "cannot read resource '%s' of RBFARXLQR: %s", DESIGN_FILE, err);
        return QF_ERROR;
    }
    qj_value root;
    memset(&root, 0, sizeof root);
    int rc = qj_parse(text, &root, err, sizeof err);
    free(text);
    if (rc) {
        env->log(env, QF_ERROR, "resource '%s' of RBFARXLQR is corrupt: not valid JSON (%s)", DESIGN_FILE, err);
        return QF_ERROR;
    }
    err_t e;
    e.msg[0] = '\0';
    rc = read_design(d, &root, &e);
    qj_free(&root);
    if (rc) {
        env->log(env, QF_ERROR, "resource '%s' of RBFARXLQR is corrupt: %s", DESIGN_FILE, e.msg);
        return QF_ERROR;
    }
    return QF_OK;
}

static void publish(ModelData *d)
{
    d->Vf = d->u[0]; d->Vr = d->u[1]; d->Vl = d->u[2]; d->Vb = d->u[3];
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    d->clock.ready = 0;
    qf_status st = load_design(d, env);
    if (st != QF_OK) return st;
    /* RbfArxLQRController(design, u_start): solver reset, K None, history */
    double u0[RBFARX_M] = {d->u_start_Vf, d->u_start_Vr, d->u_start_Vl, d->u_start_Vb};
    d->have_P = 0;
    d->have_K = 0;
    d->have_steady = 0;
    d->n_calls = 0;
    d->n_fallback = 0;
    memset(&d->dare_info, 0, sizeof d->dare_info);
    reset_history(d, u0);
    qf_ctl_clock_init(&d->clock, start_time, d->Ts);  /* TestbedControllerShell.initialize */
    publish(d);
    return QF_OK;
}

/* TestbedControllerShell._sample_step (h <= Ts: qf_ctl_multi_step cut the step) */
static qf_status sample_step(void *data, double t, double h, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    char msg[600];
    int due;
    qf_status st = qf_ctl_begin(&d->clock, t, h, env, &due);
    if (st != QF_OK || !due) return st;
    double y[RBFARX_P] = {d->pitch, d->roll, d->yaw}, ref[RBFARX_P] = {d->pitch_ref, d->roll_ref, d->yaw_ref};
    if (controller_step(d, y, ref, msg, sizeof msg)) {
        env->log(env, QF_ERROR, "%s", msg);
        return QF_ERROR;
    }
    st = qf_ctl_end(&d->clock, t, h, d->u, RBFARX_M, env);
    if (st != QF_OK) return st;
    publish(d);
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env) {
    const ModelData *d = (const ModelData *)data;
    return qf_ctl_multi_step(sample_step, data, d->clock.ready, d->clock.Ts, t, h, env);
}
