/* qf_layer.h - what the FMI 2.0 layer (native/fmi2/fmi2_layer.c) and the FMI 3.0 layer
 * (native/fmi3/fmi3_layer.c) share: the instance bookkeeping, the variable lookup, the
 * checks of set values (same message texts as fmu_support/shell.py), message formatting
 * with the "[<modelIdentifier>/<instance> t=<time>]" prefix, FMU state snapshots and their
 * serialized form. Knows nothing of FMI types: each layer gives an `emit` function that
 * forwards a finished message to its host's logger.
 *
 * Not part of the model contract (qfmu.h): models never include this file. */
#ifndef QF_LAYER_H
#define QF_LAYER_H

#include <stddef.h>

#include "qf_config.h"  /* generated per FMU by fmu_support/native_build.py: QF_MODEL_EXCHANGE */
#include "qfmu.h"

#ifndef QF_MODEL_EXCHANGE
#define QF_MODEL_EXCHANGE 0
#endif

/* Life-cycle states (the FMI 2.0 names; FMI 3.0 maps onto the same set). */
typedef enum {
    QFM_INSTANTIATED = 1,
    QFM_INIT = 2,        /* initialization mode */
    QFM_STEP = 4,        /* initialized: stepComplete (FMI 2.0) / stepMode (FMI 3.0) */
    QFM_TERMINATED = 8,
    QFM_ERROR = 16,      /* a call failed with an error; only get, reset, free, set/get state */
    QFM_EVENT = 32,      /* Model Exchange: event mode (also right after initialization) */
    QFM_CONT = 64        /* Model Exchange: continuous-time mode */
} qf_mode;

/* the modes a call may come in */
#define QFM_ANY (QFM_INSTANTIATED | QFM_INIT | QFM_STEP | QFM_TERMINATED | QFM_ERROR | QFM_EVENT | QFM_CONT)
#define QFM_GET (QFM_INIT | QFM_STEP | QFM_TERMINATED | QFM_ERROR | QFM_EVENT | QFM_CONT)
#define QFM_SET (QFM_INSTANTIATED | QFM_INIT | QFM_STEP | QFM_EVENT | QFM_CONT)

typedef struct qf_inst qf_inst;
/* Forward one finished message (prefix included, '%' not yet escaped) to the host. */
typedef void (*qf_emit_fn)(qf_inst *inst, qf_status status, const char *category, const char *message);

struct qf_inst {
    qf_env env;                  /* given to the model; env.layer points to this struct */
    char *instance_name;
    char *resource_dir;          /* local path, no trailing '/', or NULL */
    int mode;                    /* qf_mode */
    int terminated;              /* the model asked to end the simulation (QF_TERMINATE) */
    int stop_defined;
    int logging_on;              /* debug logging (info messages); warnings and errors always go out */
    double time;                 /* current communication point */
    double start_time, stop_time;
    double last_successful_time;
    int context;                 /* call in progress, for model error messages: 0 none, 1 init, 2 step,
                                  * 3 ME evaluation, 4 ME event, 5 ME completed integrator step */
    double context_t, context_h; /* the step's t and h (formatted only when an error is logged) */
    int error_logged;            /* an error message was logged during the current call */
    qf_emit_fn emit;
    void *host;                  /* the FMI layer's host data (callbacks) */
    unsigned char *data;         /* the model's ModelData, QF_DATA_SIZE bytes (after a header: qf_layer.c) */
    void *data_block;            /* the allocation that holds the header and ModelData */
    qf_set_hook on_set;          /* the model's optional hook (qf_on_set), or NULL */
    char *string_buf;            /* scratch for messages */
    /* Model Exchange (unused by a Co-Simulation instance) */
    int me;                      /* instantiated for Model Exchange */
    int dirty;                   /* time, states or a variable changed since the last qf_me_eval */
    int event_pending;           /* event mode entered, qf_me_event not yet called for it */
    double *me_dx, *me_z;        /* derivatives and event indicators of the last qf_me_eval */
    double *me_x;                /* scratch: QF_NX states */
};

