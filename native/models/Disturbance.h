/* Disturbance - native twin of fmu_sources/Disturbance.py (signals.schedule.PulseSchedule + WhiteNoise). */
#ifndef QF_DISTURBANCE_H
#define QF_DISTURBANCE_H
#include "qfmu.h"

#define DI_MAX_ROWS 350  /* a row takes at least 12 characters of the 4096 of the String */
#define DI_NUM_ROWS 16   /* rows of the numeric form (signals.numeric.PULSES_ROWS_MAX) */

/* X(i) for the rows 1..DI_NUM_ROWS of the numeric form */
#define DI_FOR_NUM_ROWS(X) X(1) X(2) X(3) X(4) X(5) X(6) X(7) X(8) X(9) X(10) X(11) X(12) X(13) X(14) X(15) X(16)
/* the parameters of numeric pulse i: pulses_t_start_<i>, pulses_duration_<i>, pulses_dVf_<i> .. pulses_dVb_<i> */
#define DI_NUM_ROW_FIELDS(i) double pulses_t_start_##i, pulses_duration_##i, pulses_dVf_##i, pulses_dVr_##i, \
    pulses_dVl_##i, pulses_dVb_##i;

typedef struct {
    double dVf, dVr, dVl, dVb;
    char pulses[QF_STRING_MAX];
    double noise_std;
    int noise_seed;
    double noise_period;
    /* numeric form (signals/numeric.py): rows 1..pulses_rows used when pulses_rows != 0 */
    int pulses_rows;
    DI_FOR_NUM_ROWS(DI_NUM_ROW_FIELDS)
    /* the core (no hidden state: the noise is counter-based) */
    int initialized;
    int nrows;
    double rows[DI_MAX_ROWS][6];  /* t_start, duration, dVf, dVr, dVl, dVb */
} ModelData;

#endif
