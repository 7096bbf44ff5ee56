/* fmi3_layer.c - the FMI 3.0 layer every native FMU of this project links
 * (the FMI 3.0 twin of native/fmi2/fmi2_layer.c, over the same layer core and model).
 *
 * Variables: Float64 (qfmu Real), Int32 (Integer), Boolean, String scalars. Co-Simulation
 * with eventModeUsed and earlyReturnAllowed false; fmi3DoStep never asks for event
 * handling, returns terminateSimulation = true when the model asks to end (QF_TERMINATE),
 * never returns early. Model Exchange in the same binary when the model offers it
 * (QF_MODEL_EXCHANGE in the generated qf_config.h): fmi3InstantiateModelExchange, event
 * mode, continuous-time mode, no fmi3EvaluateDiscreteStates. FMU state get/set/serialize as in
 * FMI 2.0 (same serialized form). Every other FMI 3.0 function returns fmi3Error with a
 * message saying it is not supported. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "qf_config.h"
#include "qf_layer.h"

const int QF_FMI_VERSION = 3;

typedef struct {
    fmi3LogMessageCallback logger;
    fmi3InstanceEnvironment env;
} Host;

static fmi3Status to_fmi3(qf_status s) {
    switch (s) {
        case QF_OK: return fmi3OK;
        case QF_WARNING: return fmi3Warning;
        case QF_DISCARD: return fmi3Discard;
        case QF_ERROR: return fmi3Error;
        case QF_TERMINATE: return fmi3OK;
    }
    return fmi3Error;
}

/* FMI 3.0 messages are plain text (no printf formatting by the host) */
static void emit3(qf_inst *inst, qf_status status, const char *category, const char *message) {
    Host *h = (Host *)inst->host;
    if (!h || !h->logger) return;
    h->logger(h->env, to_fmi3(status == QF_TERMINATE ? QF_WARNING : status), category, message);
}

/* the call checks of qf_begin (qf_layer.c): any interface / Co-Simulation only / Model Exchange only */
#define BEGIN(fn, modes)                                         \
    qf_inst *inst = qf_begin(instance, fn, modes, QF_IFACE_ANY); \
    if (!inst) return fmi3Error
#define BEGIN_CS(fn, modes)                           \
    qf_inst *inst = qf_begin(instance, fn, modes, 0); \
    if (!inst) return fmi3Error
#define BEGIN_ME(fn, modes)                           \
    qf_inst *inst = qf_begin(instance, fn, modes, 1); \
    if (!inst) return fmi3Error

static int bad_args(qf_inst *inst, const char *fn, const void *vr, size_t nvr, const void *values, size_t nValues) {
    if (nvr > 0 && (!vr || !values)) {
        qf_log(inst, QF_ERROR, "%s: NULL %s pointer with %zu values", fn, !vr ? "valueReferences" : "values", nvr);
        return 1;
    }
    if (nValues != nvr) {
        qf_log(inst, QF_ERROR, "%s: %zu values for %zu value references (every variable is a scalar)", fn,
               nValues, nvr);
        return 1;
    }
    return 0;
}

static fmi3Status unsupported(fmi3Instance instance, const char *fn) {
    qf_inst *inst = (qf_inst *)instance;
#if QF_MODEL_EXCHANGE
    if (inst) qf_log(inst, QF_ERROR, "%s is not supported by this FMU (Co-Simulation without event mode, Model "
                     "Exchange; scalar Float64/Int32/Boolean/String variables)", fn);
#else
    if (inst) qf_log(inst, QF_ERROR, "%s is not supported by this FMU (Co-Simulation, scalar Float64/Int32/"
                     "Boolean/String variables, no event mode)", fn);
#endif
    return fmi3Error;
}

/* ------------------------------------------------------------------ inquiry, logging */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    BEGIN("fmi3SetDebugLogging", QFM_ANY);
    return to_fmi3(qf_set_debug_logging(inst, "fmi3SetDebugLogging", loggingOn, nCategories, categories));
}

/* ------------------------------------------------------------------ life cycle */

/* The part both instantiate functions share: the host record, the instance, the checks of the
 * name and the token and then `extra` (the interface's own refusal, or NULL); NULL with the
 * reason logged when refused. */
