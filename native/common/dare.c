/* dare - see dare.h. Plain double loops on small dense row-major matrices, no heap. */
#include "dare.h"

#include <math.h>
#include <string.h>

#include "lu.h"

#define NN (QF_DARE_MAX_N * QF_DARE_MAX_N)
#define NM (QF_DARE_MAX_N * QF_DARE_MAX_M)
#define MM (QF_DARE_MAX_M * QF_DARE_MAX_M)

void qf_dare_default_opts(qf_dare_opts *o)
{
    o->max_newton = 4;
    o->tol = 1e-10;
    o->max_doublings = 40;
    o->stein_tol = 1e-17;
    o->max_sda = 60;
    o->sda_tol = 1e-14;
}

const char *qf_dare_strerror(int rc)
{
    switch (rc) {
    case QF_DARE_OK: return "converged";
    case QF_DARE_BAD_SIZE: return "matrix size out of range";
    case QF_DARE_NO_CONVERGENCE: return "no convergence within the iteration cap";
    case QF_DARE_SINGULAR: return "singular matrix (R + B'PB, R or I + GH)";
    case QF_DARE_NOT_FINITE: return "non-finite values";
    default: return "unknown error";
    }
}

/* c (r x q) = a (r x k) b (k x q) */
static void mm(int r, int k, int q, const double *a, const double *b, double *c)
{
    for (int i = 0; i < r; i++) {
        double *ci = c + i * q;
        for (int j = 0; j < q; j++) ci[j] = 0.0;
        for (int p = 0; p < k; p++) {
            double s = a[i * k + p];
            const double *bp = b + p * q;
            for (int j = 0; j < q; j++) ci[j] += s * bp[j];
        }
    }
}

/* c (r x q) = a' b with a (k x r), b (k x q) */
static void mtm(int r, int k, int q, const double *a, const double *b, double *c)
{
    for (int i = 0; i < r * q; i++) c[i] = 0.0;
    for (int p = 0; p < k; p++) {
        const double *bp = b + p * q;
        for (int i = 0; i < r; i++) {
            double s = a[p * r + i];
            double *ci = c + i * q;
            for (int j = 0; j < q; j++) ci[j] += s * bp[j];
        }
    }
}

/* c (r x q) = a b' for a (r x k), b (q x k): every entry a dot product of two contiguous rows,
 * 2 x 2 blocks of them at a time (the Stein doubling's kernel). upper: only j >= i (r == q),
 * accumulated into c (c += a b') instead of stored. */
static void dots(int r, int q, int k, const double *restrict a, const double *restrict b, double *restrict c,
                 int upper)
{
    int i = 0;
    for (; i + 1 < r; i += 2) {
        const double *a0 = a + i * k, *a1 = a0 + k;
        int j = upper ? i : 0;
        for (; j + 1 < q; j += 2) {
            const double *b0 = b + j * k, *b1 = b0 + k;
            double s00 = 0.0, s01 = 0.0, s10 = 0.0, s11 = 0.0;
            for (int p = 0; p < k; p++) {
                double x0 = a0[p], x1 = a1[p], y0 = b0[p], y1 = b1[p];
                s00 += x0 * y0; s01 += x0 * y1; s10 += x1 * y0; s11 += x1 * y1;
            }
            if (upper) {
                c[i * q + j] += s00; c[i * q + j + 1] += s01; c[(i + 1) * q + j + 1] += s11;
                if (j > i) c[(i + 1) * q + j] += s10;
            } else {
                c[i * q + j] = s00; c[i * q + j + 1] = s01; c[(i + 1) * q + j] = s10; c[(i + 1) * q + j + 1] = s11;
            }
        }
        for (; j < q; j++) {
            const double *b0 = b + j * k;
            double s0 = 0.0, s1 = 0.0;
            for (int p = 0; p < k; p++) { s0 += a0[p] * b0[p]; s1 += a1[p] * b0[p]; }
            if (upper) { c[i * q + j] += s0; c[(i + 1) * q + j] += s1; }
            else { c[i * q + j] = s0; c[(i + 1) * q + j] = s1; }
        }
    }
    for (; i < r; i++) {
        const double *a0 = a + i * k;
        for (int j = upper ? i : 0; j < q; j++) {
            const double *b0 = b + j * k;
            double s = 0.0;
            for (int p = 0; p < k; p++) s += a0[p] * b0[p];
            if (upper) c[i * q + j] += s; else c[i * q + j] = s;
        }
    }
}

