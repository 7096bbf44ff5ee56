/* qf_layer.c - the FMI-version-independent part of the native FMU layers (see qf_layer.h).
 *
 * Message texts follow fmu_support/shell.py (the pythonfmu flavour) word for word where
 * the shell has the case, so both flavours tell a user the same thing. */
#include "qf_layer.h"
#include "qf_repr.h"

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Defined by the FMI layer compiled into the same FMU: 2 or 3 (type names in messages). */
extern const int QF_FMI_VERSION;

/* ------------------------------------------------------------------ small helpers */

static char *dup_str(const char *s) {
    if (!s) return NULL;
    size_t n = strlen(s) + 1;
    char *d = (char *)malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

const char *qf_type_name(qf_type t) {
    if (QF_FMI_VERSION == 3) {
        switch (t) {
            case QF_REAL: return "Float64";
            case QF_INTEGER: return "Int32";
            case QF_BOOLEAN: return "Boolean";
            case QF_STRING: return "String";
        }
    }
    switch (t) {
        case QF_REAL: return "Real";
        case QF_INTEGER: return "Integer";
        case QF_BOOLEAN: return "Boolean";
        case QF_STRING: return "String";
    }
    return "?";
}

static const char *causality_name(qf_causality c) {
    switch (c) {
        case QF_PARAMETER: return "parameter";
        case QF_INPUT: return "input";
        case QF_OUTPUT: return "output";
        case QF_LOCAL: return "local";
    }
    return "?";
}

const char *qf_mode_name(int mode) {
    switch (mode) {
        case QFM_INSTANTIATED: return "instantiated";
        case QFM_INIT: return "initialization mode";
        case QFM_STEP: return QF_FMI_VERSION == 3 ? "step mode" : "step complete (initialized)";
        case QFM_TERMINATED: return "terminated";
        case QFM_ERROR: return "error (after a failed call)";
        case QFM_EVENT: return "event mode";
        case QFM_CONT: return "continuous-time mode";
    }
    return "unknown";
}

/* ------------------------------------------------------------------ call checks */

qf_inst *qf_begin(void *c, const char *fn, int modes, int iface) {
    qf_inst *inst = (qf_inst *)c;
    if (!inst) return NULL;
    inst->error_logged = 0;
    if (iface != QF_IFACE_ANY && inst->me != iface) {  /* a call of one interface on an instance of the other */
        qf_log(inst, QF_ERROR, "%s is a %s call; this instance was instantiated for %s", fn,
               iface ? "Model Exchange" : "Co-Simulation", inst->me ? "Model Exchange" : "Co-Simulation");
        return NULL;
    }
    if (!(inst->mode & modes)) {
        qf_log(inst, QF_ERROR, "%s called in the wrong state: the instance is %s", fn, qf_mode_name(inst->mode));
        return NULL;
    }
    return inst;
}

static const char *const CATEGORIES[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                         "logStatusFatal", "logAll"};

qf_status qf_set_debug_logging(qf_inst *inst, const char *fn, int logging_on, size_t n,
                               const char *const categories[]) {
    if (n > 0 && !categories) {
        qf_log(inst, QF_ERROR, "%s: NULL categories pointer with %zu categories", fn, n);
        return QF_ERROR;
    }
    for (size_t i = 0; i < n; i++) {
        int known = 0;
        for (size_t k = 0; k < sizeof CATEGORIES / sizeof *CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], CATEGORIES[k]) == 0) known = 1;
        if (!known) {
            qf_log(inst, QF_ERROR, "%s: unknown log category '%s'", fn, categories[i] ? categories[i] : "(NULL)");
            return QF_ERROR;
        }
    }
    inst->logging_on = logging_on ? 1 : 0;
    return QF_OK;
}

/* ------------------------------------------------------------------ number and string texts */

const char *qf_repr(double x, char *buf) { return qf_repr_double(x, buf, 32); }

const char *qf_bound_str(double x, qf_type type, char *buf) {
    if (isinf(x) || isnan(x)) return strcpy(buf, "None");
    if (type == QF_INTEGER) {
        snprintf(buf, 32, "%.0f", x);
        return buf;
    }
    return qf_repr(x, buf);
}

const char *qf_str_repr(const char *s, char *buf, size_t n) {
    /* Python repr of a str: single quotes, backslash escapes; long strings shortened */
    size_t o = 0, limit = n > 16 ? n - 8 : n;
    if (n < 8) { buf[0] = '\0'; return buf; }
    buf[o++] = '\'';
    size_t i;
    for (i = 0; s[i] && o < limit && i < 200; i++) {
        unsigned char c = (unsigned char)s[i];
        if (c == '\\' || c == '\'') { buf[o++] = '\\'; buf[o++] = (char)c; }
        else if (c == '\n') { buf[o++] = '\\'; buf[o++] = 'n'; }
        else if (c == '\t') { buf[o++] = '\\'; buf[o++] = 't'; }
        else if (c < 0x20) { o += (size_t)snprintf(buf + o, n - o, "\\x%02x", c); }
        else buf[o++] = (char)c;
    }
    if (s[i]) { buf[o++] = '.'; buf[o++] = '.'; buf[o++] = '.'; }
    buf[o++] = '\'';
    buf[o] = '\0';
    return buf;
}

/* ------------------------------------------------------------------ messages */

static const char *category_of(qf_status status) {
    switch (status) {
        case QF_OK: return "logAll";
        case QF_WARNING: return "logStatusWarning";
        case QF_DISCARD: return "logStatusDiscard";
        case QF_ERROR: return "logStatusError";
        case QF_TERMINATE: return "logStatusWarning";
    }
    return "logAll";
}