static qf_inst *instantiate3(const char *fn, fmi3String instanceName, fmi3String instantiationToken,
                             fmi3String resourcePath, fmi3Boolean loggingOn,
                             fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
                             const char *extra) {
    Host *h = (Host *)calloc(1, sizeof(Host));
    if (!h) return NULL;
    h->logger = logMessage;
    h->env = instanceEnvironment;
    /* FMI 3.0 gives a plain path ending in '/'; the layer core also accepts it */
    qf_inst *inst = qf_inst_new(instanceName, resourcePath, emit3, h, loggingOn ? 1 : 0);
    if (!inst) {
        if (logMessage) {
            char msg[96];
            snprintf(msg, sizeof msg, "%s: out of memory", fn);
            logMessage(instanceEnvironment, fmi3Error, "logStatusError", msg);
        }
        free(h);
        return NULL;
    }
    const char *why = NULL;
    if (!instanceName || !*instanceName) why = "the instance name is NULL or empty";
    else if (!instantiationToken || strcmp(instantiationToken, QF_TOKEN) != 0)
        why = "wrong instantiationToken (the binary and the modelDescription are of different builds)";
    else why = extra;
    if (why) {
        qf_log(inst, QF_ERROR, "%s: %s", fn, why);
        qf_inst_free(inst);
        free(h);
        return NULL;
    }
    return inst;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)visible;
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    const char *why = NULL;
    if (eventModeUsed) why = "eventModeUsed = true is not supported (hasEventMode=\"false\")";
    else if (earlyReturnAllowed) why = "earlyReturnAllowed = true is not supported";
    else if (nRequiredIntermediateVariables > 0) why = "intermediate variables are not supported";
    return instantiate3("fmi3InstantiateCoSimulation", instanceName, instantiationToken, resourcePath, loggingOn,
                        instanceEnvironment, logMessage, why);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
#if QF_MODEL_EXCHANGE
    (void)visible;
    qf_inst *inst = instantiate3("fmi3InstantiateModelExchange", instanceName, instantiationToken, resourcePath,
                                 loggingOn, instanceEnvironment, logMessage, NULL);
    if (!inst) return NULL;
    if (qf_layer_check_me_model(inst, "fmi3InstantiateModelExchange") != QF_OK) {
        Host *h = (Host *)inst->host;
        qf_log(inst, QF_ERROR, "fmi3InstantiateModelExchange: refused (see the message before)");
        qf_inst_free(inst);
        free(h);
        return NULL;
    }
    inst->me = 1;
    return inst;
#else
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                               "fmi3InstantiateModelExchange: this FMU supports Co-Simulation only");
    (void)instanceName;
    return NULL;
#endif
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                               "fmi3InstantiateScheduledExecution: this FMU supports Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    qf_inst *inst = (qf_inst *)instance;
    if (!inst) return;
    free(inst->host);
    qf_inst_free(inst);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    BEGIN("fmi3EnterInitializationMode", QFM_INSTANTIATED);
    char a[40], b[40];
    if (!isfinite(startTime)) {
        qf_log(inst, QF_ERROR, "fmi3EnterInitializationMode: start time %s is not finite", qf_repr(startTime, a));
        return fmi3Error;
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        qf_log(inst, QF_ERROR, "fmi3EnterInitializationMode: stop time %s is before the start time %s",
               qf_repr(stopTime, a), qf_repr(startTime, b));
        return fmi3Error;
    }
    inst->start_time = inst->time = inst->last_successful_time = startTime;
    inst->stop_defined = stopTimeDefined ? 1 : 0;
    inst->stop_time = stopTimeDefined ? stopTime : 0.0;
    inst->mode = QFM_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    BEGIN("fmi3ExitInitializationMode", QFM_INIT);
    qf_status st = qf_call_initialize(inst);
    if (st == QF_ERROR || st == QF_DISCARD || st == QF_TERMINATE) {
        inst->mode = QFM_ERROR;
        return fmi3Error;
    }
    inst->mode = QFM_STEP;
#if QF_MODEL_EXCHANGE
    if (inst->me && qf_layer_enter_initial_event_mode(inst, "fmi3ExitInitializationMode") != QF_OK)
        return fmi3Error;
#endif
    if (inst->error_logged) return fmi3Error;
    return st == QF_WARNING ? fmi3Warning : fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    BEGIN_CS("fmi3EnterStepMode", QFM_STEP);
    return fmi3OK;  /* no event mode: the instance is in step mode after initialization */
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN("fmi3Terminate", QFM_STEP | QFM_EVENT | QFM_CONT);
    inst->mode = QFM_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN("fmi3Reset", QFM_ANY);
    qf_inst_reset(inst);
    return fmi3OK;
}

