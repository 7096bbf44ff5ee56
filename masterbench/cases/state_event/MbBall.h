/* MbBall: a ball dropped from h0 onto a floor at h = 0 (masterbench case state-event).
 * Model Exchange (states h, v; event indicator h) and exact Co-Simulation (piecewise parabola). */
#ifndef MBBALL_H
#define MBBALL_H

typedef struct {
    double h0, g, e, v_min;   /* parameters: drop height, gravity, restitution, resting threshold */
    double h, v;              /* continuous states (outputs) */
    int bounces;              /* output: rebounds so far */
    int resting;              /* local Boolean: on the floor for good */
    double der_h, der_v;      /* variables der(h), der(v) */
    double z_floor;           /* event indicator: h falling, h + v^2/(2g) rising, g resting */
    double t_f, h_f, v_f;     /* Co-Simulation: start time, height and velocity of the current flight */
} ModelData;

#endif