/* prefix + " " + [context] + text, then emit (warnings and errors always; info if logging on) */
static void emit_text(qf_inst *inst, qf_status status, const char *context, const char *text) {
    if (status == QF_ERROR) inst->error_logged = 1;
    if (!inst->emit) return;
    if (status == QF_OK && !inst->logging_on) return;
    char prefix[600];
    snprintf(prefix, sizeof prefix, "[%s/%s t=%.9g] ", QF_MODEL_IDENTIFIER,
             inst->instance_name ? inst->instance_name : "", inst->time);
    size_t np = strlen(prefix), nc = context ? strlen(context) : 0, nt = strlen(text);
    char *msg = (char *)malloc(np + nc + nt + 1);
    if (!msg) {
        inst->emit(inst, status, category_of(status), text);
        return;
    }
    memcpy(msg, prefix, np);
    if (nc) memcpy(msg + np, context, nc);
    memcpy(msg + np + nc, text, nt + 1);
    inst->emit(inst, status, category_of(status), msg);
    free(msg);
}

static char *vformat(const char *fmt, va_list ap) {
    va_list ap2;
    va_copy(ap2, ap);
    int n = vsnprintf(NULL, 0, fmt, ap2);
    va_end(ap2);
    if (n < 0) return dup_str(fmt);
    char *s = (char *)malloc((size_t)n + 1);
    if (s) vsnprintf(s, (size_t)n + 1, fmt, ap);
    return s;
}

void qf_log(qf_inst *inst, qf_status status, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    char *text = vformat(fmt, ap);
    va_end(ap);
    emit_text(inst, status, NULL, text ? text : fmt);
    free(text);
}

/* env->log given to the model: model errors get the call's context (as the shell's
 * "step from t=... with h=... failed: <message>") */
static void env_log(const qf_env *env, qf_status status, const char *fmt, ...) {
    if (!env || !env->layer || !fmt) return;
    qf_inst *inst = (qf_inst *)env->layer;
    va_list ap;
    va_start(ap, fmt);
    char *text = vformat(fmt, ap);
    va_end(ap);
    char context[128];
    const char *ctx = NULL;
    if (status >= QF_ERROR && inst->context == 1) ctx = "initialization failed: ";
    if (status >= QF_ERROR && inst->context == 2) {
        char a[40], b[40];
        snprintf(context, sizeof context, "step from t=%s with h=%s failed: ", qf_repr(inst->context_t, a),
                 qf_repr(inst->context_h, b));
        ctx = context;
    }
    if (status >= QF_ERROR && inst->context >= 3 && inst->context <= 5) {
        static const char *const what[] = {"evaluation", "event handling", "completed integrator step"};
        char a[40];
        snprintf(context, sizeof context, "%s at t=%s failed: ", what[inst->context - 3],
                 qf_repr(inst->context_t, a));
        ctx = context;
    }
    emit_text(inst, status, ctx, text ? text : fmt);
    free(text);
}

/* ------------------------------------------------------------------ instance */

/* resourceLocation (file URI or plain path) -> local path without trailing '/' */
static char *uri_to_path(const char *uri) {
    if (!uri || !*uri) return NULL;
    const char *p = uri;
    if (strncmp(p, "file:", 5) == 0) {
        p += 5;
        if (strncmp(p, "///", 3) == 0) p += 2;             /* file:///path */
        else if (strncmp(p, "//localhost/", 12) == 0) p += 11; /* file://localhost/path */
        else if (strncmp(p, "//", 2) == 0) return NULL;    /* remote host: not supported */
        /* file:///C:/dir -> C:/dir (Windows drive letter) */
        if (p[0] == '/' && ((p[1] >= 'A' && p[1] <= 'Z') || (p[1] >= 'a' && p[1] <= 'z')) && p[2] == ':') p++;
    } else if (strstr(p, "://")) {
        return NULL;
    }
    size_t n = strlen(p);
    char *out = (char *)malloc(n + 1);
    if (!out) return NULL;
    size_t o = 0;
    for (size_t i = 0; i < n; i++) {
        if (p[i] == '%' && i + 2 < n) {
            char hex[3] = {p[i + 1], p[i + 2], 0};
            char *end;
            long v = strtol(hex, &end, 16);
            if (*end == '\0' && v > 0) {
                out[o++] = (char)v;
                i += 2;
                continue;
            }
        }
        out[o++] = p[i];
    }
    while (o > 1 && out[o - 1] == '/') o--;
    out[o] = '\0';
    return out;
}

/* ModelData lives right after a header that names its instance, so the model's qf_on_set(data, hook)
 * (from qf_set_start_values) finds the instance; the union keeps ModelData max-aligned as calloc's. */
typedef union {
    qf_inst *inst;
    long double ld;
    long long ll;
    void *p;
} data_header;

void qf_on_set(void *data, qf_set_hook hook) {
    if (data) ((data_header *)data - 1)->inst->on_set = hook;
}

qf_inst *qf_inst_new(const char *instance_name, const char *resource_uri, qf_emit_fn emit, void *host,
                     int logging_on) {
    qf_inst *inst = (qf_inst *)calloc(1, sizeof(qf_inst));
    if (!inst) return NULL;
    data_header *block = (data_header *)calloc(1, sizeof(data_header) + QF_DATA_SIZE);
    if (block) {
        block->inst = inst;
        inst->data_block = block;
        inst->data = (unsigned char *)(block + 1);
    }
    inst->instance_name = dup_str(instance_name ? instance_name : "");
    if (!inst->data || !inst->instance_name) {
        qf_inst_free(inst);
        return NULL;
    }
#if QF_MODEL_EXCHANGE
    inst->me_dx = (double *)calloc(QF_NX ? QF_NX : 1, sizeof(double));
    inst->me_x = (double *)calloc(QF_NX ? QF_NX : 1, sizeof(double));
    inst->me_z = (double *)calloc(QF_NZ ? QF_NZ : 1, sizeof(double));
    if (!inst->me_dx || !inst->me_x || !inst->me_z) {
        qf_inst_free(inst);
        return NULL;
    }
#endif
    inst->resource_dir = uri_to_path(resource_uri);
    inst->emit = emit;
    inst->host = host;
    inst->logging_on = logging_on;
    inst->env.instance_name = inst->instance_name;
    inst->env.resource_dir = inst->resource_dir;
    inst->env.log = env_log;
    inst->env.layer = inst;
    qf_inst_reset(inst);
    return inst;
}

void qf_inst_free(qf_inst *inst) {
    if (!inst) return;
    free(inst->data_block);
    free(inst->instance_name);
    free(inst->resource_dir);
    free(inst->string_buf);
    free(inst->me_dx);
    free(inst->me_x);
    free(inst->me_z);
    free(inst);
}

