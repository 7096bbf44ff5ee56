/* Setpoints - piecewise-constant attitude setpoints from the String parameter 'schedule'
 * (rows 't pitch_ref roll_ref yaw_ref') or its numeric form (schedule_rows > 0: rows
 * schedule_t_<i>, schedule_pitch_<i>, schedule_roll_<i>, schedule_yaw_<i>; the String is then
 * ignored), plus optional sines; native twin of fmu_sources/Setpoints.py, signals/schedule.py
 * and signals/numeric.py (same grammar, same messages, same floating-point operations). */
#include <stddef.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "Setpoints.h"
#include "schedule.h"

#define EPS_T 1e-9
#define PI 3.141592653589793  /* math.pi */

const size_t QF_DATA_SIZE = sizeof(ModelData);

#define SP_NUM_ROW_OFFSETS(i) offsetof(ModelData, schedule_t_##i), offsetof(ModelData, schedule_pitch_##i), \
    offsetof(ModelData, schedule_roll_##i), offsetof(ModelData, schedule_yaw_##i),
static const size_t NUM_OFFSETS[SP_NUM_ROWS * 4] = {SP_FOR_NUM_ROWS(SP_NUM_ROW_OFFSETS)};
static const char *const NUM_COLUMNS[4] = {"t", "pitch", "roll", "yaw"};

void qf_set_start_values(void *data) {
    ModelData *m = data;
    m->pitch_ref = 22.0; m->roll_ref = 20.0; m->yaw_ref = 0.0;
    snprintf(m->schedule, sizeof m->schedule, "0 22 20 0");
    m->pitch_amplitude = m->pitch_period = m->pitch_phase = 0.0;
    m->roll_amplitude = m->roll_period = m->roll_phase = 0.0;
    m->yaw_amplitude = m->yaw_period = m->yaw_phase = 0.0;
    m->schedule_rows = 0;
    for (int k = 0; k < SP_NUM_ROWS * 4; k++) *(double *)((char *)m + NUM_OFFSETS[k]) = 0.0;
    m->initialized = 0;
}

/* "(a, b, c)": Python repr of a tuple of 3 floats */
static void repr3(const double v[3], char *out, size_t len) {
    char r[3][40];
    for (int i = 0; i < 3; i++) qf_repr_double(v[i], r[i], sizeof r[i]);
    snprintf(out, len, "(%s, %s, %s)", r[0], r[1], r[2]);
}

/* SetpointSchedule.value(t) + SineWave.value(t) (SumSignal when a sine is on) */
static void value(const ModelData *m, double t, double out[3]) {
    const double *cur = m->rows[0];
    for (int i = 0; i < m->nrows; i++) {
        if (m->rows[i][0] <= t + EPS_T) cur = m->rows[i];
        else break;
    }
    double s[3] = {cur[1], cur[2], cur[3]};
    if (!m->sine_active) { out[0] = s[0]; out[1] = s[1]; out[2] = s[2]; return; }
    double a[3] = {m->pitch_amplitude, m->roll_amplitude, m->yaw_amplitude};
    double p[3] = {m->pitch_period, m->roll_period, m->yaw_period};
    double ph[3] = {m->pitch_phase, m->roll_phase, m->yaw_phase};
    for (int i = 0; i < 3; i++) {
        /* a sin(2 pi t / p + ph), 0 when off; sum() starts from 0 */
        double w = (a[i] != 0.0 && p[i] > 0.0) ? a[i] * sin(2.0 * PI * t / p[i] + ph[i]) : 0.0;
        out[i] = 0.0 + s[i] + w;
    }
}

/* the references at time t into the outputs */
static void publish(ModelData *m, double t) {
    double out[3];
    value(m, t, out);
    m->pitch_ref = out[0]; m->roll_ref = out[1]; m->yaw_ref = out[2];
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env) {
    ModelData *m = data;
    char err[QF_MESSAGE_MAX];
    m->initialized = 0;
    if (m->schedule_rows != 0) {  /* the numeric form wins; the String is not even parsed */
        if (qf_numeric_rows(m, NUM_OFFSETS, m->schedule_rows, SP_NUM_ROWS, 4, "schedule", NUM_COLUMNS,
                            &m->rows[0][0], err, sizeof err) != 0) {
            env->log(env, QF_ERROR, "%s", err);
            return QF_ERROR;
        }
        m->nrows = m->schedule_rows;
        for (int i = 1; i < m->nrows; i++) {
            if (!(m->rows[i][0] > m->rows[i - 1][0])) {
                char a[40], b[40];
                qf_repr_double(m->rows[i][0], a, sizeof a);
                qf_repr_double(m->rows[i - 1][0], b, sizeof b);
                env->log(env, QF_ERROR, "parameter schedule_t_%d = %s: not after schedule_t_%d = %s (the rows "
                         "must be sorted in time)", i + 1, a, i, b);
                return QF_ERROR;
            }
        }
    } else if (qf_parse_rows(m->schedule, 4, "setpoint schedule", &m->rows[0][0], SP_MAX_ROWS, &m->nrows,
                             err, sizeof err) != 0) {
        env->log(env, QF_ERROR, "parameter schedule: %s", err);
        return QF_ERROR;
    }
    if (m->nrows == 0) {
        env->log(env, QF_ERROR, "parameter schedule: setpoint schedule is empty: give at least one row "
                 "'t pitch roll yaw'");
        return QF_ERROR;
    }
    for (int i = 1; i < m->nrows; i++) {
        if (!(m->rows[i][0] > m->rows[i - 1][0])) {
            char a[40], b[40];
            qf_repr_double(m->rows[i][0], a, sizeof a);
            qf_repr_double(m->rows[i - 1][0], b, sizeof b);
            env->log(env, QF_ERROR, "parameter schedule: setpoint schedule row %d: time %s is not after %s", i + 1, a, b);
            return QF_ERROR;
        }
    }
    /* SineWave.__post_init__ */
    double amp[3] = {m->pitch_amplitude, m->roll_amplitude, m->yaw_amplitude};
    double per[3] = {m->pitch_period, m->roll_period, m->yaw_period};
    double pha[3] = {m->pitch_phase, m->roll_phase, m->yaw_phase};
    const char *names[3] = {"amplitude", "period", "phase"};
    const double *vals[3] = {amp, per, pha};
    char r[160];
    for (int k = 0; k < 3; k++) {
        if (!(isfinite(vals[k][0]) && isfinite(vals[k][1]) && isfinite(vals[k][2]))) {
            repr3(vals[k], r, sizeof r);
            env->log(env, QF_ERROR, "parameter schedule: sine %s must be 3 finite values, got %s", names[k], r);
            return QF_ERROR;
        }
    }
    if (per[0] < 0.0 || per[1] < 0.0 || per[2] < 0.0) {
        repr3(per, r, sizeof r);
        env->log(env, QF_ERROR, "parameter schedule: sine periods must be >= 0, got %s", r);
        return QF_ERROR;
    }
    m->sine_active = 0;
    for (int i = 0; i < 3; i++) if (amp[i] != 0.0 && per[i] > 0.0) m->sine_active = 1;
    m->initialized = 1;
    publish(m, start_time);
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env) {
    ModelData *m = data;
    if (!m->initialized) {
        env->log(env, QF_ERROR, "not initialised (parameter schedule was invalid)");
        return QF_ERROR;
    }
    publish(m, t + h);
    return QF_OK;
}