/* c (n x n) = a (n x k) b', b (n x k) */
static void mmt(int n, int k, const double *a, const double *b, double *c)
{
    dots(n, n, k, a, b, c, 0);
}

static void transpose(int r, int q, const double *a, double *t)
{
    for (int i = 0; i < r; i++)
        for (int j = 0; j < q; j++) t[j * r + i] = a[i * q + j];
}

static double fro(int len, const double *a)
{
    double s = 0.0;
    for (int i = 0; i < len; i++) s += a[i] * a[i];
    return sqrt(s);
}

static double fro_diff(int len, const double *a, const double *b)
{
    double s = 0.0;
    for (int i = 0; i < len; i++) { double d = a[i] - b[i]; s += d * d; }
    return sqrt(s);
}

static int all_finite(int len, const double *a)
{
    for (int i = 0; i < len; i++) if (!isfinite(a[i])) return 0;
    return 1;
}

static void symmetrize(int n, double *x)
{
    for (int i = 0; i < n; i++)
        for (int j = i + 1; j < n; j++) {
            double v = 0.5 * (x[i * n + j] + x[j * n + i]);
            x[i * n + j] = v; x[j * n + i] = v;
        }
}

/* K = (R + B'PB)^-1 B'PA (Python _gain) */
static int gain(int n, int m, const double *A, const double *B, const double *R, const double *P, double *K)
{
    double BtP[NM], S[MM], work[MM];
    mtm(m, n, n, B, P, BtP);            /* B'P (m x n) */
    mm(m, n, m, BtP, B, S);             /* B'PB */
    for (int i = 0; i < m * m; i++) S[i] += R[i];
    mm(m, n, n, BtP, A, K);             /* B'PA */
    if (qf_lu_solve_dense(m, S, n, K, work)) return QF_DARE_SINGULAR;
    return all_finite(m * n, K) ? QF_DARE_OK : QF_DARE_NOT_FINITE;
}

double qf_dare_residual(int n, int m, const double *A, const double *B, const double *Q, const double *R,
                        const double *P)
{
    double BtP[NM], S[MM], BtPA[NM], X[NM], T[NN], res[NN], work[MM];
    if (n < 1 || n > QF_DARE_MAX_N || m < 1 || m > QF_DARE_MAX_M) return INFINITY;
    mtm(m, n, n, B, P, BtP);
    mm(m, n, m, BtP, B, S);
    for (int i = 0; i < m * m; i++) S[i] += R[i];
    mm(m, n, n, BtP, A, BtPA);
    memcpy(X, BtPA, sizeof(double) * (size_t)(m * n));
    if (qf_lu_solve_dense(m, S, n, X, work)) return INFINITY;
    mtm(n, n, n, A, P, T);              /* A'P */
    mm(n, n, n, T, A, res);             /* A'PA */
    double G[NN];
    mtm(n, m, n, BtPA, X, G);           /* (B'PA)' S^-1 B'PA */
    for (int i = 0; i < n * n; i++) res[i] = Q[i] + res[i] - G[i] - P[i];
    double np = fro(n * n, P);
    double r = fro(n * n, res) / (np > 1.0 ? np : 1.0);
    return isfinite(r) ? r : INFINITY;
}

static int check_sizes(int n, int m)
{
    return n >= 1 && n <= QF_DARE_MAX_N && m >= 1 && m <= QF_DARE_MAX_M;
}

/* Riccati residual and gain at a symmetric P, with At = A':
 *   K = S^-1 B'PA, S = R + B'PB,   N = Q + A'PA - (B'PA)' K - P   (N symmetric)
 * Products as row dot products (P symmetric: row p of P is its column p). */
