/* quad6_util - helpers shared by the 6-DOF models (Quadrotor6DOF, Quad6LQR, Quad6LQG, Trajectory):
 * Python-style number and string formatting (so messages read as the Python flavour's),
 * and the sample-and-hold / reference-feedforward parts of controller_fmu/quad6.py. */
#ifndef QF_QUAD6_UTIL_H
#define QF_QUAD6_UTIL_H
#include <stddef.h>
#include "qfmu.h"
#include "qf_repr.h"  /* qf_repr_double: Python repr(float) */

/* Python format(v, ".<prec>g") (as C %g, but "nan"/"inf" without glibc's "-nan"). */
void qf6_fmt_g(double v, int prec, char *buf, size_t n);
/* Python repr(str) of a UTF-8 string: 'text' with escapes (\\, \n, \t, \r, \xNN). */
void qf6_repr_str(const char *s, char *buf, size_t n);
/* Python repr of a list of floats: "[1.0, nan, -0.5]". */
void qf6_repr_list(const double *v, int len, char *buf, size_t n);

/* controller_fmu.quad6.ReferenceFeedforward: desired 12-state from [x_ref, y_ref, z_ref, psi_ref],
 * velocities and yaw rate from backward differences (zero at the first sample). */
typedef struct {
    double Ts;
    int enabled;
    int has_prev;
    double prev[4];
} qf6_ref_ff;
void qf6_ref_ff_init(qf6_ref_ff *f, double Ts, int enabled);
void qf6_ref_ff_call(qf6_ref_ff *f, const double r[4], double xr[12]);
/* embed_reference: xr = 0 except x, y, z, psi (indices 0, 1, 2, 8) = r */
void qf6_embed_reference(const double r[4], double xr[12]);

/* controller_fmu.quad6.SampledController's clock and held output (the law is the caller's). */
#define QF6_EPS_T 1e-9
typedef struct {
    double Ts;
    double u[4];
    double next_sample;
    int started;
} qf6_sampled;
void qf6_sampled_init(qf6_sampled *s, double Ts, const double u_start[4], double t_start);
/* 1 if the law must be sampled at a step starting at t (t + EPS_T >= next_sample), else 0 */
int qf6_sampled_due(const qf6_sampled *s, double t);
/* after the law gave u at time t: refuse a non-finite u (QF_ERROR, logged as SampledController.sample
 * raises it), else hold u and advance the clock (kept on the grid) */
qf_status qf6_sampled_commit(qf6_sampled *s, double t, const double u[4], const qf_env *env);

/* y = M v for a row-major (rows x cols) matrix, each row summed left to right from its first product */
void qf6_matvec(const double *M, int rows, int cols, const double *v, double *y);

/* Read resource_dir/name into a malloc'd string; NULL with Python's FileNotFoundError text
 * ("resource 'name' not found in <dir>") in err. */
char *qf6_read_resource(const char *resource_dir, const char *name, char *err, size_t errlen);

#endif
