/* MbRamp: y(t) = slope t; a step that starts at or after t_end is not taken:
 * qf_do_step returns QF_TERMINATE (FMI 2.0: fmi2Discard with fmi2Terminated
 * true; FMI 3.0: terminateSimulation), state unchanged, so the last
 * communication point of a correct run is t_end. */
#include <math.h>
#include <stddef.h>

#include "qfmu.h"
#include "MbRamp.h"

const size_t QF_DATA_SIZE = sizeof(ModelData);

void qf_set_start_values(void *data)
{
    ModelData *d = (ModelData *)data;
    d->slope = 1.0; d->t_end = 1.0;
    d->y = 0.0;
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    (void)env;
    d->y = d->slope * start_time;
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    if (t >= d->t_end - 1e-9 * (1.0 + fabs(d->t_end))) {
        env->log(env, QF_OK, "t = %g reached t_end = %g: the simulation should end here", t, d->t_end);
        return QF_TERMINATE;
    }
    d->y = d->slope * (t + h);
    return QF_OK;
}
