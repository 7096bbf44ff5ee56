/* fmi2_layer.c - the FMI 2.0 layer every native FMU of this project links: Co-Simulation, and
 * Model Exchange in the same binary when the model offers it (QF_MODEL_EXCHANGE in the
 * generated qf_config.h; the ME calls are then exported too, DESIGN section 11).
 *
 * The model (native/models/<Model>.c) implements the contract of qfmu.h; the build
 * (fmu_support/native_build.py) generates <Model>_vars.c with the variable table. This
 * file maps the FMI 2.0 calls onto that contract through the shared layer core
 * (native/layer/qf_layer.c): life-cycle checks, value checks with the pythonfmu flavour's
 * messages, FMU state and its serialized form. Only the fmi2* functions are exported
 * (FMI2_Export from fmi2Functions.h; everything else is hidden by -fvisibility=hidden).
 * Memory comes from calloc/free (canNotUseMemoryManagementFunctions="true"). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "qf_config.h"
#include "qf_layer.h"

const int QF_FMI_VERSION = 2;

typedef struct {
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
} Host;

static fmi2Status to_fmi2(qf_status s) {
    switch (s) {
        case QF_OK: return fmi2OK;
        case QF_WARNING: return fmi2Warning;
        case QF_DISCARD: return fmi2Discard;
        case QF_ERROR: return fmi2Error;
        case QF_TERMINATE: return fmi2Discard;
    }
    return fmi2Error;
}

/* Messages go out with every '%' doubled and no arguments: a host that formats the message
 * as printf (as FMI intends) and one that prints it raw both show the same text. */
static void emit2(qf_inst *inst, qf_status status, const char *category, const char *message) {
    Host *h = (Host *)inst->host;
    if (!h || !h->logger) return;
    size_t n = strlen(message), extra = 0;
    for (size_t i = 0; i < n; i++) extra += message[i] == '%';
    char *esc = (char *)malloc(n + extra + 1);
    if (!esc) return;
    char *o = esc;
    for (size_t i = 0; i < n; i++) {
        *o++ = message[i];
        if (message[i] == '%') *o++ = '%';
    }
    *o = '\0';
    h->logger(h->env, inst->instance_name, to_fmi2(status), category, esc);
    free(esc);
}

/* ------------------------------------------------------------------ call checks */

/* the call checks of qf_begin (qf_layer.c): any interface / Co-Simulation only / Model Exchange only */
#define BEGIN(fn, modes)                                  \
    qf_inst *inst = qf_begin(c, fn, modes, QF_IFACE_ANY); \
    if (!inst) return fmi2Error
#define BEGIN_CS(fn, modes)                    \
    qf_inst *inst = qf_begin(c, fn, modes, 0); \
    if (!inst) return fmi2Error
#define BEGIN_ME(fn, modes)                    \
    qf_inst *inst = qf_begin(c, fn, modes, 1); \
    if (!inst) return fmi2Error

static int null_args(qf_inst *inst, const char *fn, const void *vr, size_t nvr, const void *value) {
    if (nvr > 0 && (!vr || !value)) {
        qf_log(inst, QF_ERROR, "%s: NULL %s pointer with %zu values", fn, !vr ? "valueReference" : "value", nvr);
        return 1;
    }
    return 0;
}

/* ------------------------------------------------------------------ inquiry, logging */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN("fmi2SetDebugLogging", QFM_ANY);
    return to_fmi2(qf_set_debug_logging(inst, "fmi2SetDebugLogging", loggingOn, nCategories, categories));
}

/* ------------------------------------------------------------------ life cycle */

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)visible;
    Host *h = (Host *)calloc(1, sizeof(Host));
    if (!h) return NULL;
    if (functions) {
        h->logger = functions->logger;
        h->env = functions->componentEnvironment;
    }
    qf_inst *inst = qf_inst_new(instanceName, fmuResourceLocation, emit2, h, loggingOn ? 1 : 0);
    if (!inst) {
        if (h->logger)
            h->logger(h->env, instanceName ? instanceName : "", fmi2Error, "logStatusError",
                      "fmi2Instantiate: out of memory");
        free(h);
        return NULL;
    }
    const char *why = NULL;
