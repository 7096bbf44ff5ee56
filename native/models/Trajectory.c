/* Trajectory - reference trajectories of Islam et al.'s tracking study: circle and helix.
 * Mirrors signals/trajectory.py (Trajectory.__post_init__ checks with the same messages,
 * Trajectory.reference with the same operations):
 *   x = radius cos(w t), y = radius sin(w t), w = 2 pi / period,
 *   z = z0 + climb_rate t (helix) or z0 + 0.0 (circle), psi constant.
 * The shape: the String kind, or kind_code (1 circle, 2 helix) when kind_code != 0 (then kind is
 * ignored), as signals/numeric.py. */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "Trajectory.h"
#include "quad6_util.h"
#include "schedule.h"

const size_t QF_DATA_SIZE = sizeof(ModelData);

#define PI 3.141592653589793  /* math.pi */

void qf_set_start_values(void *data) {
    ModelData *d = (ModelData *)data;
    snprintf(d->kind, sizeof d->kind, "circle");
    d->radius = 1.0; d->period = 20.0; d->z0 = 1.0; d->climb_rate = 0.1; d->psi = 0.0;
    d->kind_code = 0;
    /* Trajectory().reference(0.0) */
    d->x_ref = 1.0; d->y_ref = 0.0; d->z_ref = 1.0; d->psi_ref = 0.0;
    d->ready = 0;
    d->helix = 0;
}

static void reference(const ModelData *d, double t, double out[4]) {
    double w = 2.0 * PI / d->period;
    double z = d->z0 + (d->helix ? d->climb_rate * t : 0.0);
    out[0] = d->radius * cos(w * t);
    out[1] = d->radius * sin(w * t);
    out[2] = z;
    out[3] = d->psi;
}

static void publish(ModelData *d, double t) {
    double r[4];
    reference(d, t, r);
    d->x_ref = r[0]; d->y_ref = r[1]; d->z_ref = r[2]; d->psi_ref = r[3];
}

/* Trajectory.__post_init__: every problem, joined by "; " */
static int check(ModelData *d, char *msg, size_t n) {
    size_t k = 0;
    int bad = 0;
    char v[QF_STRING_MAX + 16];
    msg[0] = '\0';
#define ADD(...) do { if (k < n) k += (size_t)snprintf(msg + k, n - k, __VA_ARGS__); bad = 1; } while (0)
    if (d->kind_code == 1) d->helix = 0;  /* kind_code checked by qf_initialize */
    else if (d->kind_code == 2) d->helix = 1;
    else if (strcmp(d->kind, "circle") == 0) d->helix = 0;
    else if (strcmp(d->kind, "helix") == 0) d->helix = 1;
    else {
        qf6_repr_str(d->kind, v, sizeof v);
        ADD("%skind must be one of ('circle', 'helix'), got %s", bad ? "; " : "", v);
    }
    const char *names[5] = {"radius", "period", "z0", "climb_rate", "psi"};
    const double vals[5] = {d->radius, d->period, d->z0, d->climb_rate, d->psi};
    for (int i = 0; i < 5; i++)
        if (!isfinite(vals[i])) {
            qf_repr_double(vals[i], v, sizeof v);
            ADD("%s%s must be finite, got %s", bad ? "; " : "", names[i], v);
        }
    if (d->radius < 0.0) {
        qf_repr_double(d->radius, v, sizeof v);
        ADD("%sradius must be >= 0, got %s", bad ? "; " : "", v);
    }
    if (!(d->period > 0.0)) {
        qf_repr_double(d->period, v, sizeof v);
        ADD("%speriod must be > 0, got %s", bad ? "; " : "", v);
    }
#undef ADD
    return bad ? -1 : 0;
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env) {
    ModelData *d = (ModelData *)data;
    char msg[2 * QF_STRING_MAX + 512];
    static const char *const kinds[2] = {"circle", "helix"};
    d->ready = 0;
    if (qf_choice_from_code("kind_code", d->kind_code, kinds, 2, "kind", msg, sizeof msg) == -2) {
        env->log(env, QF_ERROR, "%s", msg);
        return QF_ERROR;
    }
    if (check(d, msg, sizeof msg)) {
        env->log(env, QF_ERROR, "parameters: %s", msg);
        return QF_ERROR;
    }
    d->ready = 1;
    publish(d, start_time);
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env) {
    ModelData *d = (ModelData *)data;
    if (!d->ready) {
        env->log(env, QF_ERROR, "not initialised (parameters were invalid)");
        return QF_ERROR;
    }
    publish(d, t + h);
    return QF_OK;
}
