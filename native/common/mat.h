/* mat - small dense linear algebra for the controller models (row-major double arrays).
 *
 * Every routine sums left to right in plain double arithmetic (no FMA, no blocking), so a
 * Python loop written in the same order gives the same bits; see controller_fmu/plainla.py,
 * its line-by-line mirror. Sizes are small (a few tens); nothing allocates. */
#ifndef QF_MAT_H
#define QF_MAT_H

#define QF_MAT_MAX 32   /* largest row or column count any routine accepts */

/* y = A x, A m x n; y[i] = ((A[i,0] x[0] + A[i,1] x[1]) + ...) starting from 0.0.  y != x. */
void qf_matvec(const double *A, int m, int n, const double *x, double *y);
/* s = sum_i a[i] b[i], left to right from 0.0 */
double qf_dot(const double *a, const double *b, int n);
/* Least squares A x = b, A m x n (m, n <= QF_MAT_MAX), by Householder QR:
 *   m >= n: the least-squares solution (A must have full column rank);
 *   m <  n: the minimum-norm solution (A must have full row rank), from the QR of A'.
 * Returns 0, or -1 when A is rank deficient (|R_kk| <= 1e-12 max|R_jj|) or too large. */
int qf_lstsq(const double *A, int m, int n, const double *b, double *x);

#endif
