/* Quadrotor6DOF - the nonlinear 12-state quadrotor of Islam et al., eq. (1)-(13), as a sampled
 * plant with input disturbance and seeded sensor noise.
 *
 * Mirrors plant_model/quadrotor6dof.py line by line (same names, same order of floating-point
 * operations, so both flavours give the same doubles):
 *   f()              right-hand side, eq. (5)-(13)
 *   omega_r()        Omega_r = w1 - w2 + w3 - w4 from eq. (1)-(4) inverted
 *   check_envelope() crash: non-finite state, z < z_floor, |phi| or |theta| > max_tilt
 *   rk4_step()       step(): classical RK4, `substeps` equal substeps, u + d held
 *   measure()        QuadSensor.measure(): y = x + noise_std * n, 12 normals of
 *                    prng.Stream(seed, 1) per measurement
 * A crash or a non-finite state is an error (QF_ERROR with the Python message); the state
 * and outputs stay at their last valid values, so no NaN ever reaches an output.
 *
 * Model Exchange (qfmu.h, DESIGN section 11), same ModelData:
 *   continuous states  xs (STATE_NAMES order; the outputs x..r are its copy), derivatives
 *                      dxs = f(xs, u + d): the very function the CS RK4 calls
 *   event indicators   zi = [z - z_floor, max_tilt - |phi|, max_tilt - |theta|]; a crossing
 *                      (indicator < 0, or = 0 and heading out) is the CS crash: the model logs
 *                      the QuadrotorCrash text and asks to terminate
 *   sensor noise       zero-order hold on the grid t0 + k noise_period (time events): the draw
 *                      at t0 is qf_initialize's, each grid point draws the next 12 normals of
 *                      the same stream, so *_meas = true state + the sample held since the
 *                      last grid point, and at the grid points ME equals CS stepped with
 *                      h = noise_period (the CS draws at every communication point). With all
 *                      noise std 0 there is no grid (no time events). */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "Quadrotor6DOF.h"
#include "quad6_util.h"

const size_t QF_DATA_SIZE = sizeof(ModelData);

#define PI 3.141592653589793      /* math.pi */
#define DEG_TO_RAD (PI / 180.0)   /* CPython math.radians: x * (pi / 180) */
#define RAD_TO_DEG (180.0 / PI)   /* CPython math.degrees: x * (180 / pi) */

enum { IX, IY, IZ, IXD, IYD, IZD, IPHI, ITHETA, IPSI, IP, IQ, IR };
static const char *const STATE_NAMES[12] = {"x", "y", "z", "xdot", "ydot", "zdot",
                                            "phi", "theta", "psi", "p", "q", "r"};

#define MSG 1024

/* the outputs x..r = s (the true state) */
static void publish_state(ModelData *d, const double *s) {
    d->x = s[0]; d->y = s[1]; d->z = s[2]; d->xdot = s[3]; d->ydot = s[4]; d->zdot = s[5];
    d->phi = s[6]; d->theta = s[7]; d->psi = s[8]; d->p = s[9]; d->q = s[10]; d->r = s[11];
}

/* the outputs x_meas..r_meas = y */
static void publish_meas(ModelData *d, const double *y) {
    d->x_meas = y[0]; d->y_meas = y[1]; d->z_meas = y[2]; d->xdot_meas = y[3]; d->ydot_meas = y[4];
    d->zdot_meas = y[5]; d->phi_meas = y[6]; d->theta_meas = y[7]; d->psi_meas = y[8]; d->p_meas = y[9];
    d->q_meas = y[10]; d->r_meas = y[11];
}

static void publish(ModelData *d) {
    publish_state(d, d->xs);
    publish_meas(d, d->ym);
}

