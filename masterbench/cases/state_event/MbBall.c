/* MbBall: a ball dropped from h0 (at rest) under gravity g onto a floor at h = 0;
 * at an impact with speed w the ball rebounds with e w (restitution e), or comes to rest for
 * good when e w < v_min (no Zeno chattering: at most log(v_min / v1) / log(e) + 1 impacts).
 *
 * Model Exchange: states (h, v), der(h) = v, der(v) = -g in flight (0, 0 at rest); one event
 * indicator z: h while falling, the apex height h + v^2 / (2 g) while rising (so z > 0 from the
 * rebound to the apex whatever the integrator's error in h), g > 0 at rest (no further event).
 * The impact is the state event at z = h = 0 going down: qf_me_event applies v := -e v
 * (h := DBL_MIN, just above the floor) when the ball is at the floor moving down.
 *
 * Co-Simulation: exact. The flight from (t_f, h_f, v_f) is the parabola
 * h(t) = h_f + v_f s - g s^2 / 2, s = t - t_f; its impact is at s = (v_f + w) / g with speed
 * w = sqrt(v_f^2 + 2 g h_f); qf_do_step takes every impact inside the step at its exact time.
 * Closed form (h0 > 0): t1 = sqrt(2 h0 / g), v1 = sqrt(2 g h0), t_{k+1} = t_k + 2 e^k v1 / g. */
#include <float.h>
#include <math.h>
#include <stddef.h>

#include "qfmu.h"
#include "MbBall.h"

const size_t QF_DATA_SIZE = sizeof(ModelData);
const size_t QF_NX = 2;
const size_t QF_NZ = 1;

void qf_set_start_values(void *data)
{
    ModelData *d = (ModelData *)data;
    d->h0 = 1.0;
    d->g = 9.81;
    d->e = 0.5;
    d->v_min = 1e-2;
}

/* derivatives and indicator from the current states and mode */
static void derived(ModelData *d)
{
    if (d->resting) {
        d->der_h = 0.0;
        d->der_v = 0.0;
        d->z_floor = d->g;
    } else {
        d->der_h = d->v;
        d->der_v = -d->g;
        /* h while falling; while rising the apex height h + v^2 / (2 g) (constant along the
         * flight, continuous with h at v = 0): the same zero at the impact, but positive from
         * the rebound on, so an integrator's noise in h near the floor (loose tolerances, tiny
         * rebounds) cannot make it cross zero again before the apex */
        d->z_floor = d->v > 0.0 ? d->h + d->v * d->v / (2.0 * d->g) : d->h;
    }
}

/* the ball hits the floor at time t with speed w >= 0: rebound with e w, or rest */
static void impact(ModelData *d, double w, double t, double h_after)
{
    double r = d->e * w;
    d->t_f = t;
    d->h_f = 0.0;
    if (r < d->v_min) {
        d->resting = 1;
        d->v_f = 0.0;
        d->h = 0.0;
        d->v = 0.0;
    } else {
        d->bounces += 1;
        d->v_f = r;
        d->h = h_after;
        d->v = r;
    }
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    if (!(d->g > 0.0)) {
        env->log(env, QF_ERROR, "parameter g = %g must be positive", d->g);
        return QF_ERROR;
    }
    if (!(d->h0 >= 0.0)) {
        env->log(env, QF_ERROR, "parameter h0 = %g must not be negative (the floor is at h = 0)", d->h0);
        return QF_ERROR;
    }
    if (!(d->e >= 0.0 && d->e <= 1.0)) {
        env->log(env, QF_ERROR, "parameter e = %g must be in [0, 1]", d->e);
        return QF_ERROR;
    }
    if (!(d->v_min > 0.0)) {
        env->log(env, QF_ERROR, "parameter v_min = %g must be positive (a threshold of 0 lets the ball "
                 "bounce infinitely often before coming to rest)", d->v_min);
        return QF_ERROR;
    }
    d->h = d->h0;
    d->v = 0.0;
    d->bounces = 0;
    d->resting = 0;
    d->t_f = start_time;
    d->h_f = d->h0;
    d->v_f = 0.0;
    derived(d);
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    double t_end = t + h;
    (void)env;
    while (!d->resting) {
        double w = sqrt(d->v_f * d->v_f + 2.0 * d->g * d->h_f);
        double t_imp = d->t_f + (d->v_f + w) / d->g;
        if (!(t_imp <= t_end)) break;
        impact(d, w, t_imp, 0.0);
    }
    if (d->resting) {
        d->h = 0.0;
        d->v = 0.0;
    } else {
        double s = t_end - d->t_f;
        d->h = d->h_f + d->v_f * s - 0.5 * d->g * s * s;
        d->v = d->v_f - d->g * s;
        if (d->h < 0.0) d->h = 0.0;  /* rounding just before an impact */
    }
    derived(d);
    return QF_OK;
}

/* ---- Model Exchange */

void qf_me_get_states(const void *data, double *x)
{
    const ModelData *d = (const ModelData *)data;
    x[0] = d->h;
    x[1] = d->v;
}

void qf_me_set_states(void *data, const double *x)
{
    ModelData *d = (ModelData *)data;
    d->h = x[0];
    d->v = x[1];
}

void qf_me_nominals(const void *data, double *nominal)
{
    (void)data;
    nominal[0] = 1.0;
    nominal[1] = 1.0;
}

qf_status qf_me_eval(void *data, double t, double *dx, double *z, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    (void)t;
    if (!isfinite(d->h) || !isfinite(d->v)) {
        env->log(env, QF_ERROR, "state h = %g or v = %g is not finite", d->h, d->v);
        return QF_ERROR;
    }
    derived(d);
    if (dx) {
        dx[0] = d->der_h;
        dx[1] = d->der_v;
    }
    if (z) z[0] = d->z_floor;
    return QF_OK;
}

qf_status qf_me_event(void *data, double t, qf_me_event_info *info, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    (void)env;
    info->states_changed = 0;
    info->terminate = 0;
    info->next_time_defined = 0;
    info->next_time = 0.0;
    /* an impact when the indicator is at (or, within the solver's root tolerance, below) zero:
     * falling, the ball is at the floor; rising, it is below the floor and would not get above
     * it (an integrator's error in h larger than a tiny flight): a rebound with e |v| from the
     * floor (or rest), so the ball never sinks through the floor and the speed still decreases */
    derived(d);
    if (!d->resting && d->z_floor <= 1e-12 * (1.0 + d->h0)) {
        impact(d, fabs(d->v), t, DBL_MIN);
        info->states_changed = 1;
    }
    derived(d);
    return QF_OK;
}

qf_status qf_me_completed_step(void *data, double t, int *enter_event_mode, const qf_env *env)
{
    (void)data; (void)t; (void)env;
    *enter_event_mode = 0;
    return QF_OK;
}