void qf_inst_reset(qf_inst *inst) {
    memset(inst->data, 0, QF_DATA_SIZE);
    inst->on_set = NULL;      /* qf_set_start_values registers it again (qf_on_set) */
    qf_set_start_values(inst->data);
    inst->mode = QFM_INSTANTIATED;
    inst->terminated = 0;
    inst->stop_defined = 0;
    inst->time = inst->start_time = inst->last_successful_time = 0.0;
    inst->stop_time = 0.0;
    inst->env.time = 0.0;
    inst->context = 0;
    inst->dirty = 1;          /* inst->me stays: a reset instance keeps its interface */
    inst->event_pending = 0;
}

/* ------------------------------------------------------------------ variables */

const qf_var *qf_find_var(unsigned int vr) {
    /* QF_VARS is generated sorted by value reference */
    size_t lo = 0, hi = QF_NVARS;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (QF_VARS[mid].vr == vr) return &QF_VARS[mid];
        if (QF_VARS[mid].vr < vr) lo = mid + 1;
        else hi = mid;
    }
    return NULL;
}

#define FIELD(inst, var, T) ((T *)((inst)->data + (var)->offset))

const qf_var *qf_check_settable(qf_inst *inst, unsigned int vr, qf_type expected) {
    const qf_var *v = qf_find_var(vr);
    if (!v && QF_FMI_VERSION == 3 && vr == QF_TIME_VR) {
        qf_log(inst, QF_ERROR, "variable 'time' is the independent variable; it cannot be set");
        return NULL;
    }
    if (!v) {
        qf_log(inst, QF_ERROR, "no variable with valueReference %u", vr);
        return NULL;
    }
    if (v->type != expected) {
        qf_log(inst, QF_ERROR, "variable '%s' (valueReference %u) is %s, not %s", v->name, vr,
               qf_type_name(v->type), qf_type_name(expected));
        return NULL;
    }
    if (v->causality != QF_INPUT && v->causality != QF_PARAMETER) {
        qf_log(inst, QF_ERROR, "variable '%s' is an %s; it cannot be set", v->name, causality_name(v->causality));
        return NULL;
    }
    if (v->causality == QF_PARAMETER && !v->tunable && inst->mode != QFM_INSTANTIATED && inst->mode != QFM_INIT) {
        qf_log(inst, QF_ERROR, "fixed parameter '%s' cannot be set after initialization", v->name);
        return NULL;
    }
    if (v->causality == QF_PARAMETER && inst->mode == QFM_CONT) {
        qf_log(inst, QF_ERROR, "tunable parameter '%s' can be set in event mode only, not in continuous-time mode",
               v->name);
        return NULL;
    }
    return v;
}

/* after a successful set: once initialized (step mode; ME: event or continuous-time mode) the
 * model's optional hook may react (qf_on_set); refused -> old value back. Applied -> the ME
 * evaluation is stale. */
static qf_status after_set(qf_inst *inst, const qf_var *v, const void *old, size_t size) {
    if (inst->on_set && (inst->mode & (QFM_STEP | QFM_EVENT | QFM_CONT))) {
        inst->env.time = inst->time;
        qf_status st = inst->on_set(inst->data, v, &inst->env);
        if (st == QF_ERROR || st == QF_DISCARD || st == QF_TERMINATE) {
            memcpy(inst->data + v->offset, old, size);
            return QF_ERROR;
        }
    }
    inst->dirty = 1;
    return QF_OK;
}

qf_status qf_set_real(qf_inst *inst, unsigned int vr, double value) {
    const qf_var *v = qf_check_settable(inst, vr, QF_REAL);
    if (!v) return QF_ERROR;
    double *f = FIELD(inst, v, double);
    char a[40], b[40], lo[40], hi[40];
    if (!isfinite(value)) {
        qf_log(inst, QF_ERROR, "rejected %s = %s (not finite); keeping %s", v->name, qf_repr(value, a),
               qf_repr(*f, b));
        return QF_ERROR;
    }
    if (value < v->lo || value > v->hi) {
        qf_log(inst, QF_ERROR, "rejected %s = %s [%s] (absurd: outside [%s, %s]); keeping %s", v->name,
               qf_repr(value, a), v->unit ? v->unit : "None", qf_bound_str(v->lo, QF_REAL, lo),
               qf_bound_str(v->hi, QF_REAL, hi), qf_repr(*f, b));
        return QF_ERROR;
    }
    double old = *f;
    *f = value;
    return after_set(inst, v, &old, sizeof old);
}

qf_status qf_set_integer(qf_inst *inst, unsigned int vr, long long value) {
    const qf_var *v = qf_check_settable(inst, vr, QF_INTEGER);
    if (!v) return QF_ERROR;
    char lo[40], hi[40];
    if ((double)value < v->lo || (double)value > v->hi) {
        qf_log(inst, QF_ERROR, "rejected %s = %lld (outside [%s, %s])", v->name, value,
               qf_bound_str(v->lo, QF_INTEGER, lo), qf_bound_str(v->hi, QF_INTEGER, hi));
        return QF_ERROR;
    }
    if (value < -2147483647LL - 1 || value > 2147483647LL) {
        qf_log(inst, QF_ERROR, "rejected %s = %lld (outside the 32-bit Integer range)", v->name, value);
        return QF_ERROR;
    }
    int *f = FIELD(inst, v, int);
    int old = *f;
    *f = (int)value;
    return after_set(inst, v, &old, sizeof old);
}

qf_status qf_set_boolean(qf_inst *inst, unsigned int vr, int value) {
    const qf_var *v = qf_check_settable(inst, vr, QF_BOOLEAN);
    if (!v) return QF_ERROR;
    int *f = FIELD(inst, v, int);
    int old = *f;
    *f = value ? 1 : 0;
    return after_set(inst, v, &old, sizeof old);
}