/* ------------------------------------------------------------------ get / set */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    BEGIN("fmi3GetFloat64", QFM_GET);
    if (bad_args(inst, "fmi3GetFloat64", vr, nvr, values, nValues)) return fmi3Error;
    if (qf_layer_refresh(inst) != QF_OK) return fmi3Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++)
        if (qf_get_real(inst, vr[i], &values[i]) != QF_OK) st = QF_ERROR;
    return to_fmi3(st);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues) {
    BEGIN("fmi3GetInt32", QFM_GET);
    if (bad_args(inst, "fmi3GetInt32", vr, nvr, values, nValues)) return fmi3Error;
    if (qf_layer_refresh(inst) != QF_OK) return fmi3Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++) {
        int v;
        if (qf_get_integer(inst, vr[i], &v) != QF_OK) st = QF_ERROR;
        values[i] = (fmi3Int32)v;
    }
    return to_fmi3(st);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues) {
    BEGIN("fmi3GetBoolean", QFM_GET);
    if (bad_args(inst, "fmi3GetBoolean", vr, nvr, values, nValues)) return fmi3Error;
    if (qf_layer_refresh(inst) != QF_OK) return fmi3Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++) {
        int v;
        if (qf_get_boolean(inst, vr[i], &v) != QF_OK) st = QF_ERROR;
        values[i] = v ? fmi3True : fmi3False;
    }
    return to_fmi3(st);
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3String values[],
                         size_t nValues) {
    BEGIN("fmi3GetString", QFM_GET);
    if (bad_args(inst, "fmi3GetString", vr, nvr, values, nValues)) return fmi3Error;
    if (qf_layer_refresh(inst) != QF_OK) return fmi3Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++)
        if (qf_get_string(inst, vr[i], &values[i]) != QF_OK) st = QF_ERROR;
    return to_fmi3(st);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    BEGIN("fmi3SetFloat64", QFM_SET);
    if (bad_args(inst, "fmi3SetFloat64", vr, nvr, values, nValues)) return fmi3Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++)
        if (qf_set_real(inst, vr[i], values[i]) != QF_OK) st = QF_ERROR;
    return to_fmi3(st);
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues) {
    BEGIN("fmi3SetInt32", QFM_SET);
    if (bad_args(inst, "fmi3SetInt32", vr, nvr, values, nValues)) return fmi3Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++)
        if (qf_set_integer(inst, vr[i], values[i]) != QF_OK) st = QF_ERROR;
    return to_fmi3(st);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    BEGIN("fmi3SetBoolean", QFM_SET);
    if (bad_args(inst, "fmi3SetBoolean", vr, nvr, values, nValues)) return fmi3Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++)
        if (qf_set_boolean(inst, vr[i], values[i] ? 1 : 0) != QF_OK) st = QF_ERROR;
    return to_fmi3(st);
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t nValues) {
    BEGIN("fmi3SetString", QFM_SET);
    if (bad_args(inst, "fmi3SetString", vr, nvr, values, nValues)) return fmi3Error;
    qf_status st = QF_OK;
    for (size_t i = 0; i < nvr; i++)
        if (qf_set_string(inst, vr[i], values[i]) != QF_OK) st = QF_ERROR;
    return to_fmi3(st);
}