#if QF_MODEL_EXCHANGE
    int type_ok = fmuType == fmi2CoSimulation || fmuType == fmi2ModelExchange;
    const char *type_why = "fmi2Instantiate: unknown fmuType (neither fmi2ModelExchange nor fmi2CoSimulation)";
#else
    int type_ok = fmuType == fmi2CoSimulation;
    const char *type_why = "fmi2Instantiate: this FMU supports Co-Simulation only";
#endif
    if (!instanceName || !*instanceName) why = "fmi2Instantiate: the instance name is NULL or empty";
    else if (!type_ok) why = type_why;
    else if (!fmuGUID || strcmp(fmuGUID, QF_TOKEN) != 0) why = "fmi2Instantiate: wrong GUID";
#if QF_MODEL_EXCHANGE
    else if (fmuType == fmi2ModelExchange && qf_layer_check_me_model(inst, "fmi2Instantiate") != QF_OK)
        why = "fmi2Instantiate: refused (see the message before)";
#endif
    if (why) {
        if (fmuGUID && strcmp(fmuGUID, QF_TOKEN) != 0 && type_ok && instanceName && *instanceName)
            qf_log(inst, QF_ERROR, "%s %s (the modelDescription.xml says %s): the binary and the "
                   "modelDescription are of different builds", why, fmuGUID, QF_TOKEN);
        else
            qf_log(inst, QF_ERROR, "%s", why);
        qf_inst_free(inst);
        free(h);
        return NULL;
    }
    if (fmuResourceLocation && *fmuResourceLocation && !inst->resource_dir)
        qf_log(inst, QF_WARNING, "fmi2Instantiate: resource location %s is not a local file URI; "
               "the model has no resources folder", fmuResourceLocation);
    inst->me = fmuType == fmi2ModelExchange;
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    qf_inst *inst = (qf_inst *)c;
    if (!inst) return;
    free(inst->host);
    qf_inst_free(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    BEGIN("fmi2SetupExperiment", QFM_INSTANTIATED);
    char a[40], b[40];
    if (!isfinite(startTime)) {
        qf_log(inst, QF_ERROR, "fmi2SetupExperiment: start time %s is not finite", qf_repr(startTime, a));
        return fmi2Error;
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        qf_log(inst, QF_ERROR, "fmi2SetupExperiment: stop time %s is before the start time %s",
               qf_repr(stopTime, a), qf_repr(startTime, b));
        return fmi2Error;
    }
    inst->start_time = inst->time = inst->last_successful_time = startTime;
    inst->stop_defined = stopTimeDefined ? 1 : 0;
    inst->stop_time = stopTimeDefined ? stopTime : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN("fmi2EnterInitializationMode", QFM_INSTANTIATED);
    inst->mode = QFM_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BEGIN("fmi2ExitInitializationMode", QFM_INIT);
    qf_status st = qf_call_initialize(inst);
    if (st == QF_ERROR || st == QF_DISCARD || st == QF_TERMINATE) {
        inst->mode = QFM_ERROR;
        return fmi2Error;
    }
    inst->mode = QFM_STEP;
#if QF_MODEL_EXCHANGE
    if (inst->me && qf_layer_enter_initial_event_mode(inst, "fmi2ExitInitializationMode") != QF_OK)
        return fmi2Error;
#endif
    return (st == QF_WARNING || inst->error_logged) ? (inst->error_logged ? fmi2Error : fmi2Warning) : fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN("fmi2Terminate", QFM_STEP | QFM_EVENT | QFM_CONT);
    inst->mode = QFM_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN("fmi2Reset", QFM_ANY);
    qf_inst_reset(inst);
    return fmi2OK;
}