qf_status qf_set_string(qf_inst *inst, unsigned int vr, const char *value) {
    const qf_var *v = qf_check_settable(inst, vr, QF_STRING);
    if (!v) return QF_ERROR;
    if (!value) {
        qf_log(inst, QF_ERROR, "rejected %s = NULL (a String value must not be a NULL pointer)", v->name);
        return QF_ERROR;
    }
    size_t n = 0;
    while (n < QF_STRING_MAX && value[n]) n++;
    if (n >= QF_STRING_MAX) {
        qf_log(inst, QF_ERROR, "rejected %s: the String is longer than %d bytes; keeping the old value",
               v->name, QF_STRING_MAX - 1);
        return QF_ERROR;
    }
    char *f = FIELD(inst, v, char);
    char *old = (char *)malloc(QF_STRING_MAX);
    if (!old) {
        qf_log(inst, QF_ERROR, "rejected %s: out of memory", v->name);
        return QF_ERROR;
    }
    memcpy(old, f, QF_STRING_MAX);
    memcpy(f, value, n + 1);
    qf_status st = after_set(inst, v, old, QF_STRING_MAX);
    free(old);
    return st;
}

static const qf_var *getter_var(qf_inst *inst, unsigned int vr, qf_type t) {
    const qf_var *v = qf_find_var(vr);
    if (!v || v->type != t) {
        qf_log(inst, QF_ERROR, "fmi%dGet%s failed: valueReference %u is not a %s variable", QF_FMI_VERSION,
               qf_type_name(t), vr, qf_type_name(t));
        return NULL;
    }
    return v;
}

qf_status qf_get_real(qf_inst *inst, unsigned int vr, double *value) {
    if (QF_FMI_VERSION == 3 && vr == QF_TIME_VR) {
        *value = inst->time;
        return QF_OK;
    }
    const qf_var *v = getter_var(inst, vr, QF_REAL);
    *value = v ? *FIELD(inst, v, double) : NAN;
    return v ? QF_OK : QF_ERROR;
}

qf_status qf_get_integer(qf_inst *inst, unsigned int vr, int *value) {
    const qf_var *v = getter_var(inst, vr, QF_INTEGER);
    *value = v ? *FIELD(inst, v, int) : 0;
    return v ? QF_OK : QF_ERROR;
}

qf_status qf_get_boolean(qf_inst *inst, unsigned int vr, int *value) {
    const qf_var *v = getter_var(inst, vr, QF_BOOLEAN);
    *value = v ? (*FIELD(inst, v, int) != 0) : 0;
    return v ? QF_OK : QF_ERROR;
}

qf_status qf_get_string(qf_inst *inst, unsigned int vr, const char **value) {
    const qf_var *v = getter_var(inst, vr, QF_STRING);
    if (v) FIELD(inst, v, char)[QF_STRING_MAX - 1] = '\0';
    *value = v ? FIELD(inst, v, char) : "";
    return v ? QF_OK : QF_ERROR;
}

/* every Real output finite, or an error naming the first that is not */
static qf_status check_outputs(qf_inst *inst, const char *what) {
    for (size_t i = 0; i < QF_NVARS; i++) {
        const qf_var *v = &QF_VARS[i];
        if (v->type == QF_REAL && v->causality == QF_OUTPUT && !isfinite(*FIELD(inst, v, double))) {
            char a[40];
            qf_log(inst, QF_ERROR, "%s: output %s = %s is not finite (a model fault); the instance stops here",
                   what, v->name, qf_repr(*FIELD(inst, v, double), a));
            return QF_ERROR;
        }
    }
    return QF_OK;
}

qf_status qf_call_initialize(qf_inst *inst) {
    inst->env.time = inst->time;
    inst->context = 1;
    qf_status st = qf_initialize(inst->data, inst->start_time, &inst->env);
    inst->context = 0;
    if (st == QF_OK || st == QF_WARNING) {
        if (check_outputs(inst, "initialization failed") != QF_OK) return QF_ERROR;
    }
    return st;
}

qf_status qf_call_do_step(qf_inst *inst, double t, double h) {
    inst->env.time = inst->time;
    inst->context = 2;
    inst->context_t = t;
    inst->context_h = h;
    qf_status st = qf_do_step(inst->data, t, h, &inst->env);
    inst->context = 0;
    if (st == QF_OK || st == QF_WARNING) {
        for (size_t i = 0; i < QF_NVARS; i++) {
            const qf_var *v = &QF_VARS[i];
            if (v->type == QF_REAL && v->causality == QF_OUTPUT && !isfinite(*FIELD(inst, v, double))) {
                char context[128], a[40], b[40];
                snprintf(context, sizeof context, "step from t=%s with h=%s failed", qf_repr(t, a), qf_repr(h, b));
                return check_outputs(inst, context);
            }
        }
    }
    return st;
}

/* ------------------------------------------------------------------ FMU state
 *
 * One snapshot type and one serialized form for both FMI versions; the qf_state_* functions at
 * the end of this section are the whole bodies of the FMI calls (fmi2GetFMUstate /
 * fmi3GetFMUState ...), so the two layers differ only in the name of the call. */

/* Snapshot of an instance (FMU state): layer fields + a copy of ModelData. */
typedef struct {
    uint64_t magic;              /* STATE_MAGIC while valid */
    int mode, terminated, stop_defined;
    int event_pending;           /* Model Exchange (0 otherwise) */
    double time, start_time, stop_time, last_successful_time;
    unsigned char data[];        /* QF_DATA_SIZE bytes */
} snapshot;

#define STATE_MAGIC 0x5146535441544531ULL  /* "QFSTATE1" */

/* the FMI name of the state handle in messages: FMI 2.0 "FMUstate", FMI 3.0 "FMUState" */
#define HANDLE_NAME (QF_FMI_VERSION == 3 ? "FMUState" : "FMUstate")

static snapshot *snapshot_take(qf_inst *inst, snapshot *reuse) {
    snapshot *s = reuse;
    if (!s) s = (snapshot *)malloc(sizeof(snapshot) + QF_DATA_SIZE);
    if (!s) return NULL;
    s->magic = STATE_MAGIC;
    s->mode = inst->mode;
    s->terminated = inst->terminated;
    s->stop_defined = inst->stop_defined;
    s->event_pending = inst->event_pending;
    s->time = inst->time;
    s->start_time = inst->start_time;
    s->stop_time = inst->stop_time;
    s->last_successful_time = inst->last_successful_time;
    memcpy(s->data, inst->data, QF_DATA_SIZE);
    return s;
}