/* ------------------------------------------------------------------ FMU state (qf_layer.c) */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN("fmi3GetFMUState", QFM_ANY);
    return to_fmi3(qf_state_get(inst, "fmi3GetFMUState", FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    BEGIN("fmi3SetFMUState", QFM_ANY);
    return to_fmi3(qf_state_set(inst, "fmi3SetFMUState", FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    BEGIN("fmi3FreeFMUState", QFM_ANY);
    return to_fmi3(qf_state_free(inst, "fmi3FreeFMUState", FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    BEGIN("fmi3SerializedFMUStateSize", QFM_ANY);
    return to_fmi3(qf_state_size(inst, "fmi3SerializedFMUStateSize", FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    BEGIN("fmi3SerializeFMUState", QFM_ANY);
    return to_fmi3(qf_state_serialize(inst, "fmi3SerializeFMUState", FMUState, serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    BEGIN("fmi3DeserializeFMUState", QFM_ANY);
    return to_fmi3(qf_state_deserialize(inst, "fmi3DeserializeFMUState", serializedState, size, FMUState));
}

/* ------------------------------------------------------------------ stepping */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    BEGIN_CS("fmi3DoStep", QFM_STEP);
    char a[40], b[40];
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        qf_log(inst, QF_ERROR, "fmi3DoStep: NULL output pointer (eventHandlingNeeded, terminateSimulation, "
               "earlyReturn and lastSuccessfulTime are required)");
        return fmi3Error;
    }
    *eventHandlingNeeded = fmi3False;
    *earlyReturn = fmi3False;
    *terminateSimulation = inst->terminated ? fmi3True : fmi3False;
    *lastSuccessfulTime = inst->last_successful_time;
    if (inst->terminated) {
        qf_log(inst, QF_ERROR, "fmi3DoStep: the model asked to end the simulation at t=%s; no further steps",
               qf_repr(inst->last_successful_time, a));
        return fmi3Error;
    }
    double t = currentCommunicationPoint, h = communicationStepSize;
    if (!isfinite(t) || !isfinite(h) || !(h > 0.0)) {
        qf_log(inst, QF_ERROR, "fmi3DoStep: rejected step from t=%s with h=%s (the communication point must "
               "be finite and the step size positive and finite)", qf_repr(t, a), qf_repr(h, b));
        return fmi3Error;
    }
    qf_status st = qf_call_do_step(inst, t, h);
    switch (st) {
        case QF_OK:
        case QF_WARNING:
            inst->time = t + h;
            inst->last_successful_time = inst->time;
            inst->env.time = inst->time;
            *lastSuccessfulTime = inst->time;
            return inst->error_logged ? fmi3Error : to_fmi3(st);
        case QF_DISCARD:
            inst->last_successful_time = t;
            *lastSuccessfulTime = t;
            return fmi3Discard;
        case QF_TERMINATE:
            inst->terminated = 1;
            inst->last_successful_time = t;
            *lastSuccessfulTime = t;
            *terminateSimulation = fmi3True;
            return fmi3OK;
        case QF_ERROR:
        default:
            inst->mode = QFM_ERROR;
            return fmi3Error;
    }
}

/* ------------------------------------------------------------------ not supported
 *
 * The FMI 3.0 functions this FMU does not offer, one row each: the name and the standard's parameter
 * list (unused by design). Every one logs unsupported()'s message naming itself and returns fmi3Error. */

#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif

#define UNSUPPORTED(name, params) \
    fmi3Status name params { return unsupported(instance, #name); }

/* the getter and the setter of a type this FMU has no variables of */
#define UNSUPPORTED_TYPE(T)                                                                                   \
    UNSUPPORTED(fmi3Get##T, (fmi3Instance instance, const fmi3ValueReference valueReferences[],               \
                             size_t nValueReferences, fmi3##T values[], size_t nValues))                      \
    UNSUPPORTED(fmi3Set##T, (fmi3Instance instance, const fmi3ValueReference valueReferences[],               \
                             size_t nValueReferences, const fmi3##T values[], size_t nValues))

UNSUPPORTED_TYPE(Float32)
UNSUPPORTED_TYPE(Int8)
UNSUPPORTED_TYPE(UInt8)
UNSUPPORTED_TYPE(Int16)
UNSUPPORTED_TYPE(UInt16)
UNSUPPORTED_TYPE(UInt32)
UNSUPPORTED_TYPE(Int64)
UNSUPPORTED_TYPE(UInt64)
UNSUPPORTED(fmi3GetBinary, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                            size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues))
UNSUPPORTED(fmi3SetBinary, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                            size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[],
                            size_t nValues))
UNSUPPORTED(fmi3GetClock, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                           size_t nValueReferences, fmi3Clock values[]))
UNSUPPORTED(fmi3SetClock, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                           size_t nValueReferences, const fmi3Clock values[]))

/* dependencies, derivatives, configuration mode */
UNSUPPORTED(fmi3GetNumberOfVariableDependencies, (fmi3Instance instance, fmi3ValueReference valueReference,
                                                  size_t *nDependencies))
UNSUPPORTED(fmi3GetVariableDependencies, (fmi3Instance instance, fmi3ValueReference dependent,
                                          size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                          size_t elementIndicesOfIndependents[],
                                          fmi3DependencyKind dependencyKinds[], size_t nDependencies))
UNSUPPORTED(fmi3GetDirectionalDerivative, (fmi3Instance instance, const fmi3ValueReference unknowns[],
                                           size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                           const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                           size_t nSensitivity))
UNSUPPORTED(fmi3GetAdjointDerivative, (fmi3Instance instance, const fmi3ValueReference unknowns[],
                                       size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                       const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                       size_t nSensitivity))
UNSUPPORTED(fmi3GetOutputDerivatives, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                       size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                       size_t nValues))
UNSUPPORTED(fmi3EnterConfigurationMode, (fmi3Instance instance))
UNSUPPORTED(fmi3ExitConfigurationMode, (fmi3Instance instance))

/* clocks and scheduled execution */
UNSUPPORTED(fmi3GetIntervalDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                     size_t nValueReferences, fmi3Float64 intervals[],
                                     fmi3IntervalQualifier qualifiers[]))
UNSUPPORTED(fmi3GetIntervalFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                      size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                      fmi3IntervalQualifier qualifiers[]))
UNSUPPORTED(fmi3GetShiftDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 shifts[]))
UNSUPPORTED(fmi3GetShiftFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]))
UNSUPPORTED(fmi3SetIntervalDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                     size_t nValueReferences, const fmi3Float64 intervals[]))
UNSUPPORTED(fmi3SetIntervalFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                      size_t nValueReferences, const fmi3UInt64 counters[],
                                      const fmi3UInt64 resolutions[]))
