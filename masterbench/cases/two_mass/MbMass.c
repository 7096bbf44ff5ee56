/* MbMass: one mass on a wall spring k and a coupling spring kc to x_other,
 *
 *     m x'' = -k x - kc (x - x_other),   x_other held over the step,
 *
 * stepped exactly (closed form, no integration error): w^2 = (k + kc)/m,
 * xe = kc x_other/(k + kc),
 *     x(t+h) = xe + (x - xe) cos(w h) + v/w sin(w h),
 *     v(t+h) = -(x - xe) w sin(w h) + v cos(w h).
 * So a co-simulation of two of them has only the master's coupling error.
 * Outputs x, v, n_steps (accepted doSteps, Real so every master records it)
 * depend on no input.
 *
 * Step rejection on purpose: a step from t in [discard_from, discard_to) longer
 * than max_step is refused (QF_DISCARD); with corrupt = true the FMU first spoils
 * its own state, so only a master that restores the FMU state gets the right answer.
 */
#include <math.h>
#include <stddef.h>

#include "qfmu.h"
#include "MbMass.h"

const size_t QF_DATA_SIZE = sizeof(ModelData);

void qf_set_start_values(void *data)
{
    ModelData *d = (ModelData *)data;
    d->m = 1.0; d->k = 1.0; d->kc = 1.0; d->x0 = 0.0; d->v0 = 0.0;
    d->discard_from = 0.0; d->discard_to = 0.0; d->max_step = 1e300;
    d->corrupt = 0;
    d->x_other = 0.0;
    d->x = 0.0; d->v = 0.0; d->n_steps = 0.0;
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    (void)start_time;
    if (!(d->m > 0.0)) {
        env->log(env, QF_ERROR, "parameter m = %g must be positive", d->m);
        return QF_ERROR;
    }
    if (!(d->k + d->kc > 0.0)) {
        env->log(env, QF_ERROR, "parameters k = %g, kc = %g: k + kc must be positive", d->k, d->kc);
        return QF_ERROR;
    }
    d->x = d->x0;
    d->v = d->v0;
    d->n_steps = 0.0;
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    double kk, w, xe, c, s, dx, x_new, v_new;
    if (d->discard_from - 1e-12 <= t && t < d->discard_to - 1e-12 && h > d->max_step * (1 + 1e-12)) {
        env->log(env, QF_WARNING, "step h = %g from t = %g refused: longer than max_step = %g in [%g, %g)",
                 h, t, d->max_step, d->discard_from, d->discard_to);
        if (d->corrupt) {
            d->x = 1e3;
            d->v = -1e3;
        }
        return QF_DISCARD;
    }
    kk = d->k + d->kc;
    w = sqrt(kk / d->m);
    xe = d->kc * d->x_other / kk;
    c = cos(w * h);
    s = sin(w * h);
    dx = d->x - xe;
    x_new = xe + dx * c + d->v / w * s;
    v_new = -dx * w * s + d->v * c;
    if (!isfinite(x_new) || !isfinite(v_new)) {
        env->log(env, QF_ERROR, "state not finite after the step (x_other = %g)", d->x_other);
        return QF_ERROR;
    }
    d->x = x_new;
    d->v = v_new;
    d->n_steps += 1.0;
    return QF_OK;
}