static int riccati(int n, int m, const double *At, const double *B, const double *Q,
                   const double *R, const double *P, double *N, double *K)
{
    double Bt[NM], BtP[NM], S[MM], W[NN], G[NM], work[MM];
    transpose(n, m, B, Bt);
    dots(m, n, n, Bt, P, BtP, 0);       /* B'P:   [i][p] = B[:,i] . P[p] */
    dots(m, m, n, BtP, Bt, S, 0);       /* B'PB */
    for (int i = 0; i < m * m; i++) S[i] += R[i];
    dots(m, n, n, BtP, At, K, 0);       /* B'PA:  [i][j] = B'P[i] . A[:,j] */
    memcpy(G, K, sizeof(double) * (size_t)(m * n));   /* B'PA */
    if (qf_lu_solve_dense(m, S, n, K, work)) return QF_DARE_SINGULAR;
    dots(n, n, n, At, P, W, 0);         /* A'P:   [j][p] = A[:,j] . P[p] */
    for (int i = 0; i < n * n; i++) N[i] = 0.0;
    dots(n, n, n, W, At, N, 1);         /* A'PA, upper triangle */
    for (int i = 0; i < n; i++)         /* N = Q + A'PA - (B'PA)' K - P */
        for (int j = i; j < n; j++) {
            double s = 0.0;
            for (int r = 0; r < m; r++) s += G[r * n + i] * K[r * n + j];
            double v = Q[i * n + j] + N[i * n + j] - s - P[i * n + j];
            N[i * n + j] = v; N[j * n + i] = v;
        }
    return all_finite(m * n, K) && all_finite(n * n, N) ? QF_DARE_OK : QF_DARE_NOT_FINITE;
}

/* Newton correction D = Acl' D Acl + N by Smith doubling, D <- D + Ak' D Ak with Ak = Acl^(2^j),
 * stopped when the rest of the series is below stein_tol max(1, ||P||) (estimated from the decay of
 * the added terms, or bounded by ||Ak||_F^2 ||D||_F).
 * pw[j n^2 ..] holds Ak' of level j; *npw levels are valid. fresh: compute the levels from
 * Acl (stored as far as they fit); else reuse the stored ones (the Acl of an earlier Newton step,
 * once the gain has stopped moving: a chord step, exact to second order). */
#define POW_STORE 6144
static int stein_correction(int n, const double *Acl, const double *N, double pnorm, int fresh,
                            double *pw, int *npw, const qf_dare_opts *o, double *D, int *doublings)
{
    double Ak[NN], At[NN], T[NN], A2[NN], E[NN];
    int nn = n * n, fit = POW_STORE / nn;
    double scale = pnorm > 1.0 ? pnorm : 1.0;
    memcpy(D, N, sizeof(double) * (size_t)nn);
    if (fresh) {
        memcpy(Ak, Acl, sizeof(double) * (size_t)nn);
        transpose(n, n, Ak, At);
        *npw = 0;
        if (fit > 0) { memcpy(pw, At, sizeof(double) * (size_t)nn); *npw = 1; }
    } else {
        memcpy(At, pw, sizeof(double) * (size_t)nn);
    }
    double e_prev = INFINITY;
    for (int j = 0; j < o->max_doublings; j++) {
        dots(n, n, n, At, D, T, 0);     /* T = Ak' D      [i][p] = Ak[:,i] . D[p] */
        for (int i = 0; i < n; i++)     /* E = T Ak: D += E (upper triangle, mirrored) */
            for (int k = 0; k < n; k++) E[i * n + k] = 0.0;
        dots(n, n, n, T, At, E, 1);
        double e = 0.0;
        for (int i = 0; i < n; i++)
            for (int k = i; k < n; k++) {
                double v = E[i * n + k];
                D[i * n + k] += v;
                if (k > i) D[k * n + i] = D[i * n + k];
                e += (k > i ? 2.0 : 1.0) * v * v;
            }
        e = sqrt(e);                    /* ||E||_F: the 2^j terms just added */
        (*doublings)++;
        if (!all_finite(nn, D)) return QF_DARE_NO_CONVERGENCE;
        /* Once the terms fall super-exponentially, E_j+1 ~ E_j (E_j / E_j-1)^2 (measured here: within
         * a factor 2); stop when that is below the cut, without squaring Ak once more. */
        if (j > 0 && e <= 0.5 * e_prev && e * (e / e_prev) * (e / e_prev) <= o->stein_tol * scale) return QF_DARE_OK;
        e_prev = e;
        /* the next level Ak^2 */
        if (!fresh && j + 1 < *npw) {
            memcpy(At, pw + (size_t)(j + 1) * (size_t)nn, sizeof(double) * (size_t)nn);
        } else {
            if (!fresh) transpose(n, n, At, Ak);   /* stored levels exhausted: continue from the last */
            fresh = 1;
            dots(n, n, n, Ak, At, A2, 0);          /* Ak Ak: [i][j] = Ak[i] . Ak[:,j] */
            memcpy(Ak, A2, sizeof(double) * (size_t)nn);
            transpose(n, n, Ak, At);
            if (j + 1 == *npw && *npw < fit) {
                memcpy(pw + (size_t)(*npw) * (size_t)nn, At, sizeof(double) * (size_t)nn);
                (*npw)++;
            }
        }
        /* the rigorous cut: the rest of the series is at most about ||Ak||_F^2 ||D||_F */
        double a = fro(nn, At);
        if (!(a < 1e150)) return QF_DARE_NO_CONVERGENCE;   /* unstable Acl, or NaN */
        if (a * a * fro(nn, D) <= o->stein_tol * scale) return QF_DARE_OK;
    }
    return QF_DARE_NO_CONVERGENCE;
}

