/* MbSource: a signal of time only,  y(t) = b + a sin(w t)  (at t + h after a step). */
#include <math.h>
#include <stddef.h>

#include "qfmu.h"
#include "MbSource.h"

const size_t QF_DATA_SIZE = sizeof(ModelData);

void qf_set_start_values(void *data)
{
    ModelData *d = (ModelData *)data;
    d->b = 0.0; d->a = 1.0; d->w = 1.0;
    d->y = 0.0;
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    (void)env;
    d->y = d->b + d->a * sin(d->w * start_time);
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    (void)env;
    d->y = d->b + d->a * sin(d->w * (t + h));
    return QF_OK;
}
