/* QfGain - the layer's test model: a gain with every FMI type, a String parameter, noise from
 * the portable generator, an integrator, and faults on demand (error, discard, terminate, NaN). */
#ifndef QF_QFGAIN_H
#define QF_QFGAIN_H
#include "prng.h"
#include "qfmu.h"

typedef struct {
    /* inputs */
    double u;
    /* parameters */
    double k;            /* tunable gain */
    double offset;       /* fixed */
    int seed;            /* fixed */
    int enabled;         /* tunable Boolean */
    char label[QF_STRING_MAX];  /* fixed String */
    double fail_at, discard_at, terminate_at, nan_at;  /* tunable: times of the faults (<0: never) */
    /* outputs */
    double y, acc, noise;
    int n_steps;
    int positive;
    char echo[QF_STRING_MAX];
    /* internal */
    qf_prng rng;
    int initialized;
} ModelData;

#endif