static int snapshot_valid(const void *s) { return s && ((const snapshot *)s)->magic == STATE_MAGIC; }

/* A valid state taken from an instance of the other interface (Model Exchange vs Co-Simulation:
 * its mode is one the instance cannot be in): logs why and returns 0. */
static int snapshot_fits(qf_inst *inst, const snapshot *s, const char *fn) {
    if ((s->mode & (QFM_EVENT | QFM_CONT)) && !inst->me) {
        qf_log(inst, QF_ERROR, "%s: the FMU state was taken from a Model Exchange instance (%s); this instance "
               "is Co-Simulation", fn, qf_mode_name(s->mode));
        return 0;
    }
    if (s->mode == QFM_STEP && inst->me) {
        qf_log(inst, QF_ERROR, "%s: the FMU state was taken from a Co-Simulation instance (%s); this instance "
               "is Model Exchange", fn, qf_mode_name(s->mode));
        return 0;
    }
    return 1;
}

/* restore (also marks the ME evaluation stale) */
static void snapshot_restore(qf_inst *inst, const snapshot *s) {
    inst->mode = s->mode;
    inst->terminated = s->terminated;
    inst->stop_defined = s->stop_defined;
    inst->event_pending = s->event_pending;
    inst->dirty = 1;
    inst->time = s->time;
    inst->start_time = s->start_time;
    inst->stop_time = s->stop_time;
    inst->last_successful_time = s->last_successful_time;
    inst->env.time = s->time;
    memcpy(inst->data, s->data, QF_DATA_SIZE);
}

/* Serialized form (host byte order; a state is read back on the platform that wrote it):
 *   0  char[8]  magic "QFMUSER\0"
 *   8  uint32   format version (1)
 *  12  uint32   sizeof(ModelData)
 *  16  uint64   payload length in bytes
 *  24  uint64   FNV-1a 64 of QF_MODEL_IDENTIFIER "\n" QF_TOKEN (which model)
 *  32  payload: int32 mode, terminated, stop_defined, event_pending (Model Exchange; 0 in
 *      Co-Simulation, and in states written before Model Exchange existed); float64 time, start_time,
 *      stop_time, last_successful_time; then ModelData
 *  32+payload  uint64 FNV-1a 64 of every byte before it */
#define SER_MAGIC "QFMUSER"
#define SER_VERSION 1u
#define SER_HEADER 32u
#define SER_LAYER 48u

static uint64_t fnv1a(uint64_t h, const void *p, size_t n) {
    const unsigned char *b = (const unsigned char *)p;
    for (size_t i = 0; i < n; i++) {
        h ^= b[i];
        h *= 0x100000001b3ULL;
    }
    return h;
}
#define FNV_OFFSET 0xcbf29ce484222325ULL

static uint64_t model_hash(void) {
    uint64_t h = fnv1a(FNV_OFFSET, QF_MODEL_IDENTIFIER, strlen(QF_MODEL_IDENTIFIER));
    h = fnv1a(h, "\n", 1);
    return fnv1a(h, QF_TOKEN, strlen(QF_TOKEN));
}

static size_t serialized_size(void) { return SER_HEADER + SER_LAYER + QF_DATA_SIZE + 8; }

static void serialize(const snapshot *s, unsigned char *out) {
    memset(out, 0, serialized_size());
    memcpy(out, SER_MAGIC, 8);
    uint32_t u32 = SER_VERSION;
    memcpy(out + 8, &u32, 4);
    u32 = (uint32_t)QF_DATA_SIZE;
    memcpy(out + 12, &u32, 4);
    uint64_t u64 = SER_LAYER + QF_DATA_SIZE;
    memcpy(out + 16, &u64, 8);
    u64 = model_hash();
    memcpy(out + 24, &u64, 8);
    unsigned char *p = out + SER_HEADER;
    int32_t ints[4] = {s->mode, s->terminated, s->stop_defined, s->event_pending};
    memcpy(p, ints, 16);
    double d[4] = {s->time, s->start_time, s->stop_time, s->last_successful_time};
    memcpy(p + 16, d, 32);
    memcpy(p + SER_LAYER, s->data, QF_DATA_SIZE);
    u64 = fnv1a(FNV_OFFSET, out, SER_HEADER + SER_LAYER + QF_DATA_SIZE);
    memcpy(out + SER_HEADER + SER_LAYER + QF_DATA_SIZE, &u64, 8);
}

/* every part of the header, the length and the checksum of serialized bytes; 0 or -1 (logged) */
static int check_serialized(qf_inst *inst, const char *fn, const unsigned char *bytes, size_t size) {
    if (!bytes) {
        qf_log(inst, QF_ERROR, "%s: the serialized state is a NULL pointer", fn);
        return -1;
    }
    if (size < SER_HEADER || memcmp(bytes, SER_MAGIC, 8) != 0) {
        qf_log(inst, QF_ERROR, "%s: %zu bytes that are not a serialized FMU state of this project "
               "(no header)", fn, size);
        return -1;
    }
    uint32_t version, data_size;
    uint64_t payload, hash, sum;
    memcpy(&version, bytes + 8, 4);
    memcpy(&data_size, bytes + 12, 4);
    memcpy(&payload, bytes + 16, 8);
    memcpy(&hash, bytes + 24, 8);
    if (version != SER_VERSION) {
        qf_log(inst, QF_ERROR, "%s: serialized state format version %u; this FMU reads version %u", fn,
               version, SER_VERSION);
        return -1;
    }
    if (hash != model_hash()) {
        qf_log(inst, QF_ERROR, "%s: the serialized state belongs to another model or build "
               "(model hash differs from %s's)", fn, QF_MODEL_IDENTIFIER);
        return -1;
    }
    if (data_size != QF_DATA_SIZE || payload != SER_LAYER + QF_DATA_SIZE) {
        qf_log(inst, QF_ERROR, "%s: serialized state has a payload of %llu bytes, expected %llu", fn,
               (unsigned long long)payload, (unsigned long long)(SER_LAYER + QF_DATA_SIZE));
        return -1;
    }
    if (size != serialized_size()) {
        qf_log(inst, QF_ERROR, "%s: serialized state is %zu bytes, expected %zu (truncated or padded)", fn,
               size, serialized_size());
        return -1;
    }
    memcpy(&sum, bytes + SER_HEADER + payload, 8);
    if (sum != fnv1a(FNV_OFFSET, bytes, SER_HEADER + (size_t)payload)) {
        qf_log(inst, QF_ERROR, "%s: serialized state checksum mismatch (corrupted bytes)", fn);
        return -1;
    }
    return 0;
}

