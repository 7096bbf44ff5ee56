/* qfmu.h - the contract between a model (native/models/<Model>.c) and the FMI layers
 * (native/fmi2/, native/fmi3/).
 *
 * Shape copied from the Modelica Reference-FMUs: the model knows nothing of FMI, the
 * FMI layer knows nothing of physics, and ONE struct (the model's ModelData) holds a
 * whole instance, so FMU state get/set/serialize is one memcpy of it.
 *
 * Rules for ModelData (defined by each model in native/models/<Model>.h):
 *  - one field per FMU variable, named exactly as the variable (the generated
 *    variable table uses offsetof(ModelData, <name>)):
 *      Real -> double, Integer/Enumeration -> int, Boolean -> int (0/1),
 *      String -> char name[QF_STRING_MAX] (NUL-terminated);
 *  - every other field (integrator state, filters, delay lines, qf_prng streams,
 *    parsed schedules, design data read from resources) lives in the same struct,
 *    fixed size, no pointers: memcpy must be a complete and valid copy.
 *
 * The layer generates (at build time, from the pythonfmu twin's modelDescription
 * or from a Python declaration) <Model>_vars.c with QF_VARS, QF_NVARS,
 * QF_MODEL_IDENTIFIER, QF_TOKEN; the model file provides the functions below.
 *
 * Build (fmu_support/native_build.py): the generated file includes "<stem>.h", the
 * header named after the model's C file (native/models/<Model>.c -> <Model>.h); every
 * #include is by base name ("qfmu.h", "prng.h", "qjson.h"): the include path is
 * native/include, native/common, the model's folder, and the FMU's sources/ is flat.
 * The layer (not the model) checks set values against QF_VARS (finite, [lo, hi],
 * causality, fixed after initialization, String length), checks every Real output is
 * finite after qf_initialize / an OK qf_do_step, and prefixes model error messages with
 * "initialization failed: " / "step from t=... with h=... failed: " as the Python shell does.
 * A model that must react to a set between steps registers an optional hook (qf_on_set below).
 */
#ifndef QFMU_H
#define QFMU_H

#include <stddef.h>

#define QF_STRING_MAX 4096  /* longest String value, NUL included; longer is refused with an error */

typedef enum { QF_OK = 0, QF_WARNING = 1, QF_DISCARD = 2, QF_ERROR = 3, QF_TERMINATE = 4 } qf_status;
/* QF_TERMINATE from qf_do_step: the model asks to end the simulation (FMI 2.0: fmi2Discard with
 * fmi2Terminated true; FMI 3.0: terminateSimulation = true). QF_DISCARD: step rejected, state
 * unchanged (the master may retry shorter). QF_ERROR: the instance cannot go on from this call. */

typedef enum { QF_REAL = 0, QF_INTEGER = 1, QF_BOOLEAN = 2, QF_STRING = 3 } qf_type;
typedef enum { QF_PARAMETER = 0, QF_INPUT = 1, QF_OUTPUT = 2, QF_LOCAL = 3 } qf_causality;

typedef struct {
    unsigned int vr;        /* valueReference, equal to the pythonfmu twin's */
    const char *name;
    qf_type type;
    qf_causality causality;
    int tunable;            /* parameters: 1 tunable (settable after initialization), 0 fixed */
    size_t offset;          /* offsetof(ModelData, name) */
    double lo, hi;          /* accepted range of a set value (Real/Integer); -inf/+inf when none */
    const char *unit;       /* Real: the unit (for messages), or NULL; added last: tables written
                             * without it stay valid (the field is then NULL) */
} qf_var;

/* Services the FMI layer gives the model. */
typedef struct qf_env {
    const char *instance_name;
    const char *resource_dir;   /* local path of the FMU's resources folder, no trailing '/', or NULL */
    double time;                /* current communication time (for messages) */
    /* Log a message; status QF_ERROR for errors. The layer prefixes
     * "[<modelIdentifier>/<instance> t=<time>] " exactly as fmu_support/shell.py does. */
    void (*log)(const struct qf_env *env, qf_status status, const char *fmt, ...);
    void *layer;                /* the layer's own data; models do not touch it */
} qf_env;

/* Generated per model (<Model>_vars.c). */
extern const qf_var QF_VARS[];
extern const size_t QF_NVARS;
extern const char QF_MODEL_IDENTIFIER[];
extern const char QF_TOKEN[];           /* GUID (FMI 2.0) / instantiationToken (FMI 3.0) */

