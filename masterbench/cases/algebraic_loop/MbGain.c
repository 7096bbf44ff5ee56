/* MbGain: a static gain with a time-varying offset,
 *
 *     y(t) = k u(t) + b + a sin(w t),
 *
 * evaluated whenever u is set (direct feedthrough, declared: y depends on u)
 * and at the end of every step (t + h, with the held u).
 */
#include <math.h>
#include <stddef.h>

#include "qfmu.h"
#include "MbGain.h"

const size_t QF_DATA_SIZE = sizeof(ModelData);

static void evaluate(ModelData *d)
{
    /* y = k u + b + a sin(w t) */
    d->y = d->k * d->u + d->b + d->a * sin(d->w * d->t_now);
}

/* a set of u between steps gives the new y at once (qf_on_set) */
static qf_status on_set(void *data, const qf_var *var, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    (void)env;
    if (var->offset == offsetof(ModelData, u))
        evaluate(d);
    return QF_OK;
}

void qf_set_start_values(void *data)
{
    ModelData *d = (ModelData *)data;
    d->k = 1.0; d->b = 0.0; d->a = 0.0; d->w = 1.0;
    d->u = 0.0;
    d->y = 0.0;
    d->t_now = 0.0;
    qf_on_set(data, on_set);
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    (void)env;
    d->t_now = start_time;
    evaluate(d);
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    (void)env;
    d->t_now = t + h;
    evaluate(d);
    return QF_OK;
}