/* Checked bytes into *dest (allocated when NULL); NULL (logged) when they are refused. */
static snapshot *deserialize(qf_inst *inst, const char *fn, const unsigned char *bytes, size_t size,
                             snapshot *dest) {
    if (check_serialized(inst, fn, bytes, size) != 0) return NULL;
    int32_t ints[4];
    double d[4];
    memcpy(ints, bytes + SER_HEADER, 16);
    memcpy(d, bytes + SER_HEADER + 16, 32);
    int m = ints[0];
    if (m != QFM_INSTANTIATED && m != QFM_INIT && m != QFM_STEP && m != QFM_TERMINATED && m != QFM_ERROR &&
        m != QFM_EVENT && m != QFM_CONT) {
        qf_log(inst, QF_ERROR, "%s: serialized state has an invalid mode %d", fn, m);
        return NULL;
    }
    snapshot *s = dest ? dest : (snapshot *)malloc(sizeof(snapshot) + QF_DATA_SIZE);
    if (!s) {
        qf_log(inst, QF_ERROR, "%s: out of memory", fn);
        return NULL;
    }
    s->magic = STATE_MAGIC;
    s->mode = m;
    s->terminated = ints[1] != 0;
    s->stop_defined = ints[2] != 0;
    s->event_pending = ints[3] != 0;
    s->time = d[0];
    s->start_time = d[1];
    s->stop_time = d[2];
    s->last_successful_time = d[3];
    memcpy(s->data, bytes + SER_HEADER + SER_LAYER, QF_DATA_SIZE);
    for (size_t i = 0; i < QF_NVARS; i++)  /* Strings stay NUL-terminated whatever the bytes */
        if (QF_VARS[i].type == QF_STRING) s->data[QF_VARS[i].offset + QF_STRING_MAX - 1] = '\0';
    return s;
}

/* ---- the FMI calls (fn: the call's name, for messages) */

qf_status qf_state_get(qf_inst *inst, const char *fn, void **state) {
    if (!state) {
        qf_log(inst, QF_ERROR, "%s: NULL %s pointer", fn, HANDLE_NAME);
        return QF_ERROR;
    }
    snapshot *s = snapshot_take(inst, snapshot_valid(*state) ? (snapshot *)*state : NULL);
    if (!s) {
        qf_log(inst, QF_ERROR, "%s: out of memory", fn);
        return QF_ERROR;
    }
    *state = s;
    return QF_OK;
}

qf_status qf_state_set(qf_inst *inst, const char *fn, void *state) {
    if (!snapshot_valid(state)) {
        qf_log(inst, QF_ERROR, "%s: %s is not an FMU state of this FMU (NULL, freed or foreign)", fn,
               state ? "the pointer" : "NULL");
        return QF_ERROR;
    }
    if (!snapshot_fits(inst, (const snapshot *)state, fn)) return QF_ERROR;
    snapshot_restore(inst, (const snapshot *)state);
    return QF_OK;
}

qf_status qf_state_free(qf_inst *inst, const char *fn, void **state) {
    if (!state) {
        qf_log(inst, QF_ERROR, "%s: NULL %s pointer", fn, HANDLE_NAME);
        return QF_ERROR;
    }
    if (!*state) return QF_OK;
    if (!snapshot_valid(*state)) {
        qf_log(inst, QF_ERROR, "%s: not an FMU state of this FMU (freed twice or foreign)", fn);
        return QF_ERROR;
    }
    ((snapshot *)*state)->magic = 0;
    free(*state);
    *state = NULL;
    return QF_OK;
}

qf_status qf_state_size(qf_inst *inst, const char *fn, void *state, size_t *size) {
    if (!size || !snapshot_valid(state)) {
        qf_log(inst, QF_ERROR, "%s: %s", fn, !size ? "NULL size pointer"
               : "not an FMU state of this FMU (NULL, freed or foreign)");
        return QF_ERROR;
    }
    *size = serialized_size();
    return QF_OK;
}

qf_status qf_state_serialize(qf_inst *inst, const char *fn, void *state, void *out, size_t size) {
    if (!snapshot_valid(state)) {
        qf_log(inst, QF_ERROR, "%s: not an FMU state of this FMU (NULL, freed or foreign)", fn);
        return QF_ERROR;
    }
    if (!out || size < serialized_size()) {
        qf_log(inst, QF_ERROR, "%s: buffer of %zu bytes%s, %zu needed", fn, size, out ? "" : " (NULL)",
               serialized_size());
        return QF_ERROR;
    }
    serialize((const snapshot *)state, (unsigned char *)out);
    return QF_OK;
}

qf_status qf_state_deserialize(qf_inst *inst, const char *fn, const void *bytes, size_t size, void **state) {
    if (!state) {
        qf_log(inst, QF_ERROR, "%s: NULL %s pointer", fn, HANDLE_NAME);
        return QF_ERROR;
    }
    snapshot *reuse = snapshot_valid(*state) ? (snapshot *)*state : NULL;
    snapshot *s = deserialize(inst, fn, (const unsigned char *)bytes, size, reuse);
    if (!s) return QF_ERROR;
    *state = s;
    return QF_OK;
}

/* ------------------------------------------------------------------ Model Exchange */

#if QF_MODEL_EXCHANGE

