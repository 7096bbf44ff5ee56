/* QfGain - see QfGain.h. y = k u + offset (feedthrough), acc += u h, noise ~ N(0,1) per step. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "QfGain.h"

const size_t QF_DATA_SIZE = sizeof(ModelData);

static void outputs(ModelData *m) {
    m->y = m->enabled ? m->k * m->u + m->offset : m->offset;
    m->positive = m->y > 0.0;
}

/* the optional set hook (qf_on_set): feedthrough y follows u and k at once; k = 13 is refused */
static qf_status on_set(void *data, const qf_var *var, const qf_env *env) {
    ModelData *m = (ModelData *)data;
    if (strcmp(var->name, "k") == 0 && m->k == 13.0) {
        env->log(env, QF_ERROR, "k = 13 is unlucky");
        return QF_ERROR;
    }
    outputs(m);
    return QF_OK;
}

void qf_set_start_values(void *data) {
    ModelData *m = (ModelData *)data;
    m->u = 0.0;
    m->k = 2.0;
    m->offset = 0.0;
    m->seed = 1;
    m->enabled = 1;
    strcpy(m->label, "gain");
    m->fail_at = m->discard_at = m->terminate_at = m->nan_at = -1.0;
    m->y = m->acc = m->noise = 0.0;
    m->n_steps = 0;
    m->positive = 0;
    strcpy(m->echo, "");
    qf_on_set(data, on_set);
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env) {
    ModelData *m = (ModelData *)data;
    (void)start_time;
    if (strcmp(m->label, "bad") == 0) {
        env->log(env, QF_ERROR, "parameter label = 'bad' is refused");
        return QF_ERROR;
    }
    qf_prng_init(&m->rng, m->seed, 7, 0);
    snprintf(m->echo, sizeof m->echo, "%.100s:%s", m->label, env->resource_dir ? "res" : "nores");
    outputs(m);
    m->initialized = 1;
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env) {
    ModelData *m = (ModelData *)data;
    if (m->discard_at >= 0.0 && t + h > m->discard_at) return QF_DISCARD;
    if (m->fail_at >= 0.0 && t + h > m->fail_at) {
        env->log(env, QF_ERROR, "diverged on demand (fail_at = %g)", m->fail_at);
        return QF_ERROR;
    }
    if (m->terminate_at >= 0.0 && t + h > m->terminate_at) {
        env->log(env, QF_WARNING, "asks to end the simulation");
        return QF_TERMINATE;
    }
    m->acc += m->u * h;
    m->noise = qf_prng_normal(&m->rng);
    m->n_steps += 1;
    outputs(m);
    if (m->nan_at >= 0.0 && t + h > m->nan_at) m->y = NAN;
    return QF_OK;
}