void qf_set_start_values(void *data) {
    ModelData *d = (ModelData *)data;
    /* QuadrotorParams() defaults (Islam Table 1) */
    d->Jx = 7.5e-3; d->Jy = 7.5e-3; d->Jz = 1.3e-2; d->Jr = 6e-5; d->l = 0.23;
    d->kf = 3.13e-5; d->kM = 7.5e-7; d->m = 0.65; d->g = 9.81;
    d->ktx = 0.1; d->kty = 0.1; d->ktz = 0.15; d->krx = 0.1; d->kry = 0.1; d->krz = 0.15;
    d->z_floor = 0.0;
    d->max_tilt = 80.0 * DEG_TO_RAD;
    d->U1 = d->m * d->g;  /* hover */
    d->U2 = d->U3 = d->U4 = 0.0;
    d->dU1 = d->dU2 = d->dU3 = d->dU4 = 0.0;
    d->x0 = 0.0; d->y0 = 0.0; d->z0 = 1.0; d->psi0 = 0.0;
    d->seed = 0;
    d->noise_pos = d->noise_vel = d->noise_angle = d->noise_rate = 0.0;
    d->substeps = 2;
    d->noise_period = 0.01;  /* fmu_support/me_variables.py: the DefaultExperiment step */
    d->ready = 0;
    for (int i = 0; i < 12; i++) d->xs[i] = d->ym[i] = d->noise[i] = d->dxs[i] = 0.0;
    d->xs[IZ] = d->ym[IZ] = 1.0;  /* hover_state(0, 0, 1) */
    publish(d);
}

/* _omega_r: rotor speeds from eq. (1)-(4) inverted; negative squares clipped (max(v, 0.0)). */
static double clip0(double v) { return (0.0 > v) ? 0.0 : v; }  /* Python max(v, 0.0) */

static double omega_r(double U1, double U2, double U3, double U4, const ModelData *P) {
    double s13 = 0.5 * (U1 / P->kf + U4 / P->kM);
    double s24 = 0.5 * (U1 / P->kf - U4 / P->kM);
    double d13 = U3 / (P->l * P->kf);
    double d42 = U2 / (P->l * P->kf);
    double w1 = sqrt(clip0(0.5 * (s13 + d13)));
    double w3 = sqrt(clip0(0.5 * (s13 - d13)));
    double w2 = sqrt(clip0(0.5 * (s24 - d42)));
    double w4 = sqrt(clip0(0.5 * (s24 + d42)));
    return w1 - w2 + w3 - w4;
}

/* f(): dx/dt of eq. (5)-(13) with U = u + d (already added: plant_input()). Returns -1 where
 * Python's math.cos/sin raise (an infinite angle: the state blew up within the step), else 0.
 * The one right-hand side of both interfaces: the CS RK4 (rk4_step) and ME (qf_me_eval). */
static int f(const double *x, double U1, double U2, double U3, double U4, const ModelData *P,
              double *out) {
    double xd = x[IXD], yd = x[IYD], zd = x[IZD], phi = x[IPHI], th = x[ITHETA], psi = x[IPSI];
    double p = x[IP], q = x[IQ], r = x[IR];
    if (isinf(phi) || isinf(th) || isinf(psi)) return -1;
    double cphi = cos(phi), sphi = sin(phi);
    double cth = cos(th), sth = sin(th);
    double cpsi = cos(psi), spsi = sin(psi);
    double Om = omega_r(U1, U2, U3, U4, P);
    out[0] = xd;
    out[1] = yd;
    out[2] = zd;
    /* xddot = (U1 (cos phi sin theta cos psi + sin phi sin psi) - ktx xdot) / m */
    out[3] = (U1 * (cphi * sth * cpsi + sphi * spsi) - P->ktx * xd) / P->m;
    /* yddot = (U1 (cos phi sin theta sin psi - sin phi cos psi) - kty ydot) / m */
    out[4] = (U1 * (cphi * sth * spsi - sphi * cpsi) - P->kty * yd) / P->m;
    /* zddot = (U1 cos phi cos theta - ktz zdot) / m - g */
    out[5] = (U1 * cphi * cth - P->ktz * zd) / P->m - P->g;
    /* phidot = p + (q sin phi + r cos phi) tan theta; thetadot; psidot */
    out[6] = p + (q * sphi + r * cphi) * sth / cth;
    out[7] = q * cphi - r * sphi;
    out[8] = (q * sphi + r * cphi) / cth;
    /* pdot = (U2 - krx p + (Jy - Jz) q r - Jr q Omega_r) / Jx, qdot, rdot */
    out[9] = (U2 - P->krx * p + (P->Jy - P->Jz) * q * r - P->Jr * q * Om) / P->Jx;
    out[10] = (U3 - P->kry * q + (P->Jz - P->Jx) * p * r + P->Jr * p * Om) / P->Jy;
    out[11] = (U4 - P->krz * r + (P->Jx - P->Jy) * p * q) / P->Jz;
    return 0;
}

