/*
 * Test FMU (FMI 3.0 co-simulation, C): every kind of variable the master
 * meets in an FMI 3.0 FMU - scalars, Float64 arrays (1-D, 2-D, and one
 * whose size is a structural parameter), Float32, Int32 and Boolean arrays,
 * a Binary, two clocks and a clocked variable.  The value references and
 * sizes are those of modelDescription.xml beside this file.
 *
 * After every set, at the end of initialization and after every step
 * (t = the time reached, k = steps taken):
 *   x_out        = 3 x_in + t
 *   y_vec[i]     = 2 u_vec[i] + (i + 1) + t                 i = 0..2
 *   y_mat[r][c]  = u_mat[r][c] + 10 (r + 1) + (c + 1) + t   2 x 3, row-major
 *   y_sp[i]      = u_sp[i] + 0.5                            n_s = 4 elements
 *   y_f32[i]     = u_f32[i] + 0.25f
 *   y_i32[i]     = u_i32[i] + (i + 1) + k
 *   y_bool[i]    = !u_bool[i]
 *   y_bin        = every byte of u_bin XOR 0x5A, then one byte k mod 256
 *   ticks        = k (clocked by clk_in; never connected in the tests)
 *
 * Every get/set checks that nValues is the number of values its value
 * references hold (an array counts all its elements) and fails otherwise.
 * The FMI functions not defined here are generated as stubs returning
 * fmi3Error by the build (tests/fmu_fixtures/fmi3_types/build_fmi3_types.py).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define N_S 4      /* start of the structural parameter n_s */
#define BIN_MAX 64 /* maxSize of u_bin */

enum { VR_N_S = 1, VR_X_IN = 10, VR_X_OUT = 11, VR_U_VEC = 20, VR_Y_VEC = 21, VR_U_MAT = 22, VR_Y_MAT = 23,
       VR_U_SP = 24, VR_Y_SP = 25, VR_U_F32 = 30, VR_Y_F32 = 31, VR_U_I32 = 40, VR_Y_I32 = 41, VR_U_BOOL = 50,
       VR_Y_BOOL = 51, VR_U_BIN = 60, VR_Y_BIN = 61, VR_CLK_IN = 70, VR_CLK_OUT = 71, VR_TICKS = 72 };

typedef struct {
    double time;
    long k;
    double x_in, x_out, u_vec[3], y_vec[3], u_mat[6], y_mat[6], u_sp[N_S], y_sp[N_S];
    float u_f32[2], y_f32[2];
    int32_t u_i32[4], y_i32[4], ticks;
    bool u_bool[2], y_bool[2];
    uint8_t u_bin[BIN_MAX], y_bin[BIN_MAX + 1];
    size_t n_u_bin, n_y_bin;
    fmi3LogMessageCallback log;
    fmi3InstanceEnvironment env;
} Model;

static void outputs(Model *m) {
    double t = m->time;
    m->x_out = 3.0 * m->x_in + t;
    for (int i = 0; i < 3; i++) m->y_vec[i] = 2.0 * m->u_vec[i] + (i + 1) + t;
    for (int r = 0; r < 2; r++)
        for (int c = 0; c < 3; c++) m->y_mat[3 * r + c] = m->u_mat[3 * r + c] + 10.0 * (r + 1) + (c + 1) + t;
    for (int i = 0; i < N_S; i++) m->y_sp[i] = m->u_sp[i] + 0.5;
    for (int i = 0; i < 2; i++) m->y_f32[i] = m->u_f32[i] + 0.25f;
    for (int i = 0; i < 4; i++) m->y_i32[i] = m->u_i32[i] + (i + 1) + (int32_t)m->k;
    for (int i = 0; i < 2; i++) m->y_bool[i] = !m->u_bool[i];
    for (size_t i = 0; i < m->n_u_bin; i++) m->y_bin[i] = m->u_bin[i] ^ 0x5A;
    m->y_bin[m->n_u_bin] = (uint8_t)(m->k & 0xFF);
    m->n_y_bin = m->n_u_bin + 1;
    m->ticks = (int32_t)m->k;
}

