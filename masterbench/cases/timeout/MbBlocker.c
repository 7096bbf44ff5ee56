/* MbBlocker: y(t) = t, but the first step that starts at or after block_at
 * sleeps block_seconds of wall-clock time inside doStep before it completes
 * (a hung solver, a lost network peer). A master should notice and stop. */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stddef.h>
#include <time.h>
#ifdef _WIN32
#include <windows.h>  /* Sleep (kernel32) */
#endif

#include "qfmu.h"
#include "MbBlocker.h"

const size_t QF_DATA_SIZE = sizeof(ModelData);

void qf_set_start_values(void *data)
{
    ModelData *d = (ModelData *)data;
    d->block_at = 0.5; d->block_seconds = 20.0;
    d->y = 0.0;
    d->blocked = 0;
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    if (!(d->block_seconds >= 0.0 && d->block_seconds < 1e6)) {
        env->log(env, QF_ERROR, "parameter block_seconds = %g must be in [0, 1e6)", d->block_seconds);
        return QF_ERROR;
    }
    d->y = start_time;
    d->blocked = 0;
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env)
{
    ModelData *d = (ModelData *)data;
    if (!d->blocked && t >= d->block_at - 1e-12) {
        d->blocked = 1;
        env->log(env, QF_WARNING, "doStep blocks for %g s of wall-clock time", d->block_seconds);
#ifdef _WIN32
        Sleep((DWORD)(d->block_seconds * 1000.0));
#else
        struct timespec rest;
        rest.tv_sec = (time_t)d->block_seconds;
        rest.tv_nsec = (long)((d->block_seconds - floor(d->block_seconds)) * 1e9);
        while (nanosleep(&rest, &rest) != 0) {
            /* interrupted by a signal: sleep the rest */
        }
#endif
    }
    d->y = t + h;
    return QF_OK;
}