/* Generated with QF_VARS: FMI 3.0's independent variable "time" (not in ModelData). */
extern const unsigned int QF_TIME_VR;

/* ---- instance */
qf_inst *qf_inst_new(const char *instance_name, const char *resource_uri, qf_emit_fn emit, void *host,
                     int logging_on);
void qf_inst_free(qf_inst *inst);
void qf_inst_reset(qf_inst *inst);  /* start values, mode instantiated, time 0 */
const char *qf_mode_name(int mode);

/* ---- the start of every FMI call on an instance (c: the host's handle, may be NULL) */
#define QF_IFACE_ANY (-1)
/* The instance, its error flag cleared, when the call fn may come now: in one of `modes` and, unless
 * iface is QF_IFACE_ANY, on an instance of that interface (0 Co-Simulation, 1 Model Exchange);
 * else NULL (logged: the wrong state or the wrong interface). */
qf_inst *qf_begin(void *c, const char *fn, int modes, int iface);
/* fmi2SetDebugLogging / fmi3SetDebugLogging: the categories must be the modelDescription's. */
qf_status qf_set_debug_logging(qf_inst *inst, const char *fn, int logging_on, size_t n,
                               const char *const categories[]);

/* ---- messages */
void qf_log(qf_inst *inst, qf_status status, const char *fmt, ...)
#if defined(__GNUC__)
#if defined(__MINGW32__)
    __attribute__((format(gnu_printf, 3, 4)))  /* mingw's C99 stdio (__USE_MINGW_ANSI_STDIO) */
#else
    __attribute__((format(printf, 3, 4)))
#endif
#endif
    ;
/* Python's repr() of a float ("1.0", "inf", "nan", "1e+300", "0.1"); buf >= 32 bytes. */
const char *qf_repr(double x, char *buf);
/* Python's str() of an optional bound: "None" for +-inf, repr otherwise (integer for Integer). */
const char *qf_bound_str(double x, qf_type type, char *buf);
/* Python's repr() of a str, truncated to at most 200 characters. */
const char *qf_str_repr(const char *s, char *buf, size_t n);

/* ---- variables */
const qf_var *qf_find_var(unsigned int vr);
const char *qf_type_name(qf_type t);
/* Shell's _check_settable: unknown vr, wrong type, not input/parameter, fixed after init.
 * Logs the error and returns NULL when the variable cannot be set. */
const qf_var *qf_check_settable(qf_inst *inst, unsigned int vr, qf_type expected);
/* Check and apply one value (logging the error and keeping the old value when refused).
 * Return QF_OK when applied, QF_ERROR when refused. */
qf_status qf_set_real(qf_inst *inst, unsigned int vr, double value);
qf_status qf_set_integer(qf_inst *inst, unsigned int vr, long long value);
qf_status qf_set_boolean(qf_inst *inst, unsigned int vr, int value);
qf_status qf_set_string(qf_inst *inst, unsigned int vr, const char *value);
/* Get one value; a bad reference logs an error and returns QF_ERROR with a default value. */
qf_status qf_get_real(qf_inst *inst, unsigned int vr, double *value);
qf_status qf_get_integer(qf_inst *inst, unsigned int vr, int *value);
qf_status qf_get_boolean(qf_inst *inst, unsigned int vr, int *value);
qf_status qf_get_string(qf_inst *inst, unsigned int vr, const char **value);
/* Call the model: exit of initialization mode / one step (checks finite Real outputs after). */
qf_status qf_call_initialize(qf_inst *inst);
qf_status qf_call_do_step(qf_inst *inst, double t, double h);

/* ---- FMU state: the whole bodies of the FMI calls (fmi2GetFMUstate / fmi3GetFMUState, ...), so
 * both layers wrap them in one line; fn names the call in messages, *state / state is the host's
 * FMUstate handle (an opaque snapshot: layer fields + a copy of ModelData). Each returns QF_OK, or
 * QF_ERROR with the reason logged (NULL or foreign handles, a state of the other interface, short
 * buffers, serialized bytes of another model or build, a bad checksum). */
