/* Setpoints - native twin of fmu_sources/Setpoints.py (signals.schedule.SetpointSchedule + SineWave). */
#ifndef QF_SETPOINTS_H
#define QF_SETPOINTS_H
#include "qfmu.h"

#define SP_MAX_ROWS 520  /* a row takes at least 8 characters of the 4096 of the String */
#define SP_NUM_ROWS 32   /* rows of the numeric form (signals.numeric.SCHEDULE_ROWS_MAX) */

/* X(i) for the rows 1..SP_NUM_ROWS of the numeric form */
#define SP_FOR_NUM_ROWS(X) X(1) X(2) X(3) X(4) X(5) X(6) X(7) X(8) X(9) X(10) X(11) X(12) X(13) X(14) X(15) \
    X(16) X(17) X(18) X(19) X(20) X(21) X(22) X(23) X(24) X(25) X(26) X(27) X(28) X(29) X(30) X(31) X(32)
/* the parameters of numeric row i: schedule_t_<i>, schedule_pitch_<i>, schedule_roll_<i>, schedule_yaw_<i> */
#define SP_NUM_ROW_FIELDS(i) double schedule_t_##i, schedule_pitch_##i, schedule_roll_##i, schedule_yaw_##i;

typedef struct {
    double pitch_ref, roll_ref, yaw_ref;
    char schedule[QF_STRING_MAX];
    double pitch_amplitude, pitch_period, pitch_phase;
    double roll_amplitude, roll_period, roll_phase;
    double yaw_amplitude, yaw_period, yaw_phase;
    /* numeric form (signals/numeric.py): rows 1..schedule_rows used when schedule_rows != 0 */
    int schedule_rows;
    SP_FOR_NUM_ROWS(SP_NUM_ROW_FIELDS)
    /* the core */
    int initialized;
    int nrows;
    double rows[SP_MAX_ROWS][4];  /* t, pitch_ref, roll_ref, yaw_ref */
    int sine_active;
} ModelData;

#endif
