/* Disturbance - native twin of fmu_sources/Disturbance.py (signals.schedule.PulseSchedule + WhiteNoise). */
#ifndef QF_DISTURBANCE_H
#define QF_DISTURBANCE_H
#include "qfmu.h"

#define DI_MAX_ROWS 350  /* a row takes at least 12 characters of the 4096 of the String */

typedef struct {
    double dVf, dVr, dVl, dVb;
    char pulses[QF_STRING_MAX];
    double noise_std;
    int noise_seed;
    double noise_period;
    /* the core (no hidden state: the noise is counter-based) */
    int initialized;
    int nrows;
    double rows[DI_MAX_ROWS][6];  /* t_start, duration, dVf, dVr, dVl, dVb */
} ModelData;

#endif