/* Provided by the model (<Model>.c). */
extern const size_t QF_DATA_SIZE;       /* sizeof(ModelData) */
/* Start values of every variable (equal to the twin's), everything else zeroed first by the layer. */
void qf_set_start_values(void *data);
/* Exit of initialization mode: read parameters and resources, build the core, set the
 * initial outputs. An error names the parameter, its value and what is wrong. */
qf_status qf_initialize(void *data, double start_time, const qf_env *env);
/* One communication step from t to t + h with the inputs set in data; sets the outputs. */
qf_status qf_do_step(void *data, double t, double h, const qf_env *env);

/* ---- Optional: react to a set between steps (none of native/models needs it; the feedthrough
 * models of masterbench/cases and the layer's test model tests/native_fixtures/QfGain.c do).
 *
 * A model whose outputs follow an input or a tunable parameter without a step (direct
 * feedthrough), or that refuses values the variable table's ranges cannot express, registers a
 * hook from its qf_set_start_values: qf_on_set(data, hook) (a service of the layer: data must be
 * the ModelData the layer passed). The layer calls the hook after a successful set once initialized
 * (step mode; Model Exchange: event or continuous-time mode), never before; QF_ERROR (with a
 * message) refuses the value and the layer restores the old one. Without a hook a set only stores
 * the value (the next step reads it). */
typedef qf_status (*qf_set_hook)(void *data, const qf_var *var, const qf_env *env);
void qf_on_set(void *data, qf_set_hook hook);

/* ---- Model Exchange (optional; DESIGN section 11).
 *
 * A model that also offers Model Exchange is built with model_exchange=True
 * (fmu_support/native_build.py): the build then writes sources/qf_config.h with
 * "#define QF_MODEL_EXCHANGE 1" (0 for every other model), the modelDescription gets a
 * <ModelExchange> element with the same modelIdentifier as <CoSimulation>, and the model
 * provides the symbols below. The continuous states live in ModelData (FMU variables of
 * their own, "local"/"continuous", with their derivatives declared through
 * NativeVar.derivative_of), so FMU state get/set/serialize covers them as in CS.
 *
 * Call order from the layer (both FMI versions):
 *   qf_initialize (exit of initialization mode, at start_time: as in CS, it sets the
 *     initial outputs and draws what the CS flavour draws at start) ->
 *   event mode: qf_me_event(time_event = 1 at start) -> continuous-time mode:
 *   { qf_me_set_states / set time / set inputs -> qf_me_eval (lazy: only before a get
 *     that needs fresh values) } ... qf_me_completed_step ... -> event mode:
 *   qf_me_event (state event, time event or step event) -> ...
 * The layer checks: states and time finite, time not before the start time, calls in
 * the right mode, array lengths equal QF_NX / QF_NZ. */
extern const size_t QF_NX;              /* number of continuous states (> 0) */
extern const size_t QF_NZ;              /* number of event indicators (>= 0) */

typedef struct {
    int states_changed;      /* out: a reset changed the continuous states */
    int terminate;           /* out: the model asks to end the simulation (message logged) */
    int next_time_defined;   /* out: next_time is the next time event */
    double next_time;        /* out */
} qf_me_event_info;

/* Copy the continuous states out of / into ModelData (x has QF_NX entries). */
void qf_me_get_states(const void *data, double *x);
void qf_me_set_states(void *data, const double *x);
/* Nominal values of the states (QF_NX entries; 1.0 where no better scale is known). */
void qf_me_nominals(const void *data, double *nominal);
/* Evaluate at time t with the current states and inputs: the derivatives dx (QF_NX, may
 * be NULL), the event indicators z (QF_NZ, may be NULL) and every output variable. Must not
 * change anything but outputs and derivative variables (the host may call it at any t in
 * any order). QF_ERROR (with a message) when inputs/states give a non-finite value. */
qf_status qf_me_eval(void *data, double t, double *dx, double *z, const qf_env *env);
/* Event mode at time t: handle every due time event (noise grids), every state event
 * (indicator sign changes: resets, mode switches) and step event; fill *info. Called at
 * least once after qf_initialize (t = start time). */
qf_status qf_me_event(void *data, double t, qf_me_event_info *info, const qf_env *env);
/* After an accepted integrator step at time t: QF_OK, QF_TERMINATE (model asks to end,
 * message logged) or QF_ERROR. *enter_event_mode = 1 asks for a step event. */
qf_status qf_me_completed_step(void *data, double t, int *enter_event_mode, const qf_env *env);

#endif