UNSUPPORTED(fmi3SetShiftDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 shifts[]))
UNSUPPORTED(fmi3SetShiftFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]))
UNSUPPORTED(fmi3ActivateModelPartition, (fmi3Instance instance, fmi3ValueReference clockReference,
                                         fmi3Float64 activationTime))
UNSUPPORTED(fmi3EvaluateDiscreteStates, (fmi3Instance instance))

#if !QF_MODEL_EXCHANGE
/* Model Exchange: offered only by a model built with model_exchange=True (the section below) */
UNSUPPORTED(fmi3EnterEventMode, (fmi3Instance instance))
UNSUPPORTED(fmi3UpdateDiscreteStates, (fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                       fmi3Boolean *terminateSimulation,
                                       fmi3Boolean *nominalsOfContinuousStatesChanged,
                                       fmi3Boolean *valuesOfContinuousStatesChanged,
                                       fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime))
UNSUPPORTED(fmi3EnterContinuousTimeMode, (fmi3Instance instance))
UNSUPPORTED(fmi3CompletedIntegratorStep, (fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                          fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation))
UNSUPPORTED(fmi3SetTime, (fmi3Instance instance, fmi3Float64 time))
UNSUPPORTED(fmi3SetContinuousStates, (fmi3Instance instance, const fmi3Float64 continuousStates[],
                                      size_t nContinuousStates))
UNSUPPORTED(fmi3GetContinuousStateDerivatives, (fmi3Instance instance, fmi3Float64 derivatives[],
                                                size_t nContinuousStates))
UNSUPPORTED(fmi3GetEventIndicators, (fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators))
UNSUPPORTED(fmi3GetContinuousStates, (fmi3Instance instance, fmi3Float64 continuousStates[],
                                      size_t nContinuousStates))
UNSUPPORTED(fmi3GetNominalsOfContinuousStates, (fmi3Instance instance, fmi3Float64 nominals[],
                                                size_t nContinuousStates))
UNSUPPORTED(fmi3GetNumberOfEventIndicators, (fmi3Instance instance, size_t *nEventIndicators))
UNSUPPORTED(fmi3GetNumberOfContinuousStates, (fmi3Instance instance, size_t *nContinuousStates))
#endif

#undef UNSUPPORTED_TYPE
#undef UNSUPPORTED
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif


/* ------------------------------------------------------------------ Model Exchange */

#if QF_MODEL_EXCHANGE

#define ME_EVAL_MODES (QFM_EVENT | QFM_CONT | QFM_TERMINATED | QFM_ERROR)