int qf_dare_newton(int n, int m, const double *A, const double *B, const double *Q, const double *R,
                   const double *P0, const qf_dare_opts *o, double *P, double *K, qf_dare_info *info)
{
    /* Newton-Kleinman (Hewer) in correction form: K_k = gain(P_k), Acl = A - B K_k,
     * P_k+1 = P_k + D with D = Acl' D Acl + Res(P_k): the same P_k+1 as the Stein equation
     * P = Acl' P Acl + Q + K'RK of sysid.statespace._newton_from, the correction's series summed
     * only as far as it matters. Converged when ||D||_F <= tol max(1, ||P||_F); then the DARE
     * residual must be <= 1e3 tol, as in Python. */
    double At[NN], Pk[NN], N[NN], Kc[NM], Acl[NN], D[NN], pw[POW_STORE];
    int npw = 0;
    if (!check_sizes(n, m)) return QF_DARE_BAD_SIZE;
    if (!all_finite(n * n, P0)) return QF_DARE_NOT_FINITE;
    transpose(n, n, A, At);
    memcpy(Pk, P0, sizeof(double) * (size_t)(n * n));
    symmetrize(n, Pk);
    int rc = riccati(n, m, At, B, Q, R, Pk, N, Kc);
    if (rc) return rc;
    double prev_rel = INFINITY;
    for (int it = 0; it < o->max_newton; it++) {
        mm(n, m, n, B, Kc, Acl);
        for (int i = 0; i < n * n; i++) Acl[i] = A[i] - Acl[i];
        info->newton_steps++;
        int fresh = !(prev_rel <= 1e-5 && npw > 0);
        rc = stein_correction(n, Acl, N, fro(n * n, Pk), fresh, pw, &npw, o, D, &info->doublings);
        if (rc) return rc;
        for (int i = 0; i < n * n; i++) Pk[i] += D[i];
        double np = fro(n * n, Pk), scale = np > 1.0 ? np : 1.0;
        double rel = fro(n * n, D) / scale;
        rc = riccati(n, m, At, B, Q, R, Pk, N, Kc);
        if (rc) return rc;
        if (rel <= o->tol) {
            double res = fro(n * n, N) / scale;
            if (!(res <= 1e3 * o->tol)) return QF_DARE_NO_CONVERGENCE;
            info->residual = res;
            memcpy(P, Pk, sizeof(double) * (size_t)(n * n));
            memcpy(K, Kc, sizeof(double) * (size_t)(m * n));
            return QF_DARE_OK;
        }
        prev_rel = rel;
    }
    return QF_DARE_NO_CONVERGENCE;
}

