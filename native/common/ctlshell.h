/* ctlshell.h - C mirror of fmu_support/testbed_controller_shell.py (TestbedControllerShell): the sample
 * clock every testbed controller shares (sample at t + EPS_T >= next_sample, the next
 * sample on the grid start + k Ts, never accumulated); numbers in messages are
 * qf_repr_double (qf_repr.h). Header only (static inline): each model includes it. */
#ifndef QF_CTLSHELL_H
#define QF_CTLSHELL_H

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "qfmu.h"
#include "qf_repr.h"

#define QF_CTL_EPS_T 1e-9
#define QF_CTL_MAX_SAMPLES 100000  /* fmu_support.shell.MAX_SAMPLES_PER_STEP */

typedef struct {
    double start_time;
    double Ts;
    double next_sample;
    long long n_samples;
    int ready;               /* 1 after a successful qf_initialize */
} qf_ctl_clock;

static inline void qf_ctl_clock_init(qf_ctl_clock *c, double start_time, double Ts) {
    c->start_time = start_time;
    c->Ts = Ts;
    c->n_samples = 0;
    c->next_sample = start_time;
    c->ready = 1;
}

/* fmu_support.shell.samples_in_step: the number of samples of period Ts in a communication
 * step h: 1 when h <= Ts + QF_CTL_EPS_T (a sample when one is due), n when h = n Ts within
 * 1e-9 relative (n samples on the inputs held over the step); any other h is refused with
 * the Python flavour's message. */
static inline qf_status qf_ctl_samples(double h, double Ts, const qf_env *env, int *n) {
    *n = 1;
    if (h <= Ts + QF_CTL_EPS_T) return QF_OK;
    double k = nearbyint(h / Ts);  /* Python round(): half to even, as nearbyint in the default mode */
    char bh[32], bts[32], br[32];
    if (fabs(h - k * Ts) <= 1e-9 * h) {
        if (k > QF_CTL_MAX_SAMPLES) {
            env->log(env, QF_ERROR, "communication step %s s would run %.0f samples of Ts = %s s, more than %d "
                     "in one step", qf_repr_double(h, bh, 32), k, qf_repr_double(Ts, bts, 32), QF_CTL_MAX_SAMPLES);
            return QF_ERROR;
        }
        *n = (int)k;
        return QF_OK;
    }
    env->log(env, QF_ERROR, "communication step %s s is not a whole multiple of the sample period Ts = %s s "
             "(h / Ts = %s)", qf_repr_double(h, bh, 32), qf_repr_double(Ts, bts, 32), qf_repr_double(h / Ts, br, 32));
    return QF_ERROR;
}

typedef qf_status (*qf_ctl_step_fn)(void *data, double t, double h, const qf_env *env);

/* TestbedControllerShell.step: a step of n x Ts runs `one` n times over h / n on the held
 * inputs (qf_ctl_samples); `ready` 0 gives the "not initialised" error. */
static inline qf_status qf_ctl_multi_step(qf_ctl_step_fn one, void *data, int ready, double Ts, double t, double h,
                                          const qf_env *env) {
    int n;
    if (!ready) {
        env->log(env, QF_ERROR, "controller not initialised (initialization failed earlier)");
        return QF_ERROR;
    }
    qf_status st = qf_ctl_samples(h, Ts, env, &n);
    if (st != QF_OK) return st;
    if (n == 1) return one(data, t, h, env);
    for (int j = 0; j < n; j++) {
        st = one(data, t + j * (h / n), h / n, env);
        if (st != QF_OK) return st;
    }
    return st;
}

/* Start of one sample step (h <= Ts, see qf_ctl_multi_step): *due = 1 when this step samples. */
static inline qf_status qf_ctl_begin(const qf_ctl_clock *c, double t, double h, const qf_env *env,
                                     int *due) {
    (void)h;
    *due = 0;
    if (!c->ready) {
        env->log(env, QF_ERROR, "controller not initialised (initialization failed earlier)");
        return QF_ERROR;
    }
    *due = t + QF_CTL_EPS_T >= c->next_sample;
    return QF_OK;
}

/* After a sample: refuse a non-finite command, else move the clock to the next grid point. */
static inline qf_status qf_ctl_end(qf_ctl_clock *c, double t, double h, const double *u, int nu,
                                   const qf_env *env) {
    for (int i = 0; i < nu; i++) {
        if (!isfinite(u[i])) {
            char b[4][32];
            env->log(env, QF_ERROR, "control law returned a non-finite command [%s, %s, %s, %s]",
                     qf_repr_double(u[0], b[0], 32), qf_repr_double(u[1], b[1], 32), qf_repr_double(u[2], b[2], 32),
                     qf_repr_double(u[3], b[3], 32));
            return QF_ERROR;
        }
    }
    /* n_samples = max(n_samples + 1, ceil((t + h - start) / Ts - 1e-9)) */
    double k = ceil((t + h - c->start_time) / c->Ts - 1e-9);
    long long kk = k > 9e18 ? (long long)9e18 : (long long)k;
    c->n_samples = c->n_samples + 1 > kk ? c->n_samples + 1 : kk;
    c->next_sample = c->start_time + (double)c->n_samples * c->Ts;
    return QF_OK;
}

#endif

#ifndef QF_CTLSHELL_RESOURCE
#define QF_CTLSHELL_RESOURCE
#include "qjson.h"
/* TestbedControllerShell.read_resource + json.loads: parse resources/<name> into *out.
 * On failure logs "ModelError: cannot read resource 'name' of Model: ..."
 * (or the JSON error) and returns QF_ERROR; on success the caller qj_free()s *out. */
static inline qf_status qf_ctl_read_json(const qf_env *env, const char *model, const char *name,
                                         qj_value *out) {
    char path[4096], err[512];
    if (!env->resource_dir) {
        env->log(env, QF_ERROR, "ModelError: cannot read resource '%s' of %s: "
                 "resource '%s': the FMU instance has no resources folder", name, model, name);
        return QF_ERROR;
    }
    snprintf(path, sizeof path, "%s/%s", env->resource_dir, name);
    char *text = qj_read_file(path, err, sizeof err);
    if (!text) {
        env->log(env, QF_ERROR, "ModelError: cannot read resource '%s' of %s: "
                 "resource '%s' not found in %s (%s)", name, model, name, env->resource_dir, err);
        return QF_ERROR;
    }
    int rc = qj_parse(text, out, err, sizeof err);
    free(text);
    if (rc != 0) {
        env->log(env, QF_ERROR, "ModelError: resource '%s' of %s is corrupt: "
                 "not valid JSON (%s)", name, model, err);
        return QF_ERROR;
    }
    return QF_OK;
}
#endif
