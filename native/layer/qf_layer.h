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
#include <stdint.h>

#include "qfmu.h"

/* Life-cycle states (the FMI 2.0 names; FMI 3.0 maps onto the same set). */
typedef enum {
    QFM_INSTANTIATED = 1,
    QFM_INIT = 2,        /* initialization mode */
    QFM_STEP = 4,        /* initialized: stepComplete (FMI 2.0) / stepMode (FMI 3.0) */
    QFM_TERMINATED = 8,
    QFM_ERROR = 16       /* a call failed with an error; only get, reset, free, set/get state */
} qf_mode;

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
    int context;                 /* call in progress, for model error messages: 0 none, 1 init, 2 step */
    double context_t, context_h; /* the step's t and h (formatted only when an error is logged) */
    int error_logged;            /* an error message was logged during the current call */
    qf_emit_fn emit;
    void *host;                  /* the FMI layer's host data (callbacks) */
    unsigned char *data;         /* the model's ModelData, QF_DATA_SIZE bytes */
    char *string_buf;            /* scratch for messages */
};

/* Snapshot of an instance (FMU state): layer fields + a copy of ModelData. */
typedef struct {
    uint64_t magic;              /* QF_STATE_MAGIC while valid */
    int mode, terminated, stop_defined;
    double time, start_time, stop_time, last_successful_time;
    unsigned char data[];        /* QF_DATA_SIZE bytes */
} qf_state;

#define QF_STATE_MAGIC 0x5146535441544531ULL  /* "QFSTATE1" */

/* Generated with QF_VARS: FMI 3.0's independent variable "time" (not in ModelData). */
extern const unsigned int QF_TIME_VR;

/* ---- instance */
qf_inst *qf_inst_new(const char *instance_name, const char *resource_uri, qf_emit_fn emit, void *host,
                     int logging_on);
void qf_inst_free(qf_inst *inst);
void qf_inst_reset(qf_inst *inst);  /* start values, mode instantiated, time 0 */
const char *qf_mode_name(int mode);

/* ---- messages */
void qf_log(qf_inst *inst, qf_status status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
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

/* ---- FMU state */
qf_state *qf_state_get(qf_inst *inst, qf_state *reuse);
int qf_state_valid(const qf_state *s);
void qf_state_set(qf_inst *inst, const qf_state *s);
void qf_state_free(qf_state *s);
size_t qf_serialized_size(void);
void qf_serialize(const qf_state *s, unsigned char *out);
/* Check every part of the bytes; on success fill *dest (allocated when NULL) and return it;
 * on failure log why and return NULL. */
qf_state *qf_deserialize(qf_inst *inst, const unsigned char *bytes, size_t size, qf_state *dest);

#endif