int qf_dare_sda(int n, int m, const double *A, const double *B, const double *Q, const double *R,
                const qf_dare_opts *o, double *P, double *K, qf_dare_info *info)
{
    double Ak[NN], G[NN], H[NN], W[NN], X1[NN], X2[NN], T[NN], An[NN], Hn[NN], RB[NM], work[NN];
    int piv[QF_DARE_MAX_N];
    if (!check_sizes(n, m)) return QF_DARE_BAD_SIZE;
    info->cold = 1;
    /* G = B R^-1 B' */
    for (int i = 0; i < m; i++)
        for (int j = 0; j < n; j++) RB[i * n + j] = B[j * m + i];
    if (qf_lu_solve_dense(m, R, n, RB, work)) return QF_DARE_SINGULAR;
    mm(n, m, n, B, RB, G);
    symmetrize(n, G);
    memcpy(H, Q, sizeof(double) * (size_t)(n * n));
    symmetrize(n, H);
    memcpy(Ak, A, sizeof(double) * (size_t)(n * n));
    int done = 0;
    for (int it = 0; it < o->max_sda && !done; it++) {
        info->sda_steps++;
        /* W = I + G H;  X1 = W^-1 A_k, X2 = W^-1 G_k */
        mm(n, n, n, G, H, W);
        for (int i = 0; i < n; i++) W[i * n + i] += 1.0;
        if (qf_lu_factor(n, W, piv)) return QF_DARE_SINGULAR;
        memcpy(X1, Ak, sizeof(double) * (size_t)(n * n));
        memcpy(X2, G, sizeof(double) * (size_t)(n * n));
        qf_lu_solve(n, W, piv, n, X1);
        qf_lu_solve(n, W, piv, n, X2);
        /* A_k+1 = A_k X1;  G_k+1 = G_k + A_k X2 A_k';  H_k+1 = H_k + A_k' H_k X1 */
        mm(n, n, n, Ak, X1, An);
        mm(n, n, n, Ak, X2, T);
        mmt(n, n, T, Ak, W);
        for (int i = 0; i < n * n; i++) G[i] += W[i];
        symmetrize(n, G);
        mm(n, n, n, H, X1, T);
        mtm(n, n, n, Ak, T, Hn);
        for (int i = 0; i < n * n; i++) Hn[i] += H[i];
        symmetrize(n, Hn);
        if (!all_finite(n * n, Hn) || !all_finite(n * n, An) || !all_finite(n * n, G))
            return QF_DARE_NOT_FINITE;
        double nh = fro(n * n, Hn);
        done = fro_diff(n * n, Hn, H) <= o->sda_tol * nh;
        memcpy(H, Hn, sizeof(double) * (size_t)(n * n));
        memcpy(Ak, An, sizeof(double) * (size_t)(n * n));
    }
    if (!done) return QF_DARE_NO_CONVERGENCE;
    /* polish: Newton-Kleinman from the SDA solution (one step when SDA was accurate) */
    int rc = qf_dare_newton(n, m, A, B, Q, R, H, o, P, K, info);
    if (rc == QF_DARE_OK) return rc;
    double Kc[NM];
    rc = gain(n, m, A, B, R, H, Kc);
    if (rc) return rc;
    double res = qf_dare_residual(n, m, A, B, Q, R, H);
    if (!(res <= 1e3 * o->tol)) return QF_DARE_NO_CONVERGENCE;
    info->residual = res;
    memcpy(P, H, sizeof(double) * (size_t)(n * n));
    memcpy(K, Kc, sizeof(double) * (size_t)(m * n));
    return QF_DARE_OK;
}

int qf_dare_solve(int n, int m, const double *A, const double *B, const double *Q, const double *R,
                  const double *P0, const qf_dare_opts *o, double *P, double *K, qf_dare_info *info)
{
    memset(info, 0, sizeof *info);
    if (!check_sizes(n, m)) return QF_DARE_BAD_SIZE;
    if (P0 != NULL) {
        if (qf_dare_newton(n, m, A, B, Q, R, P0, o, P, K, info) == QF_DARE_OK) return QF_DARE_OK;
        info->warm_failed = 1;
    }
    return qf_dare_sda(n, m, A, B, Q, R, o, P, K, info);
}
