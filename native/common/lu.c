/* lu - see lu.h. Plain double arithmetic, no BLAS. */
#include "lu.h"

#include <math.h>
#include <string.h>

int qf_lu_factor(int n, double *a, int *piv)
{
    if (n < 1 || n > QF_LU_MAX) return -2;
    for (int k = 0; k < n; k++) {
        int p = k;
        double big = fabs(a[k * n + k]);
        for (int i = k + 1; i < n; i++) {
            double v = fabs(a[i * n + k]);
            if (v > big) { big = v; p = i; }
        }
        piv[k] = p;
        if (!(big > 0.0) || !isfinite(big)) return -1;
        if (p != k) {
            for (int j = 0; j < n; j++) {
                double t = a[k * n + j]; a[k * n + j] = a[p * n + j]; a[p * n + j] = t;
            }
        }
        double d = a[k * n + k];
        for (int i = k + 1; i < n; i++) {
            double l = a[i * n + k] / d;
            a[i * n + k] = l;
            if (l != 0.0) {
                double *ri = a + i * n, *rk = a + k * n;
                for (int j = k + 1; j < n; j++) ri[j] -= l * rk[j];
            }
        }
    }
    return 0;
}

void qf_lu_solve(int n, const double *lu, const int *piv, int nrhs, double *b)
{
    for (int k = 0; k < n; k++) {       /* row swaps */
        int p = piv[k];
        if (p != k) {
            for (int j = 0; j < nrhs; j++) {
                double t = b[k * nrhs + j]; b[k * nrhs + j] = b[p * nrhs + j]; b[p * nrhs + j] = t;
            }
        }
    }
    for (int i = 1; i < n; i++) {       /* L y = b (unit diagonal) */
        for (int k = 0; k < i; k++) {
            double l = lu[i * n + k];
            if (l != 0.0)
                for (int j = 0; j < nrhs; j++) b[i * nrhs + j] -= l * b[k * nrhs + j];
        }
    }
    for (int i = n - 1; i >= 0; i--) {  /* U x = y */
        for (int k = i + 1; k < n; k++) {
            double u = lu[i * n + k];
            if (u != 0.0)
                for (int j = 0; j < nrhs; j++) b[i * nrhs + j] -= u * b[k * nrhs + j];
        }
        double d = lu[i * n + i];
        for (int j = 0; j < nrhs; j++) b[i * nrhs + j] /= d;
    }
}

int qf_lu_solve_dense(int n, const double *a, int nrhs, double *b, double *work)
{
    int piv[QF_LU_MAX];
    if (n < 1 || n > QF_LU_MAX) return -2;
    memcpy(work, a, sizeof(double) * (size_t)n * (size_t)n);
    int rc = qf_lu_factor(n, work, piv);
    if (rc) return rc;
    qf_lu_solve(n, work, piv, nrhs, b);
    return 0;
}

/* Householder QR of the r x n matrix q (r >= n) in place: R in the upper triangle (diagonal in
 * rdiag), the reflectors v_k (v_k[k] = 1 implied scaled) below with tau. */
static int householder(int r, int n, double *q, double *rdiag, double *tau)
{
    for (int k = 0; k < n; k++) {
        double norm = 0.0;
        for (int i = k; i < r; i++) norm = hypot(norm, q[i * n + k]);
        if (!(norm > 0.0) || !isfinite(norm)) return -1;
        double alpha = q[k * n + k] > 0.0 ? -norm : norm;   /* R[k][k] */
        double v0 = q[k * n + k] - alpha;
        /* v = [1, q[k+1..r-1][k] / v0], tau = -v0 / alpha  (H = I - tau v v') */
        for (int i = k + 1; i < r; i++) q[i * n + k] /= v0;
        tau[k] = -v0 / alpha;
        rdiag[k] = alpha;
        for (int j = k + 1; j < n; j++) {
            double s = q[k * n + j];
            for (int i = k + 1; i < r; i++) s += q[i * n + k] * q[i * n + j];
            s *= tau[k];
            q[k * n + j] -= s;
            for (int i = k + 1; i < r; i++) q[i * n + j] -= s * q[i * n + k];
        }
    }
    return 0;
}

int qf_lu_lstsq(int r, int n, const double *a, const double *b, double *x)
{
    double q[QF_LU_MAX * QF_LU_MAX], y[QF_LU_MAX], rdiag[QF_LU_MAX], tau[QF_LU_MAX];
    if (n < 1 || r < n || r > QF_LU_MAX) return -2;
    memcpy(q, a, sizeof(double) * (size_t)r * (size_t)n);
    memcpy(y, b, sizeof(double) * (size_t)r);
    if (householder(r, n, q, rdiag, tau)) return -1;
    for (int k = 0; k < n; k++) {       /* y = Q' b */
        double s = y[k];
        for (int i = k + 1; i < r; i++) s += q[i * n + k] * y[i];
        s *= tau[k];
        y[k] -= s;
        for (int i = k + 1; i < r; i++) y[i] -= s * q[i * n + k];
    }
    for (int i = n - 1; i >= 0; i--) {  /* R x = (Q' b)[0..n-1] */
        double s = y[i];
        for (int j = i + 1; j < n; j++) s -= q[i * n + j] * x[j];
        x[i] = s / rdiag[i];
    }
    return 0;
}

int qf_lu_minnorm(int r, int n, const double *a, const double *b, double *x)
{
    /* a' = Q R (n x r), a = R' Q': solve R' z = b, x = Q [z; 0] */
    double q[QF_LU_MAX * QF_LU_MAX], rdiag[QF_LU_MAX], tau[QF_LU_MAX], z[QF_LU_MAX];
    if (r < 1 || n < r || n > QF_LU_MAX) return -2;
    for (int i = 0; i < r; i++)
        for (int j = 0; j < n; j++) q[j * r + i] = a[i * n + j];
    if (householder(n, r, q, rdiag, tau)) return -1;
    for (int i = 0; i < r; i++) {       /* R' z = b (R' lower triangular) */
        double s = b[i];
        for (int j = 0; j < i; j++) s -= q[j * r + i] * z[j];
        z[i] = s / rdiag[i];
    }
    for (int i = 0; i < n; i++) x[i] = i < r ? z[i] : 0.0;
    for (int k = r - 1; k >= 0; k--) {  /* x = H_0 ... H_{r-1} x */
        double s = x[k];
        for (int i = k + 1; i < n; i++) s += q[i * r + k] * x[i];
        s *= tau[k];
        x[k] -= s;
        for (int i = k + 1; i < n; i++) x[i] -= s * q[i * r + k];
    }
    return 0;
}
