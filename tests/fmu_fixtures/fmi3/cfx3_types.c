/*
 * Test FMU (FMI 3.0 co-simulation, C): one input and one output of every
 * scalar type, y_T = u_T + 1 (Boolean: not u, String: u + "!"), each output
 * declared to depend on its input only; output t = time after the step.
 *
 * Requested termination: a step that reaches end_time (parameter) sets
 * terminateSimulation; with end_discard = true that step returns fmi3Discard
 * (not done), else fmi3OK (done).  FMU state: a copy of the instance.
 *
 * Built by tests/test_cosim_fmi3.py against fmpy's FMI 3.0 headers; the FMI
 * functions the test does not need are generated as stubs returning
 * fmi3Error (fmpy looks up every FMI 3.0 symbol).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

/* value references (the test writes the same numbers into modelDescription.xml) */
enum { VR_END_TIME = 1, VR_END_DISCARD = 2, VR_T = 3, VR_U = 10, VR_Y = 30 };
enum { T_F32, T_F64, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_I64, T_U64, T_BOOL, T_STR, N_TYPES };
#define STR_LEN 256

typedef struct {
    double end_time;
    int end_discard;
    double time;
    float f32[2];
    double f64[2];
    int8_t i8[2];
    uint8_t u8[2];
    int16_t i16[2];
    uint16_t u16[2];
    int32_t i32[2];
    uint32_t u32[2];
    int64_t i64[2];
    uint64_t u64[2];
    bool b[2];
    char s[2][STR_LEN]; /* [0] input, [1] output */
    const char *s_out;
    fmi3LogMessageCallback log;
    fmi3InstanceEnvironment env;
} Model;

static void outputs(Model *m) {
    m->f32[1] = m->f32[0] + 1.0f;
    m->f64[1] = m->f64[0] + 1.0;
    m->i8[1] = (int8_t)(m->i8[0] + 1);
    m->u8[1] = (uint8_t)(m->u8[0] + 1);
    m->i16[1] = (int16_t)(m->i16[0] + 1);
    m->u16[1] = (uint16_t)(m->u16[0] + 1);
    m->i32[1] = m->i32[0] + 1;
    m->u32[1] = m->u32[0] + 1;
    m->i64[1] = m->i64[0] + 1;
    m->u64[1] = m->u64[0] + 1;
    m->b[1] = !m->b[0];
    snprintf(m->s[1], STR_LEN, "%.*s!", STR_LEN - 2, m->s[0]);
}

static fmi3Status bad_vr(Model *m, fmi3ValueReference vr, const char *what) {
    char msg[128];
    snprintf(msg, sizeof msg, "no %s variable with value reference %u", what, vr);
    if (m->log) m->log(m->env, fmi3Error, "logStatusError", msg);
    return fmi3Error;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)eventModeUsed; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    Model *m = (Model *)calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->end_time = 1e300;
    m->log = logMessage;
    m->env = instanceEnvironment;
    outputs(m);
    return m;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    ((Model *)instance)->time = startTime;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) { outputs((Model *)instance); return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance instance) { (void)instance; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance instance) { (void)instance; return fmi3Error; }
const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)instance; (void)loggingOn; (void)nCategories; (void)categories;
    return fmi3OK;
}