static fmi3Status fail(Model *m, const char *what, fmi3ValueReference vr) {
    char msg[160];
    snprintf(msg, sizeof msg, "%s (value reference %u)", what, vr);
    if (m->log) m->log(m->env, fmi3Error, "logStatusError", msg);
    return fmi3Error;
}

/* where the values of vr of one type live: pointer and count (NULL: not of this type) */
static double *f64_of(Model *m, fmi3ValueReference vr, size_t *n, int settable) {
    struct { fmi3ValueReference vr; double *p; size_t n; int in; } t[] = {
        {0, &m->time, 1, 0}, {VR_X_IN, &m->x_in, 1, 1}, {VR_X_OUT, &m->x_out, 1, 0},
        {VR_U_VEC, m->u_vec, 3, 1}, {VR_Y_VEC, m->y_vec, 3, 0}, {VR_U_MAT, m->u_mat, 6, 1},
        {VR_Y_MAT, m->y_mat, 6, 0}, {VR_U_SP, m->u_sp, N_S, 1}, {VR_Y_SP, m->y_sp, N_S, 0}};
    for (size_t i = 0; i < sizeof t / sizeof t[0]; i++)
        if (t[i].vr == vr && (t[i].in || !settable)) { *n = t[i].n; return t[i].p; }
    return NULL;
}

static float *f32_of(Model *m, fmi3ValueReference vr, size_t *n, int settable) {
    *n = 2;
    if (vr == VR_U_F32) return m->u_f32;
    return vr == VR_Y_F32 && !settable ? m->y_f32 : NULL;
}

static int32_t *i32_of(Model *m, fmi3ValueReference vr, size_t *n, int settable) {
    *n = 4;
    if (vr == VR_U_I32) return m->u_i32;
    if (vr == VR_Y_I32 && !settable) return m->y_i32;
    *n = 1;
    return vr == VR_TICKS && !settable ? &m->ticks : NULL;
}

static bool *bool_of(Model *m, fmi3ValueReference vr, size_t *n, int settable) {
    *n = 2;
    if (vr == VR_U_BOOL) return m->u_bool;
    return vr == VR_Y_BOOL && !settable ? m->y_bool : NULL;
}

