/* MbTypeSource: after n accepted steps, count = n, odd = n mod 2, label = "step n"
 * (a String with a space in it). No inputs. */
#include <stdio.h>
#include <stddef.h>

#include "qfmu.h"
#include "MbTypeSource.h"

const size_t QF_DATA_SIZE = sizeof(ModelData);

static void outputs(ModelData *d)
{
    d->odd = d->count % 2;
    snprintf(d->label, sizeof d->label, "step %d", d->count);
}

void qf_set_start_values(void *data)
{
    ModelData *d = (ModelData *)data;
    d->count = 0;
    outputs(d);
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    (void)start_time; (void)env;
    d->count = 0;
    outputs(d);
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    (void)t; (void)h; (void)env;
    d->count += 1;
    outputs(d);
    return QF_OK;
}