/* U = u + d, as f() of plant_model/quadrotor6dof.py adds them (U1 = u[0]; U1 += d[0]) */
static void plant_input(const double *u, const double *dist, double *U) {
    for (int i = 0; i < 4; i++) {
        U[i] = u[i];
        U[i] += dist[i];
    }
}

/* QuadrotorCrash(...) text: "quadrotor crash at t = {time:.6g} s: {reason} ({state} = {value:.6g})" */
static void crash_text(char *buf, size_t n, const char *state, double value, double time, const char *reason) {
    char ts[40], vs[40];
    qf6_fmt_g(time, 6, ts, sizeof ts);
    qf6_fmt_g(value, 6, vs, sizeof vs);
    snprintf(buf, n, "quadrotor crash at t = %s s: %s (%s = %s)", ts, reason, state, vs);
}

/* the two crash texts of check_envelope() past the non-finite check */
static void floor_crash_text(const double *x, double t, const ModelData *P, char *buf, size_t n) {
    char reason[128], g[40];
    qf6_fmt_g(P->z_floor, 6, g, sizeof g);
    snprintf(reason, sizeof reason, "below the floor z_floor = %s m", g);
    crash_text(buf, n, "z", x[IZ], t, reason);
}

static void tilt_crash_text(const double *x, int i, double t, const ModelData *P, char *buf, size_t n) {
    char reason[128], g[40];
    qf6_fmt_g(RAD_TO_DEG * P->max_tilt, 6, g, sizeof g);
    snprintf(reason, sizeof reason, "tilt beyond max_tilt = %s deg", g);
    crash_text(buf, n, STATE_NAMES[i], x[i], t, reason);
}

/* 0 if every state is finite, else -1 with the crash message in buf */
static int check_finite(const double *x, double t, char *buf, size_t n) {
    for (int i = 0; i < 12; i++)
        if (!isfinite(x[i])) { crash_text(buf, n, STATE_NAMES[i], x[i], t, "non-finite state"); return -1; }
    return 0;
}

/* check_envelope(): 0 if x is valid, else -1 with the crash message in buf */
static int check_envelope(const double *x, double t, const ModelData *P, char *buf, size_t n) {
    if (check_finite(x, t, buf, n)) return -1;
    if (x[IZ] < P->z_floor) {
        floor_crash_text(x, t, P, buf, n);
        return -1;
    }
    for (int i = IPHI; i <= ITHETA; i++)
        if (fabs(x[i]) > P->max_tilt) {
            tilt_crash_text(x, i, t, P, buf, n);
            return -1;
        }
    return 0;
}

/* step(): RK4 with `substeps` substeps of h = dt / substeps, u + d held; envelope at t + dt.
 * xk (in/out) is changed only on success. */
