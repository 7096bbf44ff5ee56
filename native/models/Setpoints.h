/* Setpoints - native twin of fmu_sources/Setpoints.py (signals.schedule.SetpointSchedule + SineWave). */
#ifndef QF_SETPOINTS_H
#define QF_SETPOINTS_H
#include "qfmu.h"

#define SP_MAX_ROWS 520  /* a row takes at least 8 characters of the 4096 of the String */

typedef struct {
    double pitch_ref, roll_ref, yaw_ref;
    char schedule[QF_STRING_MAX];
    double pitch_amplitude, pitch_period, pitch_phase;
    double roll_amplitude, roll_period, roll_phase;
    double yaw_amplitude, yaw_period, yaw_phase;
    /* the core */
    int initialized;
    int nrows;
    double rows[SP_MAX_ROWS][4];  /* t, pitch_ref, roll_ref, yaw_ref */
    int sine_active;
} ModelData;

#endif
