/* QuadrotorTestbed - the truth model of the Wu et al. 2013 3-DOF testbed, native twin of
 * plant_model/testbed.py + plant_model/params.py + fmu_sources/QuadrotorTestbed.py.
 *
 * Same floating-point operations in the same order as the Python core (Python floats and
 * math.* are C doubles and glibc), so both flavours give identical trajectories; each
 * function names its Python original. Noise: qf_prng streams (seed, purpose 1) for the
 * sensors, (seed, purpose 2) for the turbulence, drawn in the same order as Python. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "QuadrotorTestbed.h"
#include "qjson.h"
#include "schedule.h"

#define PURPOSE_SENSOR 1
#define PURPOSE_TURBULENCE 2
#define MAX_SUBSTEPS 1000000
#define ERRMAX 8192

#define PI 3.141592653589793  /* math.pi */
static const double DEG = PI / 180.0;
static const double ENCODER_ZERO_DEG[3] = {22.0, 20.0, 0.0};
static const char *const STATE_NAMES[10] = {"pitch", "roll", "yaw", "pitch_rate", "roll_rate", "yaw_rate",
                                            "F_f", "F_r", "F_l", "F_b"};
static const char *const INPUT_NAMES[4] = {"Vf", "Vr", "Vl", "Vb"};
static const char *const ANGLE_NAMES[3] = {"pitch", "roll", "yaw"};

const size_t QF_DATA_SIZE = sizeof(ModelData);

/* ------------------------------------------------------------------ parameters (params.py)
 * TestbedParams' fields, defaults, JSON types and checks (params.RULES) are generated from
 * plant_model/params.py into QuadrotorTestbed_params.h (fmu_support/native_codegen.py), so they
 * are not written here a second time. Here: what that generated code calls (the message helpers
 * and the named checks that params.py has too) and the reading of params_json (from_dict). */

/* params._json_kind: what a JSON value is, for messages */
static const char *json_kind(const qj_value *v) {
    switch (v->kind) {
    case QJ_BOOL: return "a boolean";
    case QJ_NUMBER: return "a number";
    case QJ_STRING: return "a string";
    case QJ_ARRAY: return "an array";
    case QJ_OBJECT: return "an object";
    default: return "null";
    }
}

/* append a problem ("; " between problems, as "; ".join(problems)): fmt with the repr() of n <= 3
 * doubles */
static void tb_problem(char *out, size_t len, const char *fmt, int n, ...) {
    char r[3][40] = {"", "", ""};
    va_list ap;
    va_start(ap, n);
    for (int i = 0; i < n && i < 3; i++) qf_repr_double(va_arg(ap, double), r[i], sizeof r[i]);
    va_end(ap);
    if (out[0]) qf_appendf(out, len, "; ");
    qf_appendf(out, len, fmt, r[0], r[1], r[2]);
}

/* append a problem: fmt with ascii() of a text */
static void tb_problem_text(char *out, size_t len, const char *fmt, const char *text) {
    char a[QF_ROW_REPR_MAX];
    qf_ascii_repr(text, strlen(text), a, sizeof a);
    if (out[0]) qf_appendf(out, len, "; ");
    qf_appendf(out, len, fmt, a);
}

/* params.thrust_slope_denominator: 2 g(v) g'(v) of the soft dead zone */
static double thrust_slope_denominator(double v, double w) {
    if (w <= 0.0) return 2.0 * v * 1.0;
    double t = tanh(v / w);
    return 2.0 * (v - w * t) * (t * t);
}

/* params.inertia_cofactors: c00, c01, c02, c11, c12, c22, det */
static void inertia_cofactors(double Jr, double Jp, double Jy, double Jxy, double Jxz, double Jyz, double c[7]) {
    double a = Jr, b = -Jxy, cc = -Jxz;
    double d = Jp, e = -Jyz, f = Jy;
    c[0] = d * f - e * e;
    c[1] = cc * e - b * f;
    c[2] = b * e - cc * d;
    c[3] = a * f - cc * cc;
    c[4] = b * cc - a * e;
    c[5] = a * d - b * b;
    c[6] = a * c[0] + b * c[1] + cc * c[2];
}

/* params.inertia_minors: second leading minor and determinant of the inertia matrix */
static void inertia_minors(double Jr, double Jp, double Jy, double Jxy, double Jxz, double Jyz, double *m2,
                           double *det) {
    double c[7];
    inertia_cofactors(Jr, Jp, Jy, Jxy, Jxz, Jyz, c);
    *m2 = Jr * Jp - Jxy * Jxy;
    *det = c[6];
}

/* the generated part: tb_params_default, TB_FIELDS, tb_params_check (the checks of __post_init__) */
#define TB_PARAMS_IMPLEMENTATION
#include "QuadrotorTestbed_params.h"

/* one field of from_dict: 1 if v has the field's JSON type (then stored in p, a choice's text in t) */
static int read_field(const tb_field *f, const qj_value *v, tb_params *p, tb_texts *t) {
    char *at = (char *)p + f->offset;
    switch (f->type) {
    case TB_CHOICE:
        if (v->kind != QJ_STRING) return 0;
        snprintf((char *)t + f->text_offset, QF_STRING_MAX, "%s", v->string);
        *(int *)at = -1;  /* the index of the value, -1 for any other */
        for (int i = 0; f->choices[i]; i++)
            if (strcmp(v->string, f->choices[i]) == 0) *(int *)at = i;
        return 1;
    case TB_BOOL:
        if (v->kind != QJ_BOOL) return 0;
        *(int *)at = v->number != 0;
        return 1;
    case TB_PAIR:
        if (!(v->kind == QJ_ARRAY && v->n == 2 && v->items[0].kind == QJ_NUMBER && v->items[1].kind == QJ_NUMBER))
            return 0;
        ((double *)at)[0] = v->items[0].number;
        ((double *)at)[1] = v->items[1].number;
        return 1;
    default:
        if (v->kind != QJ_NUMBER) return 0;
        *(double *)at = v->number;
        return 1;
    }
}

static const tb_field *find_field(const char *name) {
    for (size_t i = 0; i < TB_NFIELDS; i++) if (strcmp(TB_FIELDS[i].name, name) == 0) return &TB_FIELDS[i];
    return NULL;
}