static int rk4_step(double *xk_io, const double *u, const double *dist, double dt, const ModelData *P,
                    double t, int substeps, char *buf, size_t n) {
    double xk[12], k1[12], k2[12], k3[12], k4[12], xt[12];
    double h = dt / substeps;
    memcpy(xk, xk_io, sizeof xk);
    for (int i = 0; i < 12; i++)
        if (!isfinite(xk[i])) return check_envelope(xk, t, P, buf, n);
    for (int i = 0; i < 4; i++)
        if (!isfinite(u[i]) || !isfinite(dist[i])) {
            crash_text(buf, n, "u", NAN, t, "non-finite input or disturbance");
            return -1;
        }
    double U[4];
    plant_input(u, dist, U);  /* f(): U = u + d */
    const double U1 = U[0], U2 = U[1], U3 = U[2], U4 = U[3];
    double hh = 0.5 * h, h6 = h / 6.0;
    for (int s = 0; s < substeps; s++) {
        int bad = f(xk, U1, U2, U3, U4, P, k1);
        for (int i = 0; i < 12; i++) xt[i] = xk[i] + hh * k1[i];  /* xk + 0.5 h k1 */
        bad = bad || f(xt, U1, U2, U3, U4, P, k2);
        for (int i = 0; i < 12; i++) xt[i] = xk[i] + hh * k2[i];
        bad = bad || f(xt, U1, U2, U3, U4, P, k3);
        for (int i = 0; i < 12; i++) xt[i] = xk[i] + h * k3[i];    /* xk + h k3 */
        bad = bad || f(xt, U1, U2, U3, U4, P, k4);
        if (bad) {  /* Python: ValueError from math.cos -> xk = nan */
            for (int i = 0; i < 12; i++) xk[i] = NAN;
            break;
        }
        /* xk + (h / 6) (k1 + 2 k2 + 2 k3 + k4) */
        for (int i = 0; i < 12; i++) xk[i] = xk[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    if (check_envelope(xk, t + dt, P, buf, n)) return -1;
    memcpy(xk_io, xk, sizeof xk);
    return 0;
}

/* QuadSensor.measure(): n = 12 normals in state order; y = x + noise_std * n (the sample
 * noise_std * n is kept: Model Exchange holds it until the next grid point) */
static void measure(ModelData *d) {
    double nrm[12];
    for (int i = 0; i < 12; i++) nrm[i] = qf_prng_normal(&d->rng);
    for (int i = 0; i < 12; i++) {
        d->noise[i] = d->noise_std[i] * nrm[i];
        d->ym[i] = d->xs[i] + d->noise[i];
    }
}


qf_status qf_initialize(void *data, double start_time, const qf_env *env) {
    ModelData *d = (ModelData *)data;
    char msg[MSG];
    d->ready = 0;
    /* QuadrotorParams.__post_init__: parameters that divide must be > 0 */
    {
        static const char *const names[7] = {"Jx", "Jy", "Jz", "l", "kf", "kM", "m"};
        const double vals[7] = {d->Jx, d->Jy, d->Jz, d->l, d->kf, d->kM, d->m};
        size_t k = (size_t)snprintf(msg, sizeof msg, "QuadrotorParams: ");
        int bad = 0;
        for (int i = 0; i < 7; i++)
            if (!(vals[i] > 0.0)) {
                char r[40];
                qf_repr_double(vals[i], r, sizeof r);
                if (k < sizeof msg)
                    k += (size_t)snprintf(msg + k, sizeof msg - k, "%s%s must be > 0 (it divides in the model), got %s",
                                          bad ? "; " : "", names[i], r);
                bad = 1;
            }
        if (bad) { env->log(env, QF_ERROR, "%s", msg); return QF_ERROR; }
    }
    if (d->substeps < 1) {
        env->log(env, QF_ERROR, "parameter substeps = %d: must be >= 1", d->substeps);
        return QF_ERROR;
    }
    if (!(d->noise_period > 0.0) || !isfinite(d->noise_period)) {
        char r[40];
        qf_repr_double(d->noise_period, r, sizeof r);
        env->log(env, QF_ERROR, "parameter noise_period = %s: must be a finite number > 0", r);
        return QF_ERROR;
    }
    /* noise = [noise_pos] * 3 + [noise_vel] * 3 + [noise_angle] * 3 + [noise_rate] * 3 */
    for (int i = 0; i < 3; i++) {
        d->noise_std[i] = d->noise_pos;
        d->noise_std[3 + i] = d->noise_vel;
        d->noise_std[6 + i] = d->noise_angle;
        d->noise_std[9 + i] = d->noise_rate;
    }
    /* hover_state(x0, y0, z0, psi0) */
    for (int i = 0; i < 12; i++) d->xs[i] = 0.0;
    d->xs[IX] = d->x0; d->xs[IY] = d->y0; d->xs[IZ] = d->z0; d->xs[IPSI] = d->psi0;
    qf_prng_init(&d->rng, (int64_t)d->seed, Q6_SENSOR_NOISE_PURPOSE, 0);
    d->t = start_time;
    if (check_envelope(d->xs, d->t, d, msg, sizeof msg)) {
        env->log(env, QF_ERROR, "initial state: %s", msg);
        return QF_ERROR;
    }
    measure(d);  /* the first measurement, at t0 */
    publish(d);
    /* Model Exchange: the noise grid t0 + k noise_period, k = 0 drawn just now */
    d->me_t0 = start_time;
    d->me_k = 1;
    d->me_noisy = 0;
    for (int i = 0; i < 12; i++)
        if (d->noise_std[i] != 0.0) d->me_noisy = 1;
    for (int i = 0; i < 3; i++) d->zi[i] = 0.0;
    d->ready = 1;
    return QF_OK;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env) {
    ModelData *d = (ModelData *)data;
    char msg[MSG];
    if (!d->ready) {
        env->log(env, QF_ERROR, "plant not initialised (initialization failed earlier)");
        return QF_ERROR;
    }
    const double u[4] = {d->U1, d->U2, d->U3, d->U4};
    const double dist[4] = {d->dU1, d->dU2, d->dU3, d->dU4};
    d->t = t;  /* QuadrotorPlant.step(u, d, h, t=t) */
    if (rk4_step(d->xs, u, dist, h, d, d->t, d->substeps, msg, sizeof msg)) {
        env->log(env, QF_ERROR, "%s", msg);
        return QF_ERROR;
    }
    d->t += h;
    measure(d);
    publish(d);
    return QF_OK;
}

/* ---- Model Exchange (qfmu.h) */

const size_t QF_NX = 12;  /* xs, STATE_NAMES order */
const size_t QF_NZ = 3;   /* zi */

void qf_me_get_states(const void *data, double *x) {
    const ModelData *d = (const ModelData *)data;
    memcpy(x, d->xs, sizeof d->xs);
}

void qf_me_set_states(void *data, const double *x) {
    ModelData *d = (ModelData *)data;
    memcpy(d->xs, x, sizeof d->xs);
    publish_state(d, d->xs);  /* the outputs x..r are the states */
}

void qf_me_nominals(const void *data, double *nominal) {
    (void)data;
    /* m, m/s, rad, rad/s: a flight is O(1) in each (the absolute tolerance is rtol * nominal) */
    for (int i = 0; i < 12; i++) nominal[i] = 1.0;
}

/* the event indicators at state x: z - z_floor, max_tilt - |phi|, max_tilt - |theta| */
static void indicators(const double *x, const ModelData *P, double *z) {
    z[0] = x[IZ] - P->z_floor;
    z[1] = P->max_tilt - fabs(x[IPHI]);
    z[2] = P->max_tilt - fabs(x[ITHETA]);
}

/* dx = f(x, u + d) with the inputs in d; -1 (message in buf) when a state or a derivative is not finite */
static int me_rhs(const ModelData *d, const double *x, double t, double *dx, char *buf, size_t n) {
    const double u[4] = {d->U1, d->U2, d->U3, d->U4};
    const double dist[4] = {d->dU1, d->dU2, d->dU3, d->dU4};
    double U[4];
    if (check_finite(x, t, buf, n)) return -1;
    plant_input(u, dist, U);
    if (f(x, U[0], U[1], U[2], U[3], d, dx)) {  /* not reached: f fails only on an infinite angle */
        crash_text(buf, n, "phi", x[IPHI], t, "non-finite state");
        return -1;
    }
    for (int i = 0; i < 12; i++)
        if (!isfinite(dx[i])) {
            char ts[40], vs[40], us[4][32];
            qf6_fmt_g(t, 6, ts, sizeof ts);
            qf6_fmt_g(dx[i], 6, vs, sizeof vs);
            for (int k = 0; k < 4; k++) qf_repr_double(u[k], us[k], sizeof us[k]);
            snprintf(buf, n, "non-finite derivative at t = %s s: der(%s) = %s (inputs U1..U4 = %s, %s, %s, %s "
                     "plus dU1..dU4)", ts, STATE_NAMES[i], vs, us[0], us[1], us[2], us[3]);
            return -1;
        }
    return 0;
}

qf_status qf_me_eval(void *data, double t, double *dx, double *z, const qf_env *env) {
    ModelData *d = (ModelData *)data;
    char msg[MSG];
    double y[12];
    if (!d->ready) {
        env->log(env, QF_ERROR, "plant not initialised (initialization failed earlier)");
        return QF_ERROR;
    }
    if (me_rhs(d, d->xs, t, d->dxs, msg, sizeof msg)) {
        env->log(env, QF_ERROR, "%s", msg);
        return QF_ERROR;
    }
    indicators(d->xs, d, d->zi);
    for (int i = 0; i < 12; i++) y[i] = d->xs[i] + d->noise[i];  /* measure(): held sample */
    publish_state(d, d->xs);
    publish_meas(d, y);
    if (dx) memcpy(dx, d->dxs, sizeof d->dxs);
    if (z) memcpy(z, d->zi, sizeof d->zi);
    return QF_OK;
}

/* The CS crash at time t in ME terms: check_envelope() fails, or an indicator is exactly zero with
 * the state heading out (the next instant is past the boundary). 0 or -1 with the message. */
static int me_crash(const ModelData *d, double t, char *buf, size_t n) {
    double z[3], dx[12];
    if (check_envelope(d->xs, t, d, buf, n)) return -1;
    if (me_rhs(d, d->xs, t, dx, buf, n)) return -1;
    indicators(d->xs, d, z);
    if (z[0] <= 0.0 && dx[IZ] < 0.0) {
        floor_crash_text(d->xs, t, d, buf, n);
        return -1;
    }
    for (int i = IPHI; i <= ITHETA; i++) {
        const double out = (d->xs[i] > 0.0) ? dx[i] : -dx[i];  /* d|angle|/dt (angle = +-max_tilt != 0) */
        if (z[i - IPHI + 1] <= 0.0 && out > 0.0) {
            tilt_crash_text(d->xs, i, t, d, buf, n);
            return -1;
        }
    }
    return 0;
}

static double me_grid_time(const ModelData *d, long long k) {
    return d->me_t0 + (double)k * d->noise_period;
}

qf_status qf_me_event(void *data, double t, qf_me_event_info *info, const qf_env *env) {
    ModelData *d = (ModelData *)data;
    char msg[MSG];
    info->states_changed = 0;
    info->terminate = 0;
    info->next_time_defined = 0;
    info->next_time = 0.0;
    if (!d->ready) {
        env->log(env, QF_ERROR, "plant not initialised (initialization failed earlier)");
        return QF_ERROR;
    }
    /* state events: a crash ends the simulation (the CS flavour's error, with its text); logged
     * with the status QF_TERMINATE (the model asks to end: FMI 2.0 terminateSimulation, FMI 3.0
     * terminateSimulation, not an fmi2Error of the call) */
    if (me_crash(d, t, msg, sizeof msg)) {
        env->log(env, QF_TERMINATE, "%s", msg);
        info->terminate = 1;
        return QF_TERMINATE;
    }
    d->t = t;
    /* time events: every grid point due by t draws the next sample (a grid point skipped by the
     * host still draws, so the stream stays aligned with CS); tolerance: 1e-9 of the period */
    if (d->me_noisy) {
        double tk = me_grid_time(d, d->me_k);
        while (t >= tk - 1e-9 * d->noise_period) {
            measure(d);
            d->me_k++;
            tk = me_grid_time(d, d->me_k);
        }
        publish(d);
        info->next_time_defined = 1;
        info->next_time = tk;
    }
    return QF_OK;
}

qf_status qf_me_completed_step(void *data, double t, int *enter_event_mode, const qf_env *env) {
    ModelData *d = (ModelData *)data;
    char msg[MSG];
    *enter_event_mode = 0;
    if (!d->ready) {
        env->log(env, QF_ERROR, "plant not initialised (initialization failed earlier)");
        return QF_ERROR;
    }
    if (check_finite(d->xs, t, msg, sizeof msg)) {  /* (the layer refuses non-finite states: defensive) */
        env->log(env, QF_TERMINATE, "%s", msg);
        return QF_TERMINATE;
    }
    /* past the envelope without a located state event (a host stepping over a crossing):
     * the crash is reported from event mode (qf_me_event), at this time */
    if (check_envelope(d->xs, t, d, msg, sizeof msg)) *enter_event_mode = 1;
    return QF_OK;
}