/* get/set of one type: inputs at VR_U + T, outputs at VR_Y + T */
#define ACCESSORS(Name, ctype, T, field)                                                                   \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, ctype v[],     \
                             size_t nv) {                                                                \
        Model *m = (Model *)instance;                                                                    \
        (void)nv;                                                                                        \
        for (size_t i = 0; i < nvr; i++) {                                                               \
            if (vr[i] == VR_U + T) v[i] = m->field[0];                                                   \
            else if (vr[i] == VR_Y + T) v[i] = m->field[1];                                              \
            else if (!extra_get_##field(m, vr[i], &v[i])) return bad_vr(m, vr[i], #Name);                \
        }                                                                                                \
        return fmi3OK;                                                                                   \
    }                                                                                                    \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const ctype v[], \
                             size_t nv) {                                                                \
        Model *m = (Model *)instance;                                                                    \
        (void)nv;                                                                                        \
        for (size_t i = 0; i < nvr; i++) {                                                               \
            if (vr[i] == VR_U + T) m->field[0] = v[i];                                                   \
            else if (!extra_set_##field(m, vr[i], v[i])) return bad_vr(m, vr[i], #Name);                 \
        }                                                                                                \
        outputs(m);                                                                                      \
        return fmi3OK;                                                                                   \
    }

#define NO_EXTRA(field, ctype)                                                                            \
    static int extra_get_##field(Model *m, fmi3ValueReference vr, ctype *v) { (void)m; (void)vr; (void)v; return 0; } \
    static int extra_set_##field(Model *m, fmi3ValueReference vr, ctype v) { (void)m; (void)vr; (void)v; return 0; }

static int extra_get_f64(Model *m, fmi3ValueReference vr, double *v) {
    if (vr == VR_T) { *v = m->time; return 1; }
    if (vr == VR_END_TIME) { *v = m->end_time; return 1; }
    return 0;
}
static int extra_set_f64(Model *m, fmi3ValueReference vr, double v) {
    if (vr == VR_END_TIME) { m->end_time = v; return 1; }
    return 0;
}
static int extra_get_b(Model *m, fmi3ValueReference vr, bool *v) {
    if (vr == VR_END_DISCARD) { *v = m->end_discard; return 1; }
    return 0;
}
static int extra_set_b(Model *m, fmi3ValueReference vr, bool v) {
    if (vr == VR_END_DISCARD) { m->end_discard = v; return 1; }
    return 0;
}
NO_EXTRA(f32, float)
NO_EXTRA(i8, int8_t)
NO_EXTRA(u8, uint8_t)
NO_EXTRA(i16, int16_t)
NO_EXTRA(u16, uint16_t)
NO_EXTRA(i32, int32_t)
NO_EXTRA(u32, uint32_t)
NO_EXTRA(i64, int64_t)
NO_EXTRA(u64, uint64_t)

ACCESSORS(Float32, fmi3Float32, T_F32, f32)
ACCESSORS(Float64, fmi3Float64, T_F64, f64)
ACCESSORS(Int8, fmi3Int8, T_I8, i8)
ACCESSORS(UInt8, fmi3UInt8, T_U8, u8)
ACCESSORS(Int16, fmi3Int16, T_I16, i16)
ACCESSORS(UInt16, fmi3UInt16, T_U16, u16)
ACCESSORS(Int32, fmi3Int32, T_I32, i32)
ACCESSORS(UInt32, fmi3UInt32, T_U32, u32)
ACCESSORS(Int64, fmi3Int64, T_I64, i64)
ACCESSORS(UInt64, fmi3UInt64, T_U64, u64)
ACCESSORS(Boolean, fmi3Boolean, T_BOOL, b)

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3String v[],
                         size_t nv) {
    Model *m = (Model *)instance;
    (void)nv;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == VR_U + T_STR) v[i] = m->s[0];
        else if (vr[i] == VR_Y + T_STR) v[i] = m->s[1];
        else return bad_vr(m, vr[i], "String");
    }
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3String v[],
                         size_t nv) {
    Model *m = (Model *)instance;
    (void)nv;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_U + T_STR) return bad_vr(m, vr[i], "String");
        snprintf(m->s[0], STR_LEN, "%s", v[i] ? v[i] : "");
    }
    outputs(m);
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    Model *m = (Model *)instance;
    (void)noSetFMUStatePriorToCurrentPoint;
    double t1 = currentCommunicationPoint + communicationStepSize;
    *eventHandlingNeeded = fmi3False;
    *earlyReturn = fmi3False;
    *terminateSimulation = t1 >= m->end_time - 1e-9;
    if (*terminateSimulation && m->end_discard) {
        *lastSuccessfulTime = currentCommunicationPoint;
        if (m->log) m->log(m->env, fmi3OK, "logEvents", "end_time reached: asking to terminate");
        return fmi3Discard;
    }
    m->time = t1;
    *lastSuccessfulTime = t1;
    outputs(m);
    return fmi3OK;
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state) {
    Model *copy = (Model *)malloc(sizeof(Model));
    if (!copy) return fmi3Error;
    memcpy(copy, instance, sizeof(Model));
    *state = copy;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state) {
    if (!state) return fmi3Error;
    memcpy(instance, state, sizeof(Model));
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state) {
    (void)instance;
    free(*state);
    *state = NULL;
    return fmi3OK;
}