static int cmp_str(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

#define PREFIX "parameters (params_json, noise_std, quantization, turbulence_rms, Vmax): "

/* from_dict's first check: the unknown fields, sorted, each once; -1 with the message in err */
static int unknown_fields(const qj_value *root, char *err, size_t errlen) {
    char **unknown = malloc((root->n + 1) * sizeof *unknown);
    size_t nu = 0;
    if (!unknown) { snprintf(err, errlen, "out of memory"); return -1; }
    for (size_t i = 0; i < root->n; i++) if (!find_field(root->keys[i])) unknown[nu++] = root->keys[i];
    if (nu) {
        qsort(unknown, nu, sizeof *unknown, cmp_str);
        snprintf(err, errlen, PREFIX "unknown " TB_PARAMS_CLASS " fields: ");
        for (size_t i = 0; i < nu; i++) {
            if (i && strcmp(unknown[i], unknown[i - 1]) == 0) continue;
            qf_appendf(err, errlen, "%s%s", i ? ", " : "", unknown[i]);
        }
    }
    free(unknown);
    return nu ? -1 : 0;
}

/* the rest of from_dict: each given field's JSON type, in field order (the last of duplicate keys
 * wins, as in a Python dict); the problems into types */
static void read_fields(const qj_value *root, tb_params *p, tb_texts *t, char *types, size_t len) {
    for (size_t f = 0; f < TB_NFIELDS; f++) {
        const qj_value *v = NULL;
        for (size_t i = 0; i < root->n; i++) if (strcmp(root->keys[i], TB_FIELDS[f].name) == 0) v = &root->items[i];
        if (v && !read_field(&TB_FIELDS[f], v, p, t)) {
            if (types[0]) qf_appendf(types, len, "; ");
            qf_appendf(types, len, TB_FIELDS[f].type_message, json_kind(v));
        }
    }
}

/* params_json parsed (strip(" \t\n\r"), then JSON): 1 with *root, 0 for blank, -1 with the message */
static int parse_params_json(const char *s, qj_value *root, char *err, size_t errlen) {
    const char *nul = memchr(s, '\0', QF_STRING_MAX);
    size_t n = nul ? (size_t)(nul - s) : QF_STRING_MAX - 1;
    while (n && (*s == ' ' || *s == '\t' || *s == '\n' || *s == '\r')) { s++; n--; }
    while (n && (s[n - 1] == ' ' || s[n - 1] == '\t' || s[n - 1] == '\n' || s[n - 1] == '\r')) n--;
    if (n == 0) return 0;
    char *text = malloc(n + 1), jerr[256];
    if (!text) { snprintf(err, errlen, "out of memory"); return -1; }
    memcpy(text, s, n);
    text[n] = '\0';
    int rc = qj_parse(text, root, jerr, sizeof jerr);
    free(text);
    if (rc != 0) { snprintf(err, errlen, "parameter params_json is not valid JSON: %s", jerr); return -1; }
    if (root->kind != QJ_OBJECT) {
        qj_free(root);
        snprintf(err, errlen, "parameter params_json must be a JSON object");
        return -1;
    }
    return 1;
}

/* fmu_sources/QuadrotorTestbed.py initialize() up to TestbedParams.from_dict */
int tb_params_build(const ModelData *m, tb_params *p, char *err, size_t errlen) {
    tb_texts texts;
    qj_value root;
    tb_params_default(p);
    tb_texts_default(&texts);
    p->noise_std_deg = m->noise_std;
    p->quantization_deg = m->quantization;
    p->turbulence_rms = m->turbulence_rms;
    p->Vmax = m->Vmax;
    int parsed = parse_params_json(m->params_json, &root, err, errlen);
    if (parsed < 0) return -1;
    if (parsed) {
        char types[ERRMAX] = "";
        int unknown = unknown_fields(&root, err, errlen);
        if (!unknown) read_fields(&root, p, &texts, types, sizeof types);
        qj_free(&root);
        if (unknown) return -1;
        if (types[0]) { snprintf(err, errlen, PREFIX "invalid " TB_PARAMS_CLASS ": %s", types); return -1; }
    }
    char *probs = malloc(ERRMAX + QF_ROW_REPR_MAX);
    if (!probs) { snprintf(err, errlen, "out of memory"); return -1; }
    tb_params_check(p, &texts, probs, ERRMAX + QF_ROW_REPR_MAX);
    int bad = probs[0] != '\0';
    if (bad) snprintf(err, errlen, PREFIX "invalid " TB_PARAMS_CLASS ": %s", probs);
    free(probs);
    return bad ? -1 : 0;
}

/* ------------------------------------------------------------------ physics (testbed.py) */
/* _softdz: v - w tanh(v/w) */
static double softdz(double v, double w) {
    if (w <= 0.0) return v;
    return v - w * tanh(v / w);
}

/* derive() */
static void derive(const tb_params *p, tb_derived *d) {
    memset(d, 0, sizeof *d);
    if (p->thrust_law == TB_THRUST_LAW_QUADRATIC) {
        d->ct = p->kf_bias / thrust_slope_denominator(p->V_bias, p->v_deadzone);
        d->ctb = p->kf_yaw / thrust_slope_denominator(p->yaw_ref_voltage, p->v_deadzone_yaw);
    } else {
        d->ct = p->kf_bias;
        d->ctb = p->kf_yaw;
    }
    if (p->Jxy == 0.0 && p->Jxz == 0.0 && p->Jyz == 0.0) {
        d->i00 = 1.0 / p->Jr; d->i01 = 0.0; d->i02 = 0.0;
        d->i11 = 1.0 / p->Jp; d->i12 = 0.0; d->i22 = 1.0 / p->Jy;
    } else {  /* adjugate / determinant */
        double c[7];
        inertia_cofactors(p->Jr, p->Jp, p->Jy, p->Jxy, p->Jxz, p->Jyz, c);
        d->i00 = c[0] / c[6]; d->i01 = c[1] / c[6]; d->i02 = c[2] / c[6];
        d->i11 = c[3] / c[6]; d->i12 = c[4] / c[6]; d->i22 = c[5] / c[6];
    }
    d->quadratic = p->thrust_law == TB_THRUST_LAW_QUADRATIC;
    d->rev = p->reverse_ratio;
    d->Jxx = p->Jr; d->Jyy = p->Jp; d->Jzz = p->Jy;
    d->Jxy = -p->Jxy; d->Jxz = -p->Jxz; d->Jyz = -p->Jyz;
    double mg = p->mass * p->g;
    d->mgx = mg * p->cg_x; d->mgy = mg * p->cg_y; d->mgz = mg * p->cg_z;
    const double *st[3] = {p->pitch_stops_deg, p->roll_stops_deg, p->yaw_stops_deg};
    for (int i = 0; i < 3; i++) {
        d->stops[i][0] = (st[i][0] - ENCODER_ZERO_DEG[i]) * DEG;
        d->stops[i][1] = (st[i][1] - ENCODER_ZERO_DEG[i]) * DEG;
    }
    d->inv_tau = p->tau_motor > 0 ? 1.0 / p->tau_motor : 0.0;
    /* axis order: pitch = Y, roll = X, yaw = Z */
    d->minv[0][0] = d->i11; d->minv[0][1] = d->i01; d->minv[0][2] = d->i12;
    d->minv[1][0] = d->i01; d->minv[1][1] = d->i00; d->minv[1][2] = d->i02;
    d->minv[2][0] = d->i12; d->minv[2][1] = d->i02; d->minv[2][2] = d->i22;
}

/* thrust(): F = c w |w| (reverse: rev times that), or c w */
static double thrust(double w, double c, const tb_derived *d) {
    if (!d->quadratic) return c * w;
    double f = c * w * fabs(w);
    return w >= 0.0 ? f : d->rev * f;
}

/* rotor_speed(): F / sqrt(k (|F| + k/4)) */
static double rotor_speed(double F, double c, const tb_derived *d) {
    if (!d->quadratic) return F / c;
    double k = F >= 0.0 ? c : d->rev * c;
    return F / sqrt(k * (fabs(F) + 0.25 * k));
}

/* thrust_command() of motor_speed_command() */
static void thrust_command(const double vm[4], const tb_params *p, const tb_derived *d, double F[4]) {
    double w0 = softdz(vm[0], p->v_deadzone), w1 = softdz(vm[1], p->v_deadzone);
    double w2 = softdz(vm[2], p->v_deadzone), w3 = softdz(vm[3], p->v_deadzone_yaw);
    F[0] = thrust(w0, d->ct, d);
    F[1] = thrust(w1, d->ct, d);
    F[2] = thrust(w2, d->ct, d);
    F[3] = thrust(w3, d->ctb, d);
}

/* The parts of body_rhs() that depend on the thrusts only: computed once per distinct thrust
 * vector of an RK4 substep (k2 and k3 share theirs, k1 reuses the previous k4's); the same
 * operations on the same values as Python's body_rhs, so the same results. */
typedef struct { double tx, ty, tz, hy_rotor, hz_rotor; } thrust_part;

static void thrust_part_of(const double F[4], const tb_params *p, const tb_derived *d, thrust_part *o) {
    double Ff = F[0], Fr = F[1], Fl = F[2], Fb = F[3];
    /* thrust torques (XYZ: X roll, Y pitch, Z yaw) */
    o->tx = p->La * (Fr - Fl);
    o->ty = p->Lc * (Fr + Fl) - p->Lf * Ff + p->spin_b * p->kappa_yaw * Fb;
    o->tz = p->Lb * Fb - p->kappa * (p->spin_f * Ff + p->spin_r * Fr + p->spin_l * Fl);
    o->hy_rotor = o->hz_rotor = 0.0;
    if (p->h_rotor != 0.0) {  /* rotor angular momentum (from the speeds behind the thrusts) */
        double ct = d->ct;
        o->hy_rotor = p->h_rotor * p->spin_b * rotor_speed(Fb, d->ctb, d);
        o->hz_rotor = p->h_rotor * (p->spin_f * rotor_speed(Ff, ct, d) + p->spin_r * rotor_speed(Fr, ct, d)
                                    + p->spin_l * rotor_speed(Fl, ct, d));
    }
}

/* body_rhs(): derivative of [theta, phi, psi, rates] at thrusts F (given as their thrust_part),
 * every axis free (the stops' reactions: constrain()) */
static void body_rhs(const double x[6], const thrust_part *fp, const tb_params *p, const tb_derived *d,
                     double out[6]) {
    double th = x[0], ph = x[1], thd = x[3], phd = x[4], psd = x[5];
    double tx = fp->tx, ty = fp->ty, tz = fp->tz;
    if (d->mgx != 0.0 || d->mgy != 0.0 || d->mgz != 0.0) {
        /* r_cg x m g_body, g_body = g (sin th, -cos th sin ph, -cos th cos ph) */
        double sth = sin(th), cth = cos(th), sph = sin(ph), cph = cos(ph);
        double gx = sth, gy = -cth * sph, gz = -cth * cph;
        tx += d->mgy * gz - d->mgz * gy;
        ty += d->mgz * gx - d->mgx * gz;
        tz += d->mgx * gy - d->mgy * gx;
    }
    double cw = p->coulomb_width;
    if (cw > 0.0) {
        ty -= p->b_pitch * thd + p->tc_pitch * tanh(thd / cw);
        tx -= p->b_roll * phd + p->tc_roll * tanh(phd / cw);
        tz -= p->b_yaw * psd + p->tc_yaw * tanh(psd / cw);
    } else {
        ty -= p->b_pitch * thd;
        tx -= p->b_roll * phd;
        tz -= p->b_yaw * psd;
    }
    /* gyroscopic torques: -Omega x (J Omega + H_rotor) */
    double ox = phd, oy = thd, oz = psd;
    double hx = 0.0, hy = 0.0, hz = 0.0;
    if (p->body_gyro) {
        hx = d->Jxx * ox + d->Jxy * oy + d->Jxz * oz;
        hy = d->Jxy * ox + d->Jyy * oy + d->Jyz * oz;
        hz = d->Jxz * ox + d->Jyz * oy + d->Jzz * oz;
    }
    if (p->h_rotor != 0.0) {
        hy -= fp->hy_rotor;  /* hy -= h_rotor spin_b rotor_speed(Fb) */
        hz += fp->hz_rotor;  /* hz += h_rotor (spin_f w_f + spin_r w_r + spin_l w_l) */
    }
    if (hx != 0.0 || hy != 0.0 || hz != 0.0) {
        tx -= oy * hz - oz * hy;
        ty -= oz * hx - ox * hz;
        tz -= ox * hy - oy * hx;
    }
    double ax = d->i00 * tx + d->i01 * ty + d->i02 * tz;
    double ay = d->i01 * tx + d->i11 * ty + d->i12 * tz;
    double az = d->i02 * tx + d->i12 * ty + d->i22 * tz;
    out[0] = thd; out[1] = phd; out[2] = psd; out[3] = ay; out[4] = ax; out[5] = az;
}

/* _solve(): A x = b for n <= 3 (A positive definite), Gaussian elimination without pivoting */
static void solve_small(int n, double A[3][3], double b[3], double x[3]) {
    for (int k = 0; k < n; k++)
        for (int i = k + 1; i < n; i++) {
            double f = A[i][k] / A[k][k];
            for (int j = k + 1; j < n; j++) A[i][j] = A[i][j] - f * A[k][j];
            b[i] = b[i] - f * b[k];
        }
    for (int i = n - 1; i >= 0; i--) {
        double acc = b[i];
        for (int j = i + 1; j < n; j++) acc = acc - A[i][j] * x[j];
        x[i] = acc / A[i][i];
    }
}

static int any_mode(const int mode[3]) { return mode[0] != 0 || mode[1] != 0 || mode[2] != 0; }

/* constrain(): the stops' reactions lam on the resting axes (mode -1 lower, +1 upper), in place on
 * the body derivative f; Minv_LL lam = -a_L, a_i += sum_L Minv_iL lam_L on the free axes, angle and
 * rate derivatives of a resting axis exactly 0. lam (may be NULL) is 0 on free axes. */
static void constrain(double f[6], const int mode[3], const tb_derived *d, double lam[3]) {
    if (lam) lam[0] = lam[1] = lam[2] = 0.0;
    if (!any_mode(mode)) return;
    int L[3], n = 0;
    for (int i = 0; i < 3; i++) if (mode[i] != 0) L[n++] = i;
    double A[3][3], b[3], sol[3];
    for (int r = 0; r < n; r++) {
        for (int c = 0; c < n; c++) A[r][c] = d->minv[L[r]][L[c]];
        b[r] = -f[3 + L[r]];
    }
    solve_small(n, A, b, sol);
    for (int i = 0; i < 3; i++) {
        if (mode[i] != 0) {
            f[i] = 0.0;
            f[3 + i] = 0.0;
        } else {
            double acc = f[3 + i];
            for (int r = 0; r < n; r++) acc = acc + d->minv[i][L[r]] * sol[r];
            f[3 + i] = acc;
        }
    }
    if (lam) for (int r = 0; r < n; r++) lam[L[r]] = sol[r];
}

/* body_rhs_modes(): body_rhs with the resting axes' reactions. The ONE right-hand side of both
 * interfaces: the CS RK4 stages and Model Exchange's derivatives. */
static void body_rhs_modes(const double x[6], const thrust_part *fp, const int mode[3], const tb_params *p,
                           const tb_derived *d, double out[6], double lam[3]) {
    body_rhs(x, fp, p, d, out);
    constrain(out, mode, d, lam);
}

#define MAX_MODE_ITERATIONS 12
#define BISECTIONS 60
#define MAX_EVENTS_PER_SUBSTEP 16

/* resolve_modes(): a consistent resting set at body state x and thrusts fp; cand[i] -1 / +1 marks a
 * free axis just reset onto its lower / upper stop (it rests if its acceleration points into the stop
 * or is 0); the most pulling resting axis (-mode lam < 0) is released first and is no candidate any
 * more; until nothing changes. */
static void resolve_modes(const double x[6], const thrust_part *fp, int mode[3], const int cand_in[3],
                          const tb_params *p, const tb_derived *d) {
    int cand[3] = {cand_in[0], cand_in[1], cand_in[2]};
    for (int it = 0; it < MAX_MODE_ITERATIONS; it++) {
        double f[6], lam[3];
        body_rhs_modes(x, fp, mode, p, d, f, lam);
        double worst = 0.0;
        int wi = -1;
        for (int i = 0; i < 3; i++)
            if (mode[i] != 0) {
                double z = -(double)mode[i] * lam[i];
                if (z < worst) { worst = z; wi = i; }
            }
        if (wi >= 0) {
            mode[wi] = 0;
            cand[wi] = 0;
            continue;
        }
        int changed = 0;
        for (int i = 0; i < 3; i++)
            if (mode[i] == 0 && cand[i] != 0 && (double)cand[i] * f[3 + i] >= 0.0) {
                mode[i] = cand[i];
                changed = 1;
            }
        if (!changed) break;
    }
}

/* exp(-s/2 / tau_motor): the rotor lag's decay over half a substep of length s */
static double half_decay(double s, const tb_derived *d) {
    return d->inv_tau > 0.0 ? exp(-(0.5 * s) * d->inv_tau) : 0.0;
}

/* _substep(): one RK4 substep of length s from body with rotor deviation dev (thrusts w0 = wcmd + dev,
 * their thrust_part f0), modes held; the body, dev, w and thrust_part at its end. e_half is
 * half_decay(s) (computed once for the uniform substeps). */
static void substep(const double body[6], const double dev[4], const double w0[4], const thrust_part *f0,
                    const double wcmd[4], double s, double e_half, const int mode[3], const tb_params *p,
                    const tb_derived *d, double body1[6], double dev1[4], double w1[4], thrust_part *f1) {
    double it = d->inv_tau, half = 0.5 * s, wm[4], k1[6], k2[6], k3[6], k4[6], tmp[6];
    thrust_part fm;
    if (it > 0.0) {
        for (int i = 0; i < 4; i++) { dev1[i] = dev[i] * e_half; wm[i] = wcmd[i] + dev1[i]; }
        for (int i = 0; i < 4; i++) { dev1[i] = dev1[i] * e_half; w1[i] = wcmd[i] + dev1[i]; }
        thrust_part_of(wm, p, d, &fm);
        thrust_part_of(w1, p, d, f1);
    } else {  /* wm = w1 = w0 */
        for (int i = 0; i < 4; i++) { dev1[i] = dev[i]; w1[i] = w0[i]; }
        fm = *f0;
        *f1 = *f0;
    }
    body_rhs_modes(body, f0, mode, p, d, k1, NULL);
    for (int i = 0; i < 6; i++) tmp[i] = body[i] + half * k1[i];
    body_rhs_modes(tmp, &fm, mode, p, d, k2, NULL);
    for (int i = 0; i < 6; i++) tmp[i] = body[i] + half * k2[i];
    body_rhs_modes(tmp, &fm, mode, p, d, k3, NULL);
    for (int i = 0; i < 6; i++) tmp[i] = body[i] + s * k3[i];
    body_rhs_modes(tmp, f1, mode, p, d, k4, NULL);
    double sixth = s / 6.0;
    for (int i = 0; i < 6; i++) body1[i] = body[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

/* _crossed(): free axes beyond a stop (-1 below the lower, +1 above the upper); 1 if any */
static int crossed(const double body[6], const int mode[3], const tb_derived *d, int cr[3]) {
    int any = 0;
    for (int i = 0; i < 3; i++) {
        cr[i] = 0;
        if (mode[i] == 0) {
            double a = body[i];
            if (a < d->stops[i][0] || a > d->stops[i][1]) {
                cr[i] = a < d->stops[i][0] ? -1 : 1;
                any = 1;
            }
        }
    }
    return any;
}

/* _impact(): inelastic impact of the axes in cr: angle := stop, rate := 0 */
static void impact(double body[6], const int cr[3], const tb_derived *d) {
    for (int i = 0; i < 3; i++)
        if (cr[i] != 0) {
            body[i] = cr[i] < 0 ? d->stops[i][0] : d->stops[i][1];
            body[3 + i] = 0.0;
        }
}

/* _pulling(): whether a resting axis's reaction pulls at body x and thrusts fp (a release is due) */
static int pulling(const double x[6], const thrust_part *fp, const int mode[3], const tb_params *p,
                   const tb_derived *d) {
    if (!any_mode(mode)) return 0;
    double f[6], lam[3];
    body_rhs_modes(x, fp, mode, p, d, f, lam);
    for (int i = 0; i < 3; i++)
        if (mode[i] != 0 && -(double)mode[i] * lam[i] < 0.0) return 1;
    return 0;
}

/* integrate(): n uniform RK4 substeps of the body with the rigid stops, rotor lag from its exact
 * exponential solution; bit-identical to plain RK4 while no axis touches a stop. Releases before
 * each substep; after it, an impact (free axis beyond a stop) or a release (a resting axis's reaction
 * pulls) is located by bisecting the substep length, then the resting set is resolved and the rest of
 * the substep follows. Updates x, mode; returns whether an axis hit or rested on a stop; adds the
 * impacts to *events. */
static int integrate(double x[10], int mode[3], const double wcmd[4], double h, long n, const tb_params *p,
                     const tb_derived *d, long long *events) {
    double body[6], dev[4], w0[4], b1[6], dev1[4], w1[4], bm[6], dm[4], wm[4];
    double it = d->inv_tau;
    int cr[3], cm[3], zero[3] = {0, 0, 0};
    thrust_part f0, f1, fmid;
    for (int i = 0; i < 6; i++) body[i] = x[i];
    for (int i = 0; i < 4; i++) dev[i] = it > 0.0 ? x[6 + i] - wcmd[i] : 0.0;
    for (int i = 0; i < 4; i++) w0[i] = wcmd[i] + dev[i];
    int contact = any_mode(mode);
    double dt = h / (double)n;  /* [h / n] * n */
    double e_dt = half_decay(dt, d);  /* the same in every uniform substep */
    thrust_part_of(w0, p, d, &f0);
    for (long s = 0; s < n; s++) {
        if (any_mode(mode)) resolve_modes(body, &f0, mode, zero, p, d);  /* releases */
        substep(body, dev, w0, &f0, wcmd, dt, e_dt, mode, p, d, b1, dev1, w1, &f1);
        int hit = crossed(b1, mode, d, cr);
        int rel = pulling(b1, &f1, mode, p, d);
        double rem = dt;
        int k = 0;
        while (hit || rel) {  /* locate the event in [0, rem] from (body, dev, w0) */
            contact = 1;
            double hi = rem;
            if (k < MAX_EVENTS_PER_SUBSTEP) {
                double lo = 0.0;
                for (int b = 0; b < BISECTIONS; b++) {
                    double mid = 0.5 * (lo + hi);
                    substep(body, dev, w0, &f0, wcmd, mid, half_decay(mid, d), mode, p, d, bm, dm, wm, &fmid);
                    int hm = crossed(bm, mode, d, cm);
                    if (hm || pulling(bm, &fmid, mode, p, d)) {
                        hi = mid;
                        memcpy(b1, bm, sizeof b1); memcpy(dev1, dm, sizeof dev1); memcpy(w1, wm, sizeof w1);
                        f1 = fmid;
                        memcpy(cr, cm, sizeof cr);
                    } else {
                        lo = mid;
                    }
                }
            }  /* else: too many, handled at the end of the substep, unlocated */
            if (any_mode(cr)) {
                impact(b1, cr, d);
                (*events)++;
            }
            resolve_modes(b1, &f1, mode, cr, p, d);
            k++;
            rem = rem - hi;
            memcpy(body, b1, sizeof body); memcpy(dev, dev1, sizeof dev); memcpy(w0, w1, sizeof w0);
            f0 = f1;
            if (!(rem > 0.0) || k > MAX_EVENTS_PER_SUBSTEP) break;
            substep(body, dev, w0, &f0, wcmd, rem, half_decay(rem, d), mode, p, d, b1, dev1, w1, &f1);
            hit = crossed(b1, mode, d, cr);
            rel = pulling(b1, &f1, mode, p, d);
        }
        memcpy(body, b1, sizeof body); memcpy(dev, dev1, sizeof dev); memcpy(w0, w1, sizeof w0);
        f0 = f1;
        if (any_mode(mode)) contact = 1;
    }
    for (int i = 0; i < 6; i++) x[i] = body[i];
    for (int i = 0; i < 4; i++) x[6 + i] = w0[i];
    return contact;
}

/* motor_voltages(): bias + clip(V + dV, +-Vmax) + turbulence */
static void motor_voltages(const double V[4], const double dV[4], const double turb[4], const tb_params *p,
                           double out[4]) {
    double vm = p->Vmax;
    for (int i = 0; i < 4; i++) {
        double u = V[i] + dV[i];
        u = u > vm ? vm : (u < -vm ? -vm : u);
        double bias = i < 3 ? p->V_bias : 0.0;
        out[i] = bias + u + turb[i];
    }
}

/* TestbedPlant.angles_deg */
static void angles_deg(const ModelData *m, double a[3]) {
    for (int i = 0; i < 3; i++) a[i] = m->x[i] / DEG + ENCODER_ZERO_DEG[i];
}

/* quantization of _measure(): y = q floor((angle + noise) / q + 0.5) of the noisy angles ang (encoder
 * degrees); -1 with a message (time t) if not finite */
static int quantize(const ModelData *m, const double ang[3], double t, double y[3], char *err, size_t errlen) {
    double q = m->p.quantization_deg;
    for (int i = 0; i < 3; i++) {
        double r = q > 0.0 ? ang[i] / q + 0.5 : ang[i];
        if (!isfinite(r)) {
            char ra[40], rq[40];
            qf_repr_double(ang[i], ra, sizeof ra);
            qf_repr_double(q, rq, sizeof rq);
            snprintf(err, errlen, "measured %s = %s (quantization %s deg) is not finite at t = %.6g s",
                     ANGLE_NAMES[i], ra, rq, t);
            return -1;
        }
        y[i] = q > 0.0 ? q * floor(r) : ang[i];
    }
    return 0;
}

/* the sensor noise sample: std e (3 normals of the sensor stream) while noise_std_deg > 0, else 0 */
static void draw_sensor_noise(ModelData *m) {
    double s = m->p.noise_std_deg;
    for (int i = 0; i < 3; i++) m->noise[i] = s > 0.0 ? s * qf_prng_normal(&m->rng_sensor) : 0.0;
}

/* the true angles plus the held noise sample (nothing added while noise_std_deg is 0) */
static void noisy_angles(const ModelData *m, double ang[3]) {
    angles_deg(m, ang);
    if (m->p.noise_std_deg > 0.0)
        for (int i = 0; i < 3; i++) ang[i] = ang[i] + m->noise[i];
}

/* TestbedPlant._measure(): a new noise sample, y = q floor((angle + std e) / q + 0.5); -1 with a message
 * if not finite */
static int measure(ModelData *m, double y[3], char *err, size_t errlen) {
    double ang[3];
    draw_sensor_noise(m);
    noisy_angles(m, ang);
    return quantize(m, ang, m->t, y, err, errlen);
}

/* turbulence_step(): exact Ornstein-Uhlenbeck step over h (4 normals of the turbulence stream) */
static void turbulence_step(ModelData *m, double h) {
    const tb_params *p = &m->p;
    double a = p->turbulence_tau > 0 ? exp(-h / p->turbulence_tau) : 0.0;
    double s = p->turbulence_rms * sqrt(1.0 - a * a);
    for (int i = 0; i < 4; i++) m->turb[i] = a * m->turb[i] + s * qf_prng_normal(&m->rng_turbulence);
}

/* QuadrotorTestbed._publish() */
static void publish(ModelData *m) {
    double a[3];
    m->pitch = m->y_meas[0]; m->roll = m->y_meas[1]; m->yaw = m->y_meas[2];
    angles_deg(m, a);
    m->pitch_true = a[0]; m->roll_true = a[1]; m->yaw_true = a[2];
    m->stop_contact = m->contact ? 1.0 : 0.0;  /* stop_contact(): hit or rested during the last step */
}

/* ------------------------------------------------------------------ the qfmu contract */
void qf_set_start_values(void *data) {
    ModelData *m = data;
    m->Vf = m->Vr = m->Vl = m->Vb = 0.0;
    m->dVf = m->dVr = m->dVl = m->dVb = 0.0;
    m->pitch = m->pitch_true = m->pitch0 = ENCODER_ZERO_DEG[0];
    m->roll = m->roll_true = m->roll0 = ENCODER_ZERO_DEG[1];
    m->yaw = m->yaw_true = m->yaw0 = ENCODER_ZERO_DEG[2];
    m->stop_contact = 0.0;
    m->seed = 0;
    m->noise_std = 0.02;
    m->quantization = 360.0 / 4096.0;
    m->turbulence_rms = 0.3;
    m->Vmax = 24.0;
    m->params_json[0] = '\0';
    m->noise_period = 0.1;
    m->initialized = 0;
}

qf_status qf_initialize(void *data, double start_time, const qf_env *env) {
    ModelData *m = data;
    char err[ERRMAX + QF_ROW_REPR_MAX];
    m->initialized = 0;
    if (tb_params_build(m, &m->p, err, sizeof err) != 0) {
        env->log(env, QF_ERROR, "%s", err);
        return QF_ERROR;
    }
    derive(&m->p, &m->d);
    /* TestbedPlant.reset(initial_deg, t0) */
    double init[3] = {m->pitch0, m->roll0, m->yaw0};
    for (int i = 0; i < 3; i++) {
        /* an initial angle beyond a stop starts on the stop, resting */
        double a = (init[i] - ENCODER_ZERO_DEG[i]) * DEG;
        m->mode[i] = 0;
        if (a < m->d.stops[i][0]) { a = m->d.stops[i][0]; m->mode[i] = -1; }
        else if (a > m->d.stops[i][1]) { a = m->d.stops[i][1]; m->mode[i] = 1; }
        m->x[i] = a;
    }
    for (int i = 3; i < 6; i++) m->x[i] = 0.0;
    double vb[4] = {m->p.V_bias, m->p.V_bias, m->p.V_bias, 0.0};
    thrust_command(vb, &m->p, &m->d, m->x + 6);  /* rotors spinning at the driver bias */
    m->contact = any_mode(m->mode);
    m->events = 0;
    for (int i = 0; i < 4; i++) m->turb[i] = 0.0;
    qf_prng_init(&m->rng_sensor, (int64_t)m->seed, PURPOSE_SENSOR, 0);
    qf_prng_init(&m->rng_turbulence, (int64_t)m->seed, PURPOSE_TURBULENCE, 0);
    m->t = start_time;
    m->t_start = start_time;
    m->grid_k = 0;
    for (int i = 0; i < 10; i++) m->dx[i] = 0.0;
    for (int i = 0; i < 6; i++) m->z[i] = 1.0;
    if (measure(m, m->y_meas, err, sizeof err) != 0) {
        env->log(env, QF_ERROR, "%s", err);
        return QF_ERROR;
    }
    m->initialized = 1;
    publish(m);
    return QF_OK;
}

static void held_inputs(const ModelData *m, double V[4], double dV[4]) {
    V[0] = m->Vf; V[1] = m->Vr; V[2] = m->Vl; V[3] = m->Vb;
    dV[0] = m->dVf; dV[1] = m->dVr; dV[2] = m->dVl; dV[3] = m->dVb;
}

qf_status qf_do_step(void *data, double t, double h, const qf_env *env) {
    ModelData *m = data;
    char err[512], r1[40], r2[40];
    (void)t;
    if (!m->initialized) {
        env->log(env, QF_ERROR, "plant not initialised (initialization failed earlier)");
        return QF_ERROR;
    }
    /* TestbedPlant.step() */
    if (!(h > 0.0 && isfinite(h))) {
        qf_repr_double(h, r1, sizeof r1);
        env->log(env, QF_ERROR, "step size h = %s must be positive and finite", r1);
        return QF_ERROR;
    }
    double V[4], dV[4];
    held_inputs(m, V, dV);
    for (int i = 0; i < 4; i++)
        if (!isfinite(V[i])) {
            qf_repr_double(V[i], r1, sizeof r1);
            env->log(env, QF_ERROR, "input %s = %s is not finite at t = %.6g s", INPUT_NAMES[i], r1, m->t);
            return QF_ERROR;
        }
    for (int i = 0; i < 4; i++)
        if (!isfinite(dV[i])) {
            qf_repr_double(dV[i], r1, sizeof r1);
            env->log(env, QF_ERROR, "input d%s = %s is not finite at t = %.6g s", INPUT_NAMES[i], r1, m->t);
            return QF_ERROR;
        }
    const tb_params *p = &m->p;
    double r = h / p->max_substep - 1e-9;
    if (!(r <= MAX_SUBSTEPS)) {
        qf_repr_double(h, r1, sizeof r1);
        qf_repr_double(p->max_substep, r2, sizeof r2);
        env->log(env, QF_ERROR, "step size h = %s would need more than %d RK4 substeps of max_substep = %s s",
                 r1, MAX_SUBSTEPS, r2);
        return QF_ERROR;
    }
    double vm[4], Fcmd[4], x[10];
    int mode[3] = {m->mode[0], m->mode[1], m->mode[2]};
    long long events = 0;
    motor_voltages(V, dV, m->turb, p, vm);
    thrust_command(vm, p, &m->d, Fcmd);
    long n = (long)ceil(r);
    if (n < 1) n = 1;
    memcpy(x, m->x, sizeof x);
    int contact = integrate(x, mode, Fcmd, h, n, p, &m->d, &events);
    for (int i = 0; i < 10; i++)
        if (!isfinite(x[i])) {
            qf_repr_double(x[i], r1, sizeof r1);
            env->log(env, QF_ERROR, "state %s = %s is not finite at t = %.6g s", STATE_NAMES[i], r1, m->t + h);
            return QF_ERROR;  /* state unchanged, as in Python */
        }
    memcpy(m->x, x, sizeof x);
    memcpy(m->mode, mode, sizeof mode);
    m->contact = contact;
    m->events += events;
    if (p->turbulence_rms > 0.0) turbulence_step(m, h);
    m->t += h;
    if (measure(m, m->y_meas, err, sizeof err) != 0) {
        env->log(env, QF_ERROR, "%s", err);
        return QF_ERROR;
    }
    publish(m);
    return QF_OK;
}

/* ------------------------------------------------------------------ Model Exchange (qfmu.h)
 * States x[0..9] (the CS state: angles, rates, rotor thrusts), derivatives dx from body_rhs_modes (the
 * CS RK4's right-hand side) and the rotor lag dF = (Fcmd - F) / tau_motor (tau_motor = 0: F is no
 * moving state, dF = 0, and the body sees Fcmd, as in CS). Noise: zero-order hold on the grid
 * t_start + k noise_period, advanced only at time events, from the CS streams in the CS order
 * (turbulence over noise_period, then the 3 sensor normals), so the CS plant stepped with
 * h = noise_period draws the same sequence. Stops: state events (indicators z: free axis
 * angle - lower stop and upper stop - angle; resting axis the reaction with the sign that is positive
 * while resting is valid, 1.0 for the other stop). */
const size_t QF_NX = 10;
const size_t QF_NZ = 6;

void qf_me_get_states(const void *data, double *x) {
    const ModelData *m = data;
    for (int i = 0; i < 10; i++) x[i] = m->x[i];
}

void qf_me_set_states(void *data, const double *x) {
    ModelData *m = data;
    for (int i = 0; i < 10; i++) m->x[i] = x[i];
}

void qf_me_nominals(const void *data, double *nominal) {
    (void)data;
    for (int i = 0; i < 10; i++) nominal[i] = 1.0;  /* rad, rad/s, N: all of order 1 */
}

/* the steady thrusts Fcmd of the held inputs and turbulence; F the thrusts the body sees */
static void me_thrusts(const ModelData *m, double Fcmd[4], double F[4]) {
    double V[4], dV[4], vm[4];
    held_inputs(m, V, dV);
    motor_voltages(V, dV, m->turb, &m->p, vm);
    thrust_command(vm, &m->p, &m->d, Fcmd);
    for (int i = 0; i < 4; i++) F[i] = m->d.inv_tau > 0.0 ? m->x[6 + i] : Fcmd[i];
}

qf_status qf_me_eval(void *data, double t, double *dx, double *z, const qf_env *env) {
    ModelData *m = data;
    char err[512], r1[40];
    if (!m->initialized) {
        env->log(env, QF_ERROR, "plant not initialised (initialization failed earlier)");
        return QF_ERROR;
    }
    double Fcmd[4], F[4], f[6], lam[3], it = m->d.inv_tau;
    thrust_part fp;
    me_thrusts(m, Fcmd, F);
    thrust_part_of(F, &m->p, &m->d, &fp);
    body_rhs_modes(m->x, &fp, m->mode, &m->p, &m->d, f, lam);
    for (int i = 0; i < 6; i++) m->dx[i] = f[i];
    for (int i = 0; i < 4; i++) m->dx[6 + i] = it > 0.0 ? (Fcmd[i] - m->x[6 + i]) * it : 0.0;
    for (int i = 0; i < 10; i++)
        if (!isfinite(m->dx[i])) {
            qf_repr_double(m->dx[i], r1, sizeof r1);
            env->log(env, QF_ERROR, "derivative of state %s = %s is not finite at t = %.6g s", STATE_NAMES[i], r1, t);
            return QF_ERROR;
        }
    for (int i = 0; i < 3; i++) {
        double lo = m->d.stops[i][0], hi = m->d.stops[i][1];
        if (m->mode[i] == 0) {
            m->z[2 * i] = m->x[i] - lo;
            m->z[2 * i + 1] = hi - m->x[i];
        } else if (m->mode[i] < 0) {
            m->z[2 * i] = lam[i];
            m->z[2 * i + 1] = 1.0;
        } else {
            m->z[2 * i] = 1.0;
            m->z[2 * i + 1] = -lam[i];
        }
    }
    double ang[3], y[3];
    noisy_angles(m, ang);
    if (quantize(m, ang, t, y, err, sizeof err) != 0) {
        env->log(env, QF_ERROR, "%s", err);
        return QF_ERROR;
    }
    m->pitch = y[0]; m->roll = y[1]; m->yaw = y[2];
    angles_deg(m, ang);
    m->pitch_true = ang[0]; m->roll_true = ang[1]; m->yaw_true = ang[2];
    m->stop_contact = any_mode(m->mode) ? 1.0 : 0.0;  /* ME: 1 while an axis rests on a stop */
    if (dx) for (int i = 0; i < 10; i++) dx[i] = m->dx[i];
    if (z) for (int i = 0; i < 6; i++) z[i] = m->z[i];
    return QF_OK;
}

qf_status qf_me_event(void *data, double t, qf_me_event_info *info, const qf_env *env) {
    ModelData *m = data;
    const tb_params *p = &m->p;
    const tb_derived *d = &m->d;
    info->states_changed = 0;
    info->terminate = 0;
    info->next_time_defined = 0;
    info->next_time = 0.0;
    if (!m->initialized) {
        env->log(env, QF_ERROR, "plant not initialised (initialization failed earlier)");
        return QF_ERROR;
    }
    m->t = t;
    /* (a) time events: the noise grid points reached (within 1e-9 noise_period) */
    double T = m->noise_period;
    double behind = (t - m->t_start) / T - (double)m->grid_k;
    if (behind > 1e7) {  /* the host skipped the announced time events by far: catching up would hang */
        char r1[40], r2[40];
        qf_repr_double(m->t_start + (double)(m->grid_k + 1) * T, r1, sizeof r1);
        qf_repr_double(t, r2, sizeof r2);
        env->log(env, QF_ERROR, "event at t = %s: the time event of the noise grid at t = %s (noise_period) was "
                 "not honoured by the host; more than 1e7 grid points behind", r2, r1);
        return QF_ERROR;
    }
    for (;;) {
        double tn = m->t_start + (double)(m->grid_k + 1) * T;
        if (!(t >= tn - 1e-9 * T)) break;
        m->grid_k++;
        if (p->turbulence_rms > 0.0) turbulence_step(m, T);  /* as CS after a step of h = T */
        draw_sensor_noise(m);
    }
    /* (b) state events: a free axis at or over a stop hits it; a resting axis whose reaction pulls is
     * released (resolve_modes) */
    int cand[3] = {0, 0, 0}, old[3] = {m->mode[0], m->mode[1], m->mode[2]};
    for (int i = 0; i < 3; i++) {
        if (m->mode[i] != 0) {
            /* a resting axis is exactly on its stop at rest: undo the solver's round-off (a released
             * axis then starts exactly at the stop, its indicator exactly 0, not a hair beyond) */
            double stop = m->mode[i] < 0 ? d->stops[i][0] : d->stops[i][1];
            if (m->x[i] != stop || m->x[3 + i] != 0.0) {
                m->x[i] = stop;
                m->x[3 + i] = 0.0;
                info->states_changed = 1;
            }
            continue;
        }
        double a = m->x[i], w = m->x[3 + i];
        if (a < d->stops[i][0] || (a == d->stops[i][0] && w <= 0.0)) cand[i] = -1;
        else if (a > d->stops[i][1] || (a == d->stops[i][1] && w >= 0.0)) cand[i] = 1;
        if (cand[i] != 0) {
            double stop = cand[i] < 0 ? d->stops[i][0] : d->stops[i][1];
            if (a != stop || w != 0.0) {
                m->events++;
                info->states_changed = 1;
            }
        }
    }
    impact(m->x, cand, d);
    double Fcmd[4], F[4];
    me_thrusts(m, Fcmd, F);
    if (!(d->inv_tau > 0.0))  /* no lag: the thrust states follow the command (unused, as in CS) */
        for (int i = 0; i < 4; i++)
            if (m->x[6 + i] != Fcmd[i]) {
                m->x[6 + i] = Fcmd[i];
                info->states_changed = 1;
            }
    if (any_mode(m->mode) || any_mode(cand)) {
        thrust_part fp;
        thrust_part_of(F, p, d, &fp);
        resolve_modes(m->x, &fp, m->mode, cand, p, d);
    }
    for (int i = 0; i < 3; i++) if (m->mode[i] != old[i]) info->states_changed = 1;  /* new right-hand side */
    info->next_time_defined = 1;
    info->next_time = m->t_start + (double)(m->grid_k + 1) * T;
    return qf_me_eval(m, t, NULL, NULL, env);  /* outputs and indicators of the new mode */
}

qf_status qf_me_completed_step(void *data, double t, int *enter_event_mode, const qf_env *env) {
    ModelData *m = data;
    char r1[40];
    *enter_event_mode = 0;
    for (int i = 0; i < 10; i++)
        if (!isfinite(m->x[i])) {
            qf_repr_double(m->x[i], r1, sizeof r1);
            env->log(env, QF_ERROR, "state %s = %s is not finite at t = %.6g s", STATE_NAMES[i], r1, t);
            return QF_ERROR;
        }
    return QF_OK;
}