static fmi3Status me_status(qf_status st) {
    switch (st) {
        case QF_OK: return fmi3OK;
        case QF_WARNING: return fmi3Warning;
        case QF_TERMINATE: return fmi3OK;  /* terminateSimulation = fmi3True */
        default: return fmi3Error;
    }
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    BEGIN_ME("fmi3EnterEventMode", QFM_CONT);
    qf_layer_enter_event_mode(inst);
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    BEGIN_ME("fmi3UpdateDiscreteStates", QFM_EVENT);
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime) {
        qf_log(inst, QF_ERROR, "fmi3UpdateDiscreteStates: NULL output pointer (discreteStatesNeedUpdate, "
               "terminateSimulation, nominalsOfContinuousStatesChanged, valuesOfContinuousStatesChanged, "
               "nextEventTimeDefined and nextEventTime are required)");
        return fmi3Error;
    }
    qf_me_event_info ev;
    qf_status st = qf_layer_event_update(inst, "fmi3UpdateDiscreteStates", &ev);
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = ev.terminate ? fmi3True : fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = ev.states_changed ? fmi3True : fmi3False;
    *nextEventTimeDefined = ev.next_time_defined ? fmi3True : fmi3False;
    *nextEventTime = ev.next_time_defined ? ev.next_time : 0.0;
    return me_status(st);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    BEGIN_ME("fmi3EnterContinuousTimeMode", QFM_EVENT);
    char a[40];
    fmi3Status ret = fmi3OK;
    if (inst->event_pending) {  /* the host skipped fmi3UpdateDiscreteStates: handle the event here */
        qf_me_event_info ev;
        qf_status st = qf_layer_event_update(inst, "fmi3EnterContinuousTimeMode", &ev);
        if (st == QF_ERROR) return fmi3Error;
        if (ev.terminate || ev.next_time_defined) {
            qf_log(inst, QF_WARNING, "fmi3EnterContinuousTimeMode: fmi3UpdateDiscreteStates was not called in this "
                   "event mode; the FMU handled the event itself, and the host missed %s",
                   ev.terminate ? "the request to end the simulation" : "the next time event");
            if (ev.next_time_defined) qf_log(inst, QF_WARNING, "fmi3EnterContinuousTimeMode: the missed next time "
                                             "event is at t=%s", qf_repr(ev.next_time, a));
            ret = fmi3Warning;
        }
    }
    if (inst->terminated) {
        qf_log(inst, QF_ERROR, "fmi3EnterContinuousTimeMode: the model asked to end the simulation at t=%s "
               "(terminateSimulation); call fmi3Terminate", qf_repr(inst->last_successful_time, a));
        return fmi3Error;
    }
    inst->mode = QFM_CONT;
    return ret;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    BEGIN_ME("fmi3CompletedIntegratorStep", QFM_CONT);
    if (!enterEventMode || !terminateSimulation) {
        qf_log(inst, QF_ERROR, "fmi3CompletedIntegratorStep: NULL %s pointer",
               !enterEventMode ? "enterEventMode" : "terminateSimulation");
        return fmi3Error;
    }
    int enter = 0, term = 0;
    qf_status st = qf_layer_completed_step(inst, "fmi3CompletedIntegratorStep", &enter, &term);
    *enterEventMode = enter ? fmi3True : fmi3False;
    *terminateSimulation = term ? fmi3True : fmi3False;
    return me_status(st);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    BEGIN_ME("fmi3SetTime", QFM_EVENT | QFM_CONT);
    return qf_layer_set_time(inst, "fmi3SetTime", time) == QF_OK ? fmi3OK : fmi3Error;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    BEGIN_ME("fmi3SetContinuousStates", QFM_EVENT | QFM_CONT);
    return qf_layer_set_states(inst, "fmi3SetContinuousStates", continuousStates, nContinuousStates) == QF_OK
               ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    BEGIN_ME("fmi3GetContinuousStateDerivatives", ME_EVAL_MODES);
    return qf_layer_get_derivatives(inst, "fmi3GetContinuousStateDerivatives", derivatives, nContinuousStates) ==
                   QF_OK ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    BEGIN_ME("fmi3GetEventIndicators", ME_EVAL_MODES);
    return qf_layer_get_indicators(inst, "fmi3GetEventIndicators", eventIndicators, nEventIndicators) == QF_OK
               ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    BEGIN_ME("fmi3GetContinuousStates", ME_EVAL_MODES);
    return qf_layer_get_states(inst, "fmi3GetContinuousStates", continuousStates, nContinuousStates) == QF_OK
               ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    BEGIN_ME("fmi3GetNominalsOfContinuousStates", QFM_ANY);
    return qf_layer_get_nominals(inst, "fmi3GetNominalsOfContinuousStates", nominals, nContinuousStates) == QF_OK
               ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    BEGIN_ME("fmi3GetNumberOfEventIndicators", QFM_ANY);
    if (!nEventIndicators) {
        qf_log(inst, QF_ERROR, "fmi3GetNumberOfEventIndicators: NULL nEventIndicators pointer");
        return fmi3Error;
    }
    *nEventIndicators = QF_NZ;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    BEGIN_ME("fmi3GetNumberOfContinuousStates", QFM_ANY);
    if (!nContinuousStates) {
        qf_log(inst, QF_ERROR, "fmi3GetNumberOfContinuousStates: NULL nContinuousStates pointer");
        return fmi3Error;
    }
    *nContinuousStates = QF_NX;
    return fmi3OK;
}

#endif