/* "h = 1.0, v = -4.4" of the states in x (at most ~500 characters, then "...") */
static const char *states_str(const double *x, char *buf, size_t n) {
    size_t o = 0;
    buf[0] = '\0';
    for (size_t i = 0; i < QF_NX && o + 80 < n; i++) {
        char a[40];
        o += (size_t)snprintf(buf + o, n - o, "%s%s = %s", i ? ", " : "", QF_ME_STATE_NAMES[i], qf_repr(x[i], a));
    }
    if (o + 80 >= n) snprintf(buf + o, n - o, ", ...");
    return buf;
}

/* qf_me_eval at the current time into me_dx / me_z, checked */
static qf_status me_eval(qf_inst *inst) {
    char a[40], b[40], sx[600];
    inst->env.time = inst->time;
    inst->context = 3;
    inst->context_t = inst->time;
    int logged_before = inst->error_logged;
    inst->error_logged = 0;
    qf_status st = qf_me_eval(inst->data, inst->time, inst->me_dx, inst->me_z, &inst->env);
    inst->context = 0;
    int model_logged = inst->error_logged;
    inst->error_logged |= logged_before;
    if (st == QF_ERROR || st == QF_DISCARD || st == QF_TERMINATE) {
        if (!model_logged) {
            qf_me_get_states(inst->data, inst->me_x);
            qf_log(inst, QF_ERROR, "evaluation at t=%s failed (the model gave status %d) at %s",
                   qf_repr(inst->time, a), (int)st, states_str(inst->me_x, sx, sizeof sx));
        }
        return QF_ERROR;
    }
    for (size_t i = 0; i < QF_NX; i++) {
        if (!isfinite(inst->me_dx[i])) {
            qf_me_get_states(inst->data, inst->me_x);
            qf_log(inst, QF_ERROR, "evaluation at t=%s failed: %s = %s is not finite (a model fault) at %s",
                   qf_repr(inst->time, a), QF_ME_DERIVATIVE_NAMES[i], qf_repr(inst->me_dx[i], b),
                   states_str(inst->me_x, sx, sizeof sx));
            return QF_ERROR;
        }
    }
    for (size_t i = 0; i < QF_NZ; i++) {
        if (!isfinite(inst->me_z[i])) {
            qf_me_get_states(inst->data, inst->me_x);
            qf_log(inst, QF_ERROR, "evaluation at t=%s failed: event indicator %s = %s is not finite "
                   "(a model fault) at %s", qf_repr(inst->time, a), QF_ME_INDICATOR_NAMES[i],
                   qf_repr(inst->me_z[i], b), states_str(inst->me_x, sx, sizeof sx));
            return QF_ERROR;
        }
    }
    for (size_t i = 0; i < QF_NVARS; i++) {
        const qf_var *v = &QF_VARS[i];
        if (v->type == QF_REAL && v->causality == QF_OUTPUT && !isfinite(*FIELD(inst, v, double))) {
            qf_me_get_states(inst->data, inst->me_x);
            qf_log(inst, QF_ERROR, "evaluation at t=%s failed: output %s = %s is not finite (a model fault) at %s",
                   qf_repr(inst->time, a), v->name, qf_repr(*FIELD(inst, v, double), b),
                   states_str(inst->me_x, sx, sizeof sx));
            return QF_ERROR;
        }
    }
    inst->dirty = 0;
    return st;
}

qf_status qf_layer_refresh(qf_inst *inst) {
    if (!inst->me || !inst->dirty || !(inst->mode & (QFM_EVENT | QFM_CONT))) return QF_OK;
    qf_status st = me_eval(inst);
    return st == QF_ERROR ? QF_ERROR : QF_OK;
}

qf_status qf_layer_check_me_model(qf_inst *inst, const char *fn) {
    if (QF_NX != QF_ME_NX_DECLARED || QF_NZ != QF_ME_NZ_DECLARED || QF_NX == 0) {
        qf_log(inst, QF_ERROR, "%s: the model has QF_NX = %zu continuous states and QF_NZ = %zu event indicators, "
               "the modelDescription declares %zu and %zu (a build fault: the binary and its declaration differ)",
               fn, QF_NX, QF_NZ, QF_ME_NX_DECLARED, QF_ME_NZ_DECLARED);
        return QF_ERROR;
    }
    return QF_OK;
}

/* every state finite, or an error naming the first that is not */
static qf_status check_states(qf_inst *inst, const char *fn, const char *what) {
    qf_me_get_states(inst->data, inst->me_x);
    for (size_t i = 0; i < QF_NX; i++) {
        if (!isfinite(inst->me_x[i])) {
            char a[40], b[40];
            qf_log(inst, QF_ERROR, "%s: %s state %s = %s at t=%s is not finite (a model fault); the instance "
                   "stops here", fn, what, QF_ME_STATE_NAMES[i], qf_repr(inst->me_x[i], a), qf_repr(inst->time, b));
            return QF_ERROR;
        }
    }
    return QF_OK;
}

qf_status qf_layer_enter_initial_event_mode(qf_inst *inst, const char *fn) {
    if (check_states(inst, fn, "the initial") != QF_OK) {
        inst->mode = QFM_ERROR;
        return QF_ERROR;
    }
    inst->mode = QFM_EVENT;
    inst->event_pending = 1;
    inst->dirty = 1;
    return QF_OK;
}

void qf_layer_enter_event_mode(qf_inst *inst) {
    inst->mode = QFM_EVENT;
    inst->event_pending = 1;
    inst->dirty = 1;
}

int qf_layer_bad_array(qf_inst *inst, const char *fn, const void *p, size_t n, size_t want, const char *what) {
    if (n != want) {
        qf_log(inst, QF_ERROR, "%s: %zu %s given, the model has %zu", fn, n, what, want);
        return 1;
    }
    if (n > 0 && !p) {
        qf_log(inst, QF_ERROR, "%s: NULL pointer for %zu %s", fn, n, what);
        return 1;
    }
    return 0;
}

