/* mat - see mat.h. Mirror of controller_fmu/plainla.py: keep both in the same order. */
#include <math.h>
#include "mat.h"

void qf_matvec(const double *A, int m, int n, const double *x, double *y) {
    for (int i = 0; i < m; i++) {
        double s = 0.0;
        for (int j = 0; j < n; j++) s += A[i * n + j] * x[j];
        y[i] = s;
    }
}

double qf_dot(const double *a, const double *b, int n) {
    double s = 0.0;
    for (int i = 0; i < n; i++) s += a[i] * b[i];
    return s;
}

/* Householder QR of R (rows x cols, row-major, in place; rows >= cols). Reflection k is
 * I - 2 v v' / vv with v = V[k][k..rows-1]; the diagonal of R goes to diag. The columns of
 * c (rows x nc) are reflected along. Returns -1 when a column is zero. */
static int householder(double *R, int rows, int cols, double *c, int nc,
                       double V[QF_MAT_MAX][QF_MAT_MAX], double *vvs, double *diag) {
    for (int k = 0; k < cols; k++) {
        double s = 0.0;
        for (int i = k; i < rows; i++) s += R[i * cols + k] * R[i * cols + k];
        double nrm = sqrt(s);
        if (nrm == 0.0) return -1;
        double alpha = R[k * cols + k] > 0.0 ? -nrm : nrm;
        double *v = V[k];
        for (int i = k; i < rows; i++) v[i] = R[i * cols + k];
        v[k] = v[k] - alpha;
        double vv = 0.0;
        for (int i = k; i < rows; i++) vv += v[i] * v[i];
        vvs[k] = vv;
        for (int j = k + 1; j < cols; j++) {
            double d = 0.0;
            for (int i = k; i < rows; i++) d += v[i] * R[i * cols + j];
            double f = 2.0 * d / vv;
            for (int i = k; i < rows; i++) R[i * cols + j] = R[i * cols + j] - f * v[i];
        }
        for (int j = 0; j < nc; j++) {
            double d = 0.0;
            for (int i = k; i < rows; i++) d += v[i] * c[i * nc + j];
            double f = 2.0 * d / vv;
            for (int i = k; i < rows; i++) c[i * nc + j] = c[i * nc + j] - f * v[i];
        }
        R[k * cols + k] = alpha;
        diag[k] = alpha;
    }
    double dmax = 0.0;
    for (int k = 0; k < cols; k++) if (fabs(diag[k]) > dmax) dmax = fabs(diag[k]);
    for (int k = 0; k < cols; k++) if (fabs(diag[k]) <= 1e-12 * dmax) return -1;
    return 0;
}

int qf_lstsq(const double *A, int m, int n, const double *b, double *x) {
    double R[QF_MAT_MAX * QF_MAT_MAX], c[QF_MAT_MAX], V[QF_MAT_MAX][QF_MAT_MAX];
    double vvs[QF_MAT_MAX], diag[QF_MAT_MAX];
    if (m < 1 || n < 1 || m > QF_MAT_MAX || n > QF_MAT_MAX) return -1;
    if (m >= n) {
        /* A = Q R: R x = (Q' b)[0:n] */
        for (int i = 0; i < m * n; i++) R[i] = A[i];
        for (int i = 0; i < m; i++) c[i] = b[i];
        if (householder(R, m, n, c, 1, V, vvs, diag) != 0) return -1;
        for (int k = n - 1; k >= 0; k--) {
            double s = c[k];
            for (int j = k + 1; j < n; j++) s = s - R[k * n + j] * x[j];
            x[k] = s / R[k * n + k];
        }
        return 0;
    }
    /* A' = Q R (n x m): A x = R' Q' x = b; minimum norm x = Q [y; 0] with R' y = b */
    for (int i = 0; i < n; i++)
        for (int j = 0; j < m; j++) R[i * m + j] = A[j * n + i];
    if (householder(R, n, m, c, 0, V, vvs, diag) != 0) return -1;
    for (int k = 0; k < m; k++) {
        double s = b[k];
        for (int j = 0; j < k; j++) s = s - R[j * m + k] * x[j];
        x[k] = s / R[k * m + k];
    }
    for (int i = m; i < n; i++) x[i] = 0.0;
    for (int k = m - 1; k >= 0; k--) {
        const double *v = V[k];
        double d = 0.0;
        for (int i = k; i < n; i++) d += v[i] * x[i];
        double f = 2.0 * d / vvs[k];
        for (int i = k; i < n; i++) x[i] = x[i] - f * v[i];
    }
    return 0;
}