qf_status qf_state_get(qf_inst *inst, const char *fn, void **state);   /* reuses a valid *state */
qf_status qf_state_set(qf_inst *inst, const char *fn, void *state);    /* marks the ME evaluation stale */
qf_status qf_state_free(qf_inst *inst, const char *fn, void **state);  /* *state NULL after */
qf_status qf_state_size(qf_inst *inst, const char *fn, void *state, size_t *size);
qf_status qf_state_serialize(qf_inst *inst, const char *fn, void *state, void *out, size_t size);
qf_status qf_state_deserialize(qf_inst *inst, const char *fn, const void *bytes, size_t size, void **state);

/* ---- Model Exchange (DESIGN section 11; the contract is the end of qfmu.h)
 *
 * Both FMI layers check the call's mode and the instance's interface, then call these; each
 * logs its own error (naming the call fn, the state, the value) and returns QF_ERROR on bad
 * input without changing anything. Lazy evaluation: inst->dirty is set by a new time, new
 * states, a successful set of a variable, an FMU state restore and event handling;
 * qf_layer_refresh calls the model's qf_me_eval once before the next get that needs fresh values. */

/* Before any get of an ME instance in event or continuous-time mode: qf_me_eval if stale.
 * QF_OK at once for a Co-Simulation instance, in other modes and when QF_MODEL_EXCHANGE is 0. */
qf_status qf_layer_refresh(qf_inst *inst);

#if QF_MODEL_EXCHANGE
/* Generated with QF_VARS (model_exchange=True): the declared states and indicators. */
extern const size_t QF_ME_NX_DECLARED, QF_ME_NZ_DECLARED;
extern const char *const QF_ME_STATE_NAMES[], *const QF_ME_DERIVATIVE_NAMES[], *const QF_ME_INDICATOR_NAMES[];

/* The model's QF_NX / QF_NZ equal the declaration (else log a build fault and return QF_ERROR). */
qf_status qf_layer_check_me_model(qf_inst *inst, const char *fn);
/* Exit of initialization mode of an ME instance (after qf_call_initialize): states finite,
 * event mode with the start event pending. QF_ERROR (instance in error mode) otherwise. */
qf_status qf_layer_enter_initial_event_mode(qf_inst *inst, const char *fn);
/* Event mode (from continuous-time mode): an event pending, values stale. */
void qf_layer_enter_event_mode(qf_inst *inst);
/* 1 (error logged) unless p is non-NULL (or n == 0) and n equals want (what names the array). */
int qf_layer_bad_array(qf_inst *inst, const char *fn, const void *p, size_t n, size_t want, const char *what);
qf_status qf_layer_set_time(qf_inst *inst, const char *fn, double t);
qf_status qf_layer_set_states(qf_inst *inst, const char *fn, const double *x, size_t n);
qf_status qf_layer_get_derivatives(qf_inst *inst, const char *fn, double *dx, size_t n);
qf_status qf_layer_get_indicators(qf_inst *inst, const char *fn, double *z, size_t n);
qf_status qf_layer_get_states(qf_inst *inst, const char *fn, double *x, size_t n);
qf_status qf_layer_get_nominals(qf_inst *inst, const char *fn, double *nominal, size_t n);
/* Event mode: the model's qf_me_event at the current time (info checked: a next time event must
 * be finite and after the current time, the states finite). QF_OK / QF_WARNING, QF_TERMINATE
 * (info->terminate set; get and terminate still work) or QF_ERROR (the instance is in error mode). */
qf_status qf_layer_event_update(qf_inst *inst, const char *fn, qf_me_event_info *info);
/* Continuous-time mode, after an accepted step: outputs fresh, then qf_me_completed_step.
 * Same statuses as qf_layer_event_update; *terminate set for QF_TERMINATE. */
qf_status qf_layer_completed_step(qf_inst *inst, const char *fn, int *enter_event_mode, int *terminate);
#endif

#endif
