/* lu - small dense linear algebra for the native models: LU with partial pivoting
 * (as LAPACK dgesv: the row of largest |pivot| first), and least squares / minimum-norm
 * solutions by Householder QR (numpy.linalg.lstsq's answers for full-rank problems).
 *
 * Every matrix is row-major and contiguous (element (i, j) of an r x c matrix at [i*c + j]).
 * No heap: the caller passes the storage; sizes are limited by QF_LU_MAX. */
#ifndef QF_LU_H
#define QF_LU_H

#define QF_LU_MAX 64  /* largest n (rows or columns) these routines accept */

/* LU factorisation in place of the n x n matrix a: P a = L U (L unit lower, U upper, both in a),
 * piv[k] = row swapped with row k at step k. Returns 0, or -1 if a pivot is exactly zero or not
 * finite (singular), -2 if n is out of range. */
int qf_lu_factor(int n, double *a, int *piv);
/* Solve a x = b for nrhs right-hand sides with the factors of qf_lu_factor; b (n x nrhs, row-major)
 * is overwritten by x. */
void qf_lu_solve(int n, const double *lu, const int *piv, int nrhs, double *b);
/* x = a^-1 b (a n x n, b n x nrhs): copies a into work (n*n doubles), factors and solves in b.
 * Returns as qf_lu_factor. */
int qf_lu_solve_dense(int n, const double *a, int nrhs, double *b, double *work);

/* Least squares: x (n) minimising ||a x - b|| for the r x n matrix a, r >= n, full column rank
 * (Householder QR). Returns 0, -1 if rank deficient (a zero diagonal of R), -2 for bad sizes. */
int qf_lu_lstsq(int r, int n, const double *a, const double *b, double *x);
/* Minimum-norm solution x (n) of a x = b for the r x n matrix a, r <= n, full row rank
 * (Householder QR of a'). Returns as qf_lu_lstsq. */
int qf_lu_minnorm(int r, int n, const double *a, const double *b, double *x);

#endif
