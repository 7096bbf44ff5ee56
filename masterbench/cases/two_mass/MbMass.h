/* MbMass: one mass of the linear two-mass oscillator (masterbench cases two-mass,
 * two-mass-stiff, multi-rate, discard). Fields named as the FMU variables (qfmu.h). */
#ifndef MBMASS_H
#define MBMASS_H

typedef struct {
    /* parameters */
    double m, k, kc, x0, v0;
    double discard_from, discard_to, max_step;
    int corrupt;
    /* input */
    double x_other;
    /* outputs */
    double x, v, n_steps;
} ModelData;

#endif