/* ------------------------------------------------------------------ get / set */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    BEGIN("fmi2GetReal", QFM_GET);
    if (null_args(inst, "fmi2GetReal", vr, nvr, value)) return fmi2Error;
    if (qf_layer_refresh(inst) != QF_OK) return fmi2Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++)
        if (qf_get_real(inst, vr[i], &value[i]) != QF_OK) st = QF_ERROR;
    return to_fmi2(st);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    BEGIN("fmi2GetInteger", QFM_GET);
    if (null_args(inst, "fmi2GetInteger", vr, nvr, value)) return fmi2Error;
    if (qf_layer_refresh(inst) != QF_OK) return fmi2Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++)
        if (qf_get_integer(inst, vr[i], &value[i]) != QF_OK) st = QF_ERROR;
    return to_fmi2(st);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    BEGIN("fmi2GetBoolean", QFM_GET);
    if (null_args(inst, "fmi2GetBoolean", vr, nvr, value)) return fmi2Error;
    if (qf_layer_refresh(inst) != QF_OK) return fmi2Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++) {
        int b;
        if (qf_get_boolean(inst, vr[i], &b) != QF_OK) st = QF_ERROR;
        value[i] = b ? fmi2True : fmi2False;
    }
    return to_fmi2(st);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    BEGIN("fmi2GetString", QFM_GET);
    if (null_args(inst, "fmi2GetString", vr, nvr, value)) return fmi2Error;
    if (qf_layer_refresh(inst) != QF_OK) return fmi2Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++)
        if (qf_get_string(inst, vr[i], &value[i]) != QF_OK) st = QF_ERROR;
    return to_fmi2(st);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    BEGIN("fmi2SetReal", QFM_SET);
    if (null_args(inst, "fmi2SetReal", vr, nvr, value)) return fmi2Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++)
        if (qf_set_real(inst, vr[i], value[i]) != QF_OK) st = QF_ERROR;
    return to_fmi2(st);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    BEGIN("fmi2SetInteger", QFM_SET);
    if (null_args(inst, "fmi2SetInteger", vr, nvr, value)) return fmi2Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++)
        if (qf_set_integer(inst, vr[i], value[i]) != QF_OK) st = QF_ERROR;
    return to_fmi2(st);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    BEGIN("fmi2SetBoolean", QFM_SET);
    if (null_args(inst, "fmi2SetBoolean", vr, nvr, value)) return fmi2Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++)
        if (qf_set_boolean(inst, vr[i], value[i] != fmi2False) != QF_OK) st = QF_ERROR;
    return to_fmi2(st);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    BEGIN("fmi2SetString", QFM_SET);
    if (null_args(inst, "fmi2SetString", vr, nvr, value)) return fmi2Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++)
        if (qf_set_string(inst, vr[i], value[i]) != QF_OK) st = QF_ERROR;
    return to_fmi2(st);
}

