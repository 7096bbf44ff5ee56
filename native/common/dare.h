/* dare - discrete algebraic Riccati equation for the RBF-ARX global LQR (Wu et al. 2013,
 * eq. 22 and 26-27), solved at every sample, warm-started from the previous solution.
 *
 *     P = Q + A'PA - A'PB (R + B'PB)^-1 B'PA,     K = (R + B'PB)^-1 B'PA,    dU = -K X
 *
 * Warm start (qf_dare_newton): Newton-Kleinman (Hewer) from the gain of the previous P on the
 * new (A, B), as sysid/statespace.py _newton_from: P_k+1 solves the Stein equation
 * P = Acl' P Acl + Q + K'RK, Acl = A - B K_k. Here in correction form, P_k+1 = P_k + D with
 * D = Acl' D Acl + Res(P_k), D by Smith doubling (D <- D + Ak' D Ak, Ak <- Ak^2) summed only as far
 * as it changes P at the 1e-17 level, and once the gain has settled (previous step's relative change
 * <= 1e-5) the last step reuses the previous step's powers of Acl (a chord step, exact to second
 * order). Same solution as Python's to rounding (no bit equality: numpy's products round
 * differently anyway); about 20% fewer flops. Convergence: ||D||_F <= tol max(1, ||P||_F), then the
 * relative DARE residual must be <= 1e3 tol; at most max_newton steps.
 * Cold start (qf_dare_sda): structure-preserving doubling (Chu, Fan, Lin 2005) from
 * A_0 = A, G_0 = B R^-1 B', H_0 = Q; H_k -> P quadratically; then Newton polishes it (one step).
 * Python's cold start is scipy.linalg.solve_discrete_are (Schur); both agree to ~1e-13.
 * qf_dare_solve: warm when a previous P is given, cold when there is none or the warm start fails.
 *
 * Failure (no convergence within the caps, singular R + B'PB, non-finite numbers) is reported
 * by a negative return value and never leaves NaN in K or P (they are left unchanged).
 * Matrices are row-major, contiguous; A n x n, B n x m, Q n x n (symmetric), R m x m (s.p.d.).
 * No heap; sizes are checked against the limits below. */
#ifndef QF_DARE_H
#define QF_DARE_H

#define QF_DARE_MAX_N 32   /* states */
#define QF_DARE_MAX_M 8    /* inputs */

typedef struct {
    int max_newton;        /* Newton-Kleinman steps of a warm start (Python: 4) */
    double tol;            /* relative change of P that ends Newton (Python: 1e-10) */
    int max_doublings;     /* Smith doublings per Stein equation (Python: 40) */
    double stein_tol;      /* a correction's Smith doubling ends when ||Ak||_F^2 ||D||_F <= stein_tol max(1, ||P||_F)
                            * (1e-17; Python's Stein test is max |Acl^(2^k)| < 1e-15) */
    int max_sda;           /* SDA iterations of a cold start */
    double sda_tol;        /* SDA ends when ||H_k+1 - H_k||_F <= sda_tol ||H_k+1||_F */
} qf_dare_opts;

/* The defaults: 4, 1e-10, 40 (Python's DareSolver), 1e-17; SDA: 60, 1e-14. */
void qf_dare_default_opts(qf_dare_opts *o);

typedef struct {
    int newton_steps;      /* Newton-Kleinman steps done (warm start and cold polish) */
    int doublings;         /* Smith doublings done in all Stein equations */
    int sda_steps;         /* SDA iterations done (0 when the warm start succeeded) */
    int cold;              /* 1 if the result came from the cold start */
    int warm_failed;       /* 1 if a warm start was tried and failed */
    double residual;       /* relative DARE residual of the returned P (dare_residual of Python) */
} qf_dare_info;

enum {
    QF_DARE_OK = 0,
    QF_DARE_BAD_SIZE = -1,       /* n or m out of range */
    QF_DARE_NO_CONVERGENCE = -2, /* iteration cap reached, or residual too large */
    QF_DARE_SINGULAR = -3,       /* R + B'PB, R or I + GH singular */
    QF_DARE_NOT_FINITE = -4      /* inf/NaN appeared */
};

/* Text of a return code. */
const char *qf_dare_strerror(int rc);

/* Newton-Kleinman from P0 (the iteration of sysid.statespace._newton_from). On success P, K are set;
 * P may alias P0. */
int qf_dare_newton(int n, int m, const double *A, const double *B, const double *Q, const double *R,
                   const double *P0, const qf_dare_opts *o, double *P, double *K, qf_dare_info *info);
/* Cold start: SDA, symmetrised, polished by Newton-Kleinman from it. */
int qf_dare_sda(int n, int m, const double *A, const double *B, const double *Q, const double *R,
                const qf_dare_opts *o, double *P, double *K, qf_dare_info *info);
/* Warm start from P0 when P0 != NULL, cold start when P0 == NULL or the warm start fails. P may
 * alias P0. On failure P and K are unchanged. */
int qf_dare_solve(int n, int m, const double *A, const double *B, const double *Q, const double *R,
                  const double *P0, const qf_dare_opts *o, double *P, double *K, qf_dare_info *info);
/* ||Q + A'PA - A'PB (R + B'PB)^-1 B'PA - P||_F / max(1, ||P||_F), or +inf if R + B'PB is singular. */
double qf_dare_residual(int n, int m, const double *A, const double *B, const double *Q, const double *R,
                        const double *P);

#endif