qf_status qf_layer_set_time(qf_inst *inst, const char *fn, double t) {
    char a[40], b[40];
    if (!isfinite(t)) {
        qf_log(inst, QF_ERROR, "%s: rejected time %s (not finite); the time stays %s", fn, qf_repr(t, a),
               qf_repr(inst->time, b));
        return QF_ERROR;
    }
    if (t < inst->start_time) {
        char c[40];
        qf_log(inst, QF_ERROR, "%s: rejected time %s (before the start time %s); the time stays %s", fn,
               qf_repr(t, a), qf_repr(inst->start_time, b), qf_repr(inst->time, c));
        return QF_ERROR;
    }
    if (t != inst->time) inst->dirty = 1;
    inst->time = t;
    inst->env.time = t;
    return QF_OK;
}

qf_status qf_layer_set_states(qf_inst *inst, const char *fn, const double *x, size_t n) {
    if (qf_layer_bad_array(inst, fn, x, n, QF_NX, "continuous states")) return QF_ERROR;
    for (size_t i = 0; i < QF_NX; i++) {
        if (!isfinite(x[i])) {
            char a[40];
            qf_log(inst, QF_ERROR, "%s: rejected state %s = %s (not finite); the states are not changed", fn,
                   QF_ME_STATE_NAMES[i], qf_repr(x[i], a));
            return QF_ERROR;
        }
    }
    qf_me_set_states(inst->data, x);
    inst->dirty = 1;
    return QF_OK;
}

qf_status qf_layer_get_derivatives(qf_inst *inst, const char *fn, double *dx, size_t n) {
    if (qf_layer_bad_array(inst, fn, dx, n, QF_NX, "derivatives")) return QF_ERROR;
    if (qf_layer_refresh(inst) != QF_OK) return QF_ERROR;
    memcpy(dx, inst->me_dx, QF_NX * sizeof(double));
    return QF_OK;
}

qf_status qf_layer_get_indicators(qf_inst *inst, const char *fn, double *z, size_t n) {
    if (qf_layer_bad_array(inst, fn, z, n, QF_NZ, "event indicators")) return QF_ERROR;
    if (qf_layer_refresh(inst) != QF_OK) return QF_ERROR;
    if (QF_NZ) memcpy(z, inst->me_z, QF_NZ * sizeof(double));
    return QF_OK;
}

qf_status qf_layer_get_states(qf_inst *inst, const char *fn, double *x, size_t n) {
    if (qf_layer_bad_array(inst, fn, x, n, QF_NX, "continuous states")) return QF_ERROR;
    qf_me_get_states(inst->data, x);
    return QF_OK;
}

qf_status qf_layer_get_nominals(qf_inst *inst, const char *fn, double *nominal, size_t n) {
    if (qf_layer_bad_array(inst, fn, nominal, n, QF_NX, "nominals")) return QF_ERROR;
    qf_me_nominals(inst->data, nominal);
    for (size_t i = 0; i < QF_NX; i++) {
        if (!isfinite(nominal[i]) || !(nominal[i] > 0.0)) {
            char a[40];
            qf_log(inst, QF_ERROR, "%s: the model gave the nominal %s for state %s (must be positive and finite; "
                   "a model fault)", fn, qf_repr(nominal[i], a), QF_ME_STATE_NAMES[i]);
            return QF_ERROR;
        }
    }
    return QF_OK;
}

qf_status qf_layer_event_update(qf_inst *inst, const char *fn, qf_me_event_info *info) {
    char a[40], b[40];
    memset(info, 0, sizeof *info);
    inst->env.time = inst->time;
    inst->context = 4;
    inst->context_t = inst->time;
    qf_status st = qf_me_event(inst->data, inst->time, info, &inst->env);
    inst->context = 0;
    inst->event_pending = 0;
    inst->dirty = 1;
    if (st == QF_ERROR || st == QF_DISCARD) {
        if (!inst->error_logged)
            qf_log(inst, QF_ERROR, "%s: event handling at t=%s failed (the model gave status %d)", fn,
                   qf_repr(inst->time, a), (int)st);
        inst->mode = QFM_ERROR;
        return QF_ERROR;
    }
    if (check_states(inst, fn, "after the event, the") != QF_OK) {
        inst->mode = QFM_ERROR;
        return QF_ERROR;
    }
    if (st == QF_TERMINATE) info->terminate = 1;
    info->states_changed = info->states_changed != 0;
    info->next_time_defined = info->next_time_defined != 0;
    if (info->terminate) {
        info->next_time_defined = 0;
        inst->terminated = 1;
        inst->last_successful_time = inst->time;
        return QF_TERMINATE;
    }
    if (info->next_time_defined && !(isfinite(info->next_time) && info->next_time > inst->time)) {
        qf_log(inst, QF_ERROR, "%s: the model asks for a time event at t=%s, not after the current time %s "
               "(a model fault)", fn, qf_repr(info->next_time, a), qf_repr(inst->time, b));
        inst->mode = QFM_ERROR;
        return QF_ERROR;
    }
    inst->last_successful_time = inst->time;
    return st == QF_WARNING ? QF_WARNING : QF_OK;
}

qf_status qf_layer_completed_step(qf_inst *inst, const char *fn, int *enter_event_mode, int *terminate) {
    char a[40];
    *enter_event_mode = 0;
    *terminate = 0;
    if (qf_layer_refresh(inst) != QF_OK) return QF_ERROR;
    int enter = 0;
    inst->env.time = inst->time;
    inst->context = 5;
    inst->context_t = inst->time;
    qf_status st = qf_me_completed_step(inst->data, inst->time, &enter, &inst->env);
    inst->context = 0;
    if (st == QF_ERROR || st == QF_DISCARD) {
        if (!inst->error_logged)
            qf_log(inst, QF_ERROR, "%s: the completed integrator step at t=%s failed (the model gave status %d)", fn,
                   qf_repr(inst->time, a), (int)st);
        inst->mode = QFM_ERROR;
        return QF_ERROR;
    }
    if (st == QF_TERMINATE) {
        *terminate = 1;
        inst->terminated = 1;
        inst->last_successful_time = inst->time;
        return QF_TERMINATE;
    }
    *enter_event_mode = enter != 0;
    inst->last_successful_time = inst->time;
    return st == QF_WARNING ? QF_WARNING : QF_OK;
}

#else

qf_status qf_layer_refresh(qf_inst *inst) {
    (void)inst;
    return QF_OK;
}

#endif