/* ------------------------------------------------------------------ FMU state (qf_layer.c) */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2GetFMUstate", QFM_ANY);
    return to_fmi2(qf_state_get(inst, "fmi2GetFMUstate", FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    BEGIN("fmi2SetFMUstate", QFM_ANY);
    return to_fmi2(qf_state_set(inst, "fmi2SetFMUstate", FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    BEGIN("fmi2FreeFMUstate", QFM_ANY);
    return to_fmi2(qf_state_free(inst, "fmi2FreeFMUstate", FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    BEGIN("fmi2SerializedFMUstateSize", QFM_ANY);
    return to_fmi2(qf_state_size(inst, "fmi2SerializedFMUstateSize", FMUstate, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    BEGIN("fmi2SerializeFMUstate", QFM_ANY);
    return to_fmi2(qf_state_serialize(inst, "fmi2SerializeFMUstate", FMUstate, serializedState, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    BEGIN("fmi2DeSerializeFMUstate", QFM_ANY);
    return to_fmi2(qf_state_deserialize(inst, "fmi2DeSerializeFMUstate", serializedState, size, FMUstate));
}

/* ------------------------------------------------------------------ not supported */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    BEGIN("fmi2GetDirectionalDerivative", QFM_ANY);
    qf_log(inst, QF_ERROR, "fmi2GetDirectionalDerivative is not supported (providesDirectionalDerivative=false)");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    BEGIN("fmi2SetRealInputDerivatives", QFM_ANY);
    qf_log(inst, QF_ERROR, "fmi2SetRealInputDerivatives is not supported (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    BEGIN("fmi2GetRealOutputDerivatives", QFM_ANY);
    qf_log(inst, QF_ERROR, "fmi2GetRealOutputDerivatives is not supported (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    BEGIN("fmi2CancelStep", QFM_ANY);
    qf_log(inst, QF_ERROR, "fmi2CancelStep is not supported (canRunAsynchronuously=false)");
    return fmi2Error;
}

/* ------------------------------------------------------------------ stepping */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    BEGIN_CS("fmi2DoStep", QFM_STEP);
    char a[40], b[40];
    if (inst->terminated) {
        qf_log(inst, QF_ERROR, "fmi2DoStep: the model asked to end the simulation at t=%s; no further steps",
               qf_repr(inst->last_successful_time, a));
        return fmi2Error;
    }
    double t = currentCommunicationPoint, h = communicationStepSize;
    if (!isfinite(t) || !isfinite(h) || !(h > 0.0)) {
        qf_log(inst, QF_ERROR, "fmi2DoStep: rejected step from t=%s with h=%s (the communication point must "
               "be finite and the step size positive and finite)", qf_repr(t, a), qf_repr(h, b));
        return fmi2Error;
    }
    qf_status st = qf_call_do_step(inst, t, h);
    switch (st) {
        case QF_OK:
        case QF_WARNING:
            inst->time = t + h;
            inst->last_successful_time = inst->time;
            inst->env.time = inst->time;
            return inst->error_logged ? fmi2Error : to_fmi2(st);
        case QF_DISCARD:
            inst->last_successful_time = t;
            return fmi2Discard;
        case QF_TERMINATE:
            inst->terminated = 1;
            inst->last_successful_time = t;
            return fmi2Discard;
        case QF_ERROR:
        default:
            inst->mode = QFM_ERROR;
            return fmi2Error;
    }
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    BEGIN("fmi2GetStatus", QFM_ANY);
    (void)s;
    (void)value;
    qf_log(inst, QF_OK, "fmi2GetStatus: no asynchronous step; nothing to report");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN("fmi2GetRealStatus", QFM_ANY);
    if (!value) {
        qf_log(inst, QF_ERROR, "fmi2GetRealStatus: NULL value pointer");
        return fmi2Error;
    }
    if (s == fmi2LastSuccessfulTime) {
        *value = inst->last_successful_time;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    BEGIN("fmi2GetIntegerStatus", QFM_ANY);
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    BEGIN("fmi2GetBooleanStatus", QFM_ANY);
    if (!value) {
        qf_log(inst, QF_ERROR, "fmi2GetBooleanStatus: NULL value pointer");
        return fmi2Error;
    }
    if (s == fmi2Terminated) {
        *value = inst->terminated ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    BEGIN("fmi2GetStringStatus", QFM_ANY);
    (void)s;
    if (value) *value = "";
    return fmi2Discard;
}

/* ------------------------------------------------------------------ Model Exchange */

#if QF_MODEL_EXCHANGE

#define ME_EVAL_MODES (QFM_EVENT | QFM_CONT | QFM_TERMINATED | QFM_ERROR)

/* the event of the current event mode, also when the host skipped fmi2NewDiscreteStates */
static fmi2Status new_discrete_states(qf_inst *inst, const char *fn, fmi2EventInfo *info) {
    qf_me_event_info ev;
    qf_status st = qf_layer_event_update(inst, fn, &ev);
    if (info) {
        info->newDiscreteStatesNeeded = fmi2False;
        info->terminateSimulation = ev.terminate ? fmi2True : fmi2False;
        info->nominalsOfContinuousStatesChanged = fmi2False;
        info->valuesOfContinuousStatesChanged = ev.states_changed ? fmi2True : fmi2False;
        info->nextEventTimeDefined = ev.next_time_defined ? fmi2True : fmi2False;
        info->nextEventTime = ev.next_time_defined ? ev.next_time : 0.0;
    } else if (st != QF_ERROR && (ev.terminate || ev.next_time_defined)) {
        char a[40];
        qf_log(inst, QF_WARNING, "%s: fmi2NewDiscreteStates was not called in this event mode; the FMU handled "
               "the event itself, and the host missed %s", fn,
               ev.terminate ? "the request to end the simulation" : "the next time event");
        if (ev.next_time_defined) qf_log(inst, QF_WARNING, "%s: the missed next time event is at t=%s", fn,
                                         qf_repr(ev.next_time, a));
        return fmi2Warning;
    }
    switch (st) {
        case QF_OK: return fmi2OK;
        case QF_WARNING: return fmi2Warning;
        case QF_TERMINATE: return fmi2OK;  /* terminateSimulation = fmi2True */
        default: return fmi2Error;
    }
}

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    BEGIN_ME("fmi2EnterEventMode", QFM_CONT);
    qf_layer_enter_event_mode(inst);
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *fmi2eventInfo) {
    BEGIN_ME("fmi2NewDiscreteStates", QFM_EVENT);
    if (!fmi2eventInfo) {
        qf_log(inst, QF_ERROR, "fmi2NewDiscreteStates: NULL eventInfo pointer");
        return fmi2Error;
    }
    return new_discrete_states(inst, "fmi2NewDiscreteStates", fmi2eventInfo);
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    BEGIN_ME("fmi2EnterContinuousTimeMode", QFM_EVENT);
    char a[40];
    fmi2Status st = fmi2OK;
    if (inst->event_pending) {
        st = new_discrete_states(inst, "fmi2EnterContinuousTimeMode", NULL);
        if (st == fmi2Error) return fmi2Error;
    }
    if (inst->terminated) {
        qf_log(inst, QF_ERROR, "fmi2EnterContinuousTimeMode: the model asked to end the simulation at t=%s "
               "(terminateSimulation); call fmi2Terminate", qf_repr(inst->last_successful_time, a));
        return fmi2Error;
    }
    inst->mode = QFM_CONT;
    return st;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    BEGIN_ME("fmi2CompletedIntegratorStep", QFM_CONT);
    if (!enterEventMode || !terminateSimulation) {
        qf_log(inst, QF_ERROR, "fmi2CompletedIntegratorStep: NULL %s pointer",
               !enterEventMode ? "enterEventMode" : "terminateSimulation");
        return fmi2Error;
    }
    int enter = 0, term = 0;
    qf_status st = qf_layer_completed_step(inst, "fmi2CompletedIntegratorStep", &enter, &term);
    *enterEventMode = enter ? fmi2True : fmi2False;
    *terminateSimulation = term ? fmi2True : fmi2False;
    switch (st) {
        case QF_OK: return fmi2OK;
        case QF_WARNING: return fmi2Warning;
        case QF_TERMINATE: return fmi2OK;
        default: return fmi2Error;
    }
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    BEGIN_ME("fmi2SetTime", QFM_EVENT | QFM_CONT);
    return qf_layer_set_time(inst, "fmi2SetTime", time) == QF_OK ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    BEGIN_ME("fmi2SetContinuousStates", QFM_EVENT | QFM_CONT);
    return qf_layer_set_states(inst, "fmi2SetContinuousStates", x, nx) == QF_OK ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    BEGIN_ME("fmi2GetDerivatives", ME_EVAL_MODES);
    return qf_layer_get_derivatives(inst, "fmi2GetDerivatives", derivatives, nx) == QF_OK ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    BEGIN_ME("fmi2GetEventIndicators", ME_EVAL_MODES);
    return qf_layer_get_indicators(inst, "fmi2GetEventIndicators", eventIndicators, ni) == QF_OK ? fmi2OK
                                                                                                : fmi2Error;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    BEGIN_ME("fmi2GetContinuousStates", ME_EVAL_MODES);
    return qf_layer_get_states(inst, "fmi2GetContinuousStates", x, nx) == QF_OK ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    BEGIN_ME("fmi2GetNominalsOfContinuousStates", QFM_ANY);
    return qf_layer_get_nominals(inst, "fmi2GetNominalsOfContinuousStates", x_nominal, nx) == QF_OK ? fmi2OK
                                                                                                   : fmi2Error;
}

#endif