/* get/set of one type over its table: nValues must be the number of values of the references */
#define ACCESS(Name, ctype, of)                                                                          \
    fmi3Status fmi3Get##Name(fmi3Instance inst, const fmi3ValueReference vr[], size_t nvr, ctype v[],      \
                             size_t nv) {                                                              \
        Model *m = (Model *)inst;                                                                      \
        size_t pos = 0, n;                                                                             \
        for (size_t i = 0; i < nvr; i++) {                                                             \
            ctype *p = of(m, vr[i], &n, 0);                                                            \
            if (!p) return fail(m, "fmi3Get" #Name ": no such variable", vr[i]);                       \
            if (pos + n > nv) return fail(m, "fmi3Get" #Name ": nValues too small", vr[i]);            \
            memcpy(v + pos, p, n * sizeof(ctype));                                                     \
            pos += n;                                                                                  \
        }                                                                                              \
        return pos == nv ? fmi3OK : fail(m, "fmi3Get" #Name ": nValues too large", nv);                \
    }                                                                                                  \
    fmi3Status fmi3Set##Name(fmi3Instance inst, const fmi3ValueReference vr[], size_t nvr, const ctype v[], \
                             size_t nv) {                                                              \
        Model *m = (Model *)inst;                                                                      \
        size_t pos = 0, n;                                                                             \
        for (size_t i = 0; i < nvr; i++) {                                                             \
            ctype *p = of(m, vr[i], &n, 1);                                                            \
            if (!p) return fail(m, "fmi3Set" #Name ": no such input", vr[i]);                          \
            if (pos + n > nv) return fail(m, "fmi3Set" #Name ": nValues too small", vr[i]);            \
            memcpy(p, v + pos, n * sizeof(ctype));                                                     \
            pos += n;                                                                                  \
        }                                                                                              \
        if (pos != nv) return fail(m, "fmi3Set" #Name ": nValues too large", nv);                      \
        outputs(m);                                                                                    \
        return fmi3OK;                                                                                 \
    }

ACCESS(Float64, fmi3Float64, f64_of)
ACCESS(Float32, fmi3Float32, f32_of)
ACCESS(Int32, fmi3Int32, i32_of)
ACCESS(Boolean, fmi3Boolean, bool_of)

fmi3Status fmi3GetUInt64(fmi3Instance inst, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 v[],
                         size_t nv) {
    Model *m = (Model *)inst;
    if (nvr != nv) return fail(m, "fmi3GetUInt64: nValues != nValueReferences", (fmi3ValueReference)nv);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_N_S) return fail(m, "fmi3GetUInt64: no such variable", vr[i]);
        v[i] = N_S;
    }
    return fmi3OK;
}

fmi3Status fmi3GetBinary(fmi3Instance inst, const fmi3ValueReference vr[], size_t nvr, size_t sizes[],
                         fmi3Binary v[], size_t nv) {
    Model *m = (Model *)inst;
    if (nvr != nv) return fail(m, "fmi3GetBinary: nValues != nValueReferences", (fmi3ValueReference)nv);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == VR_U_BIN) { v[i] = m->u_bin; sizes[i] = m->n_u_bin; }
        else if (vr[i] == VR_Y_BIN) { v[i] = m->y_bin; sizes[i] = m->n_y_bin; }
        else return fail(m, "fmi3GetBinary: no such variable", vr[i]);
    }
    return fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance inst, const fmi3ValueReference vr[], size_t nvr, const size_t sizes[],
                         const fmi3Binary v[], size_t nv) {
    Model *m = (Model *)inst;
    if (nvr != nv) return fail(m, "fmi3SetBinary: nValues != nValueReferences", (fmi3ValueReference)nv);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_U_BIN) return fail(m, "fmi3SetBinary: no such input", vr[i]);
        if (sizes[i] > BIN_MAX) return fail(m, "fmi3SetBinary: value longer than maxSize", vr[i]);
        if (sizes[i] && !v[i]) return fail(m, "fmi3SetBinary: NULL value", vr[i]);
        if (sizes[i]) memcpy(m->u_bin, v[i], sizes[i]);
        m->n_u_bin = sizes[i];
    }
    outputs(m);
    return fmi3OK;
}

/* the state after instantiation: the start values of modelDescription.xml */
static void start(Model *m) {
    fmi3LogMessageCallback log = m->log;
    fmi3InstanceEnvironment env = m->env;
    memset(m, 0, sizeof(Model));
    m->log = log;
    m->env = env;
    for (int i = 0; i < 3; i++) m->u_vec[i] = i + 1;
    m->u_f32[0] = 0.5f; m->u_f32[1] = 1.5f;
    m->u_bool[1] = true;
    m->u_bin[0] = 0x01; m->u_bin[1] = 0x02; m->u_bin[2] = 0xFF;
    m->n_u_bin = 3;
    outputs(m);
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
    m->log = logMessage;
    m->env = instanceEnvironment;
    start(m);
    return m;
}

fmi3Status fmi3Reset(fmi3Instance instance) { start((Model *)instance); return fmi3OK; }

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    ((Model *)instance)->time = startTime;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) { outputs((Model *)instance); return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance instance) { (void)instance; return fmi3OK; }
const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)instance; (void)loggingOn; (void)nCategories; (void)categories;
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    Model *m = (Model *)instance;
    (void)noSetFMUStatePriorToCurrentPoint;
    *eventHandlingNeeded = fmi3False;
    *earlyReturn = fmi3False;
    *terminateSimulation = fmi3False;
    m->time = currentCommunicationPoint + communicationStepSize;
    m->k += 1;
    *lastSuccessfulTime = m->time;
    outputs(m);
    return fmi3OK;
}
