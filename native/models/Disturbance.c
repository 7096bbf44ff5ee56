/* Disturbance - rectangular voltage pulses from the String parameter 'pulses' (rows
 * 't_start duration dVf dVr dVl dVb', overlaps add) or its numeric form (pulses_rows > 0: rows
 * pulses_t_start_<i>, pulses_duration_<i>, pulses_dVf_<i> .. pulses_dVb_<i>; the String is then
 * ignored) plus optional seeded white noise; native twin of fmu_sources/Disturbance.py,
 * signals/schedule.py and signals/numeric.py. The noise of sample
 * k = floor(t / noise_period + 1e-6) is noise_std times the 4 normals of the counter-based
 * stream qf_prng(noise_seed, purpose 1, k), as prng.Stream(seed, 1, k) in Python. */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include "Disturbance.h"
#include "prng.h"
#include "schedule.h"

#define EPS_T 1e-9
#define PURPOSE_WHITE_NOISE 1

const size_t QF_DATA_SIZE = sizeof(ModelData);

#define DI_NUM_ROW_OFFSETS(i) offsetof(ModelData, pulses_t_start_##i), offsetof(ModelData, pulses_duration_##i), \
    offsetof(ModelData, pulses_dVf_##i), offsetof(ModelData, pulses_dVr_##i), offsetof(ModelData, pulses_dVl_##i), \
    offsetof(ModelData, pulses_dVb_##i),
static const size_t NUM_OFFSETS[DI_NUM_ROWS * 6] = {DI_FOR_NUM_ROWS(DI_NUM_ROW_OFFSETS)};
static const char *const NUM_COLUMNS[6] = {"t_start", "duration", "dVf", "dVr", "dVl", "dVb"};

void qf_set_start_values(void *data) {
    ModelData *m = data;
    m->dVf = m->dVr = m->dVl = m->dVb = 0.0;
    m->pulses[0] = '\0';
    m->noise_std = 0.0;
    m->noise_seed = 0;
    m->noise_period = 0.1;
    m->pulses_rows = 0;
    for (int k = 0; k < DI_NUM_ROWS * 6; k++) *(double *)((char *)m + NUM_OFFSETS[k]) = 0.0;
    m->initialized = 0;
}

/* A non-negative integral double k as Python's int(k) & (2^64 - 1). */
static uint64_t index_mod64(double k) {
    if (k < 18446744073709551616.0) return (uint64_t)k;
    int e;
    double f = frexp(k, &e);                           /* k = f 2^e, f in [0.5, 1) */
    uint64_t mant = (uint64_t)ldexp(f, 53);            /* k = mant 2^(e - 53), e - 53 >= 12 */
    int shift = e - 53;
    return shift >= 64 ? 0 : mant << shift;
}

/* PulseSchedule.value(t) + WhiteNoise.value(t) (SumSignal when the noise is on) */
static void value(const ModelData *m, double t, double out[4]) {
    double pu[4] = {0.0, 0.0, 0.0, 0.0};
    for (int r = 0; r < m->nrows; r++) {
        const double *row = m->rows[r];
        if (row[0] <= t + EPS_T && t + EPS_T < row[0] + row[1])
            for (int i = 0; i < 4; i++) pu[i] += row[2 + i];
    }
    if (!(m->noise_std > 0.0)) { for (int i = 0; i < 4; i++) out[i] = pu[i]; return; }
    double nz[4] = {0.0, 0.0, 0.0, 0.0};
    double k = floor(t / m->noise_period + 1e-6);
    if (k >= 0.0 && isfinite(k)) {
        qf_prng g;
        qf_prng_init(&g, (int64_t)m->noise_seed, PURPOSE_WHITE_NOISE, index_mod64(k));
        double e0 = qf_prng_normal(&g), e1 = qf_prng_normal(&g), e2 = qf_prng_normal(&g), e3 = qf_prng_normal(&g);
        nz[0] = m->noise_std * e0; nz[1] = m->noise_std * e1; nz[2] = m->noise_std * e2; nz[3] = m->noise_std * e3;
    }
    for (int i = 0; i < 4; i++) out[i] = 0.0 + pu[i] + nz[i];  /* sum() starts from 0 */
}

static void publish(ModelData *m, double t) {
    double out[4];
    value(m, t, out);
    m->dVf = out[0]; m->dVr = out[1]; m->dVl = out[2]; m->dVb = out[3];
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env) {
    ModelData *m = data;
    char err[QF_MESSAGE_MAX], r[40], rs[200];
    m->initialized = 0;
    if (m->pulses_rows != 0) {  /* the numeric form wins; the String is not even parsed */
        if (qf_numeric_rows(m, NUM_OFFSETS, m->pulses_rows, DI_NUM_ROWS, 6, "pulses", NUM_COLUMNS, &m->rows[0][0],
                            err, sizeof err) != 0) {
            env->log(env, QF_ERROR, "%s", err);
            return QF_ERROR;
        }
        m->nrows = m->pulses_rows;
        for (int i = 0; i < m->nrows; i++) {
            if (!(m->rows[i][1] > 0.0)) {
                qf_repr_double(m->rows[i][1], r, sizeof r);
                env->log(env, QF_ERROR, "parameter pulses_duration_%d = %s: must be positive", i + 1, r);
                return QF_ERROR;
            }
        }
    } else if (qf_parse_rows(m->pulses, 6, "pulse schedule", &m->rows[0][0], DI_MAX_ROWS, &m->nrows, err,
                             sizeof err) != 0) {
        env->log(env, QF_ERROR, "parameter pulses: %s", err);
        return QF_ERROR;
    }
    for (int i = 0; i < m->nrows; i++) {
        if (m->rows[i][1] <= 0) {
            qf_repr_double(m->rows[i][1], r, sizeof r);
            env->log(env, QF_ERROR, "parameter pulses: pulse row %d: duration %s must be positive", i + 1, r);
            return QF_ERROR;
        }
    }
    /* WhiteNoise.__post_init__ with std = (noise_std,) * 4 */
    if (!(isfinite(m->noise_std) && m->noise_std >= 0.0)) {
        qf_repr_double(m->noise_std, r, sizeof r);
        snprintf(rs, sizeof rs, "(%s, %s, %s, %s)", r, r, r, r);
        env->log(env, QF_ERROR, "noise parameters: noise std must be 4 finite values >= 0, got %s", rs);
        return QF_ERROR;
    }
    if (!(isfinite(m->noise_period) && m->noise_period > 0.0)) {
        qf_repr_double(m->noise_period, r, sizeof r);
        env->log(env, QF_ERROR, "noise parameters: noise period must be positive, got %s", r);
        return QF_ERROR;
    }
    m->initialized = 1;
    publish(m, start_time);
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env) {
    ModelData *m = data;
    if (!m->initialized) {
        env->log(env, QF_ERROR, "not initialised (parameter pulses was invalid)");
        return QF_ERROR;
    }
    publish(m, t + h);
    return QF_OK;
}
