/* MbTypeSink: reports what arrived, as Reals every master records:
 *     count_seen = count_in,
 *     ok = 1 if odd_in == count_in mod 2 and label_in == "step <count_in>", else 0.
 * Direct feedthrough from all three inputs (declared). */
#include <stdio.h>
#include <string.h>
#include <stddef.h>

#include "qfmu.h"
#include "MbTypeSink.h"

const size_t QF_DATA_SIZE = sizeof(ModelData);

static void evaluate(ModelData *d)
{
    char expected[64];
    snprintf(expected, sizeof expected, "step %d", d->count_in);
    d->count_seen = (double)d->count_in;
    d->ok = ((d->odd_in != 0) == (d->count_in % 2 != 0) && strcmp(d->label_in, expected) == 0) ? 1.0 : 0.0;
}

/* a set between steps gives the new outputs at once (qf_on_set) */
static qf_status on_set(void *data, const qf_var *var, const qf_env *env)
{
    (void)var; (void)env;
    evaluate((ModelData *)data);
    return QF_OK;
}

void qf_set_start_values(void *data)
{
    ModelData *d = (ModelData *)data;
    d->count_in = 0;
    d->odd_in = 0;
    strcpy(d->label_in, "step 0");
    qf_on_set(data, on_set);
    evaluate(d);
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env)
{
    (void)start_time; (void)env;
    evaluate((ModelData *)data);
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env)
{
    (void)t; (void)h; (void)env;
    evaluate((ModelData *)data);
    return QF_OK;
}
