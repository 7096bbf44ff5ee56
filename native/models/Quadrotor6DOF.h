/* Quadrotor6DOF - native twin of plant_model/quadrotor6dof.py (QuadrotorPlant) behind the
 * shell fmu_sources/Quadrotor6DOF.py: one ModelData holds a whole instance.
 * Co-Simulation (as the twin) and Model Exchange (qfmu.h; states xs = the outputs x..r,
 * derivatives dxs, event indicators zi; fmu_support/me_variables.py declares them). */
#ifndef QF_QUADROTOR6DOF_H
#define QF_QUADROTOR6DOF_H
#include "qfmu.h"
#include "prng.h"

/* purpose of the sensor-noise stream (plant_model.quadrotor6dof.SENSOR_NOISE_PURPOSE) */
#define Q6_SENSOR_NOISE_PURPOSE 1

typedef struct {
    /* inputs */
    double U1, U2, U3, U4;
    double dU1, dU2, dU3, dU4;
    /* outputs: true state and measurements (STATE_NAMES order) */
    double x, y, z, xdot, ydot, zdot, phi, theta, psi, p, q, r;
    double x_meas, y_meas, z_meas, xdot_meas, ydot_meas, zdot_meas;
    double phi_meas, theta_meas, psi_meas, p_meas, q_meas, r_meas;
    /* parameters */
    double x0, y0, z0, psi0;
    int seed;
    double noise_pos, noise_vel, noise_angle, noise_rate;
    int substeps;
    double Jx, Jy, Jz, Jr, l, kf, kM, m, g, ktx, kty, ktz, krx, kry, krz;
    double z_floor, max_tilt;
    /* internal state (QuadrotorPlant: x, y_meas, t, sensor) */
    int ready;                 /* 1 after a successful qf_initialize */
    double xs[12];             /* true state */
    double ym[12];             /* latest measurement */
    double t;                  /* time of xs */
    double noise_std[12];
    qf_prng rng;               /* prng.Stream(seed, Q6_SENSOR_NOISE_PURPOSE) */
    double noise[12];          /* the noise sample of the latest measurement: ym = xs + noise */
    /* Model Exchange (fmu_support/me_variables.py: der(x).. -> dxs, indicators -> zi) */
    double noise_period;       /* parameter: the ZOH grid of the sensor noise (time events) */
    double dxs[12];            /* der(x) .. der(r) */
    double zi[3];              /* z - z_floor, max_tilt - |phi|, max_tilt - |theta| */
    double me_t0;              /* start time: the noise grid is me_t0 + k noise_period */
    long long me_k;            /* index of the next noise grid point (1 after qf_initialize) */
    int me_noisy;              /* 1 when some noise std is > 0 (else no time events) */
} ModelData;

#endif
