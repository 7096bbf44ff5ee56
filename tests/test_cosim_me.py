"""Model Exchange import of the master (cosim.me): an ME component is
integrated by the master with CVode between communication points, with
time, state and step events, terminateSimulation, held inputs (a changed
input is an event), rollback, and the interface chosen per component in the
API, the system file and the command line.

Test FMUs
---------
* MbBall (``masterbench/cases/state_event``): a bouncing ball, Model
  Exchange and an exact Co-Simulation in one native FMU, FMI 2.0 and 3.0;
  closed-form impact times and heights.
* MeProbe (C source below, compiled here with the system C compiler against
  fmpy's headers, FMI 2.0 and 3.0, Model Exchange only): x' = a + u with a
  state event (reset or terminate), periodic time events, a terminating time
  event and a step event from completedIntegratorStep, and counters of all.
* the masterbench's CS FMUs (MbRamp y = t, MbMass with a discard window).
* the plants QuadrotorTestbed and Quadrotor6DOF of the session's build
  (``fmus/native``, ``fmus/fmi3``; tests/conftest.py fmu_dir): every shipped system
  file runs with ``interface={"plant": "me"}`` and equals its Co-Simulation run
  (tolerance derived at the end of this file; the runs in a process pool).

Tolerances used against the ball's closed form: the master's default CVode
tolerance is rtol = 1e-8 with atol = 1e-8 * nominal (1 m); measured, the
height error at communication points is 5e-8 m and the impact time errors
are 5e-8 m / impact speed; the tests allow 1e-6 m (a factor 20).
"""
from __future__ import annotations

import inspect
import math
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import (Component, Connection, FmuCallError, MeOptions, Simulation, StepControl, System,
                   SystemValidationError, read_ssd, read_ssp, simulate, write_ssd, write_ssp)
from cosim.fmuinfo import fmu_info

ROOT = Path(__file__).resolve().parent.parent
SYSTEMS = ROOT / "systems"
pytestmark = pytest.mark.filterwarnings("ignore::cosim.UnconnectedInputWarning")

#: height error bound against the closed form [m] (measured 5e-8 at the default rtol 1e-8)
BALL_TOL = 1e-6
H0, G, E, V_MIN = 1.0, 9.81, 0.5, 1e-3

#: the probe model (FMI 2.0, or FMI 3.0 with -DPROBE_FMI3)
PROBE_C = r"""/* MeProbe: a Model Exchange test model of cosim (tests/test_cosim_me.py), FMI 2.0 or 3.0
 * (-DPROBE_FMI3).  x' = a + u (input u held by the master); y = 2 u (direct feedthrough);
 * state event x = x_thr: x := x_reset, or the FMU asks to terminate (term_on_state);
 * time events every `period` (counted in n_time) and at t_term (terminateSimulation);
 * completedIntegratorStep asks for a step event at the first step ending at or after
 * t_step (counted in n_step); n_events counts event iterations, last_event their time. */
#include <stdlib.h>
#include <string.h>
#include <stdio.h>
#include <math.h>

enum { VR_A, VR_X0, VR_THR, VR_RESET, VR_PERIOD, VR_TSTEP, VR_TTERM, VR_U, VR_X, VR_DX, VR_Y,
       VR_NTIME, VR_NSTATE, VR_NSTEP, VR_NEVENTS, VR_LASTEV, VR_Z, NVR };
#define VR_TERMSTATE 100

typedef struct {
    double r[NVR];
    int term_on_state, k_period, step_done, mode; /* mode: 0 instantiated, 1 init, 2 event, 3 continuous */
    double time;
    void *logger, *env;
    char name[64];
} M;

static double next_period(const M *m) { return m->r[VR_PERIOD] > 0 ? m->k_period * m->r[VR_PERIOD] : INFINITY; }
static void defaults(M *m) {
    m->r[VR_A] = 1.0; m->r[VR_THR] = 1e300; m->r[VR_TSTEP] = 1e300; m->r[VR_TTERM] = 1e300; m->r[VR_LASTEV] = -1.0;
}
static void outputs(M *m) {
    m->r[VR_DX] = m->r[VR_A] + m->r[VR_U]; m->r[VR_Y] = 2.0 * m->r[VR_U]; m->r[VR_Z] = m->r[VR_X] - m->r[VR_THR];
}
static void exit_init(M *m) {
    m->r[VR_X] = m->r[VR_X0]; m->mode = 2;
    m->k_period = 0;
    while (m->r[VR_PERIOD] > 0 && next_period(m) <= m->time + 1e-12) m->k_period++;
}
/* one event iteration at m->time */
static void event(M *m, int *terminate, int *values_changed, int *next_defined, double *next_time) {
    *terminate = 0; *values_changed = 0;
    m->r[VR_NEVENTS] += 1; m->r[VR_LASTEV] = m->time;
    if (m->time >= m->r[VR_TTERM] - 1e-12) *terminate = 1;
    while (m->r[VR_PERIOD] > 0 && m->time >= next_period(m) - 1e-12) { m->r[VR_NTIME] += 1; m->k_period++; }
    if (m->r[VR_X] >= m->r[VR_THR] - 1e-12 * (1 + fabs(m->r[VR_THR]))) {
        m->r[VR_NSTATE] += 1;
        if (m->term_on_state) *terminate = 1;
        else { m->r[VR_X] = m->r[VR_RESET]; *values_changed = 1; }
    }
    double tn = next_period(m);
    if (m->r[VR_TTERM] > m->time + 1e-12 && m->r[VR_TTERM] < tn) tn = m->r[VR_TTERM];
    *next_defined = tn < 1e299; *next_time = *next_defined ? tn : 0.0;
    outputs(m);
}
static int completed(M *m) {
    if (!m->step_done && m->time >= m->r[VR_TSTEP]) { m->step_done = 1; m->r[VR_NSTEP] += 1; return 1; }
    return 0;
}
static int get_real(M *m, const unsigned int vr[], size_t n, double v[]) {
    outputs(m);
    for (size_t i = 0; i < n; i++) { if (vr[i] >= NVR) return 0; v[i] = m->r[vr[i]]; }
    return 1;
}
static int set_real(M *m, const unsigned int vr[], size_t n, const double v[]) {
    for (size_t i = 0; i < n; i++) { if (vr[i] >= NVR) return 0; m->r[vr[i]] = v[i]; }
    return 1;
}

#ifndef PROBE_FMI3
#include "fmi2Functions.h"
#define OK(c) ((c) ? fmi2OK : fmi2Error)
const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean l, size_t n, const fmi2String cat[]) { return fmi2OK; }
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type t, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean vis, fmi2Boolean log) {
    if (t != fmi2ModelExchange) return NULL;
    M *m = calloc(1, sizeof(M)); defaults(m); snprintf(m->name, sizeof m->name, "%s", name); return m;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1) {
    ((M*)c)->time = t0; return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { ((M*)c)->mode = 1; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { exit_init(c); return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) { return OK(get_real(c, vr, n, v)); }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) { return OK(set_real(c, vr, n, v)); }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { return OK(n == 0); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { return OK(n == 0); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != VR_TERMSTATE) return fmi2Error; v[i] = ((M*)c)->term_on_state; } return fmi2OK; }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != VR_TERMSTATE) return fmi2Error; ((M*)c)->term_on_state = v[i] != 0; } return fmi2OK; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { return OK(n == 0); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { return OK(n == 0); }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { M *k = malloc(sizeof(M)); memcpy(k, c, sizeof(M)); *s = k; return fmi2OK; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { int mode = ((M*)c)->mode; memcpy(c, s, sizeof(M)); ((M*)c)->mode = mode; return fmi2OK; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { free(*s); *s = NULL; return fmi2OK; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { *n = sizeof(M); return fmi2OK; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { memcpy(b, s, sizeof(M)); return fmi2OK; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    M *k = malloc(sizeof(M)); memcpy(k, b, sizeof(M)); *s = k; return fmi2OK; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
    const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) { return fmi2Error; }
fmi2Status fmi2EnterEventMode(fmi2Component c) { ((M*)c)->mode = 2; return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *ev) {
    int term, changed, defined; double next;
    event(c, &term, &changed, &defined, &next);
    ev->newDiscreteStatesNeeded = fmi2False; ev->terminateSimulation = term; ev->nominalsOfContinuousStatesChanged = fmi2False;
    ev->valuesOfContinuousStatesChanged = changed; ev->nextEventTimeDefined = defined; ev->nextEventTime = next;
    return fmi2OK; }
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { ((M*)c)->mode = 3; return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean nsp, fmi2Boolean *enter, fmi2Boolean *term) {
    *term = fmi2False; *enter = completed(c); return fmi2OK; }
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((M*)c)->time = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) { if (n != 1) return fmi2Error; ((M*)c)->r[VR_X] = x[0]; return fmi2OK; }
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) { if (n != 1) return fmi2Error; outputs(c); dx[0] = ((M*)c)->r[VR_DX]; return fmi2OK; }
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) { if (n != 1) return fmi2Error; outputs(c); z[0] = ((M*)c)->r[VR_Z]; return fmi2OK; }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) { if (n != 1) return fmi2Error; x[0] = ((M*)c)->r[VR_X]; return fmi2OK; }
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) { if (n != 1) return fmi2Error; x[0] = 1.0; return fmi2OK; }
#else
#include "fmi3Functions.h"
#define OK(c) ((c) ? fmi3OK : fmi3Error)
const char* fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean l, size_t n, const fmi3String cat[]) { return fmi3OK; }
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean vis,
                                          fmi3Boolean log, fmi3InstanceEnvironment env, fmi3LogMessageCallback cb) {
    M *m = calloc(1, sizeof(M)); defaults(m); snprintf(m->name, sizeof m->name, "%s", name); return m;
}
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 t0, fmi3Boolean sd, fmi3Float64 t1) {
    ((M*)c)->time = t0; ((M*)c)->mode = 1; return fmi3OK; }
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { exit_init(c); return fmi3OK; }
fmi3Status fmi3EnterEventMode(fmi3Instance c) { ((M*)c)->mode = 2; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { return fmi3OK; }
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) { return OK(get_real(c, vr, n, v)); }
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) { return OK(set_real(c, vr, n, v)); }
fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Boolean v[], size_t nv) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != VR_TERMSTATE) return fmi3Error; v[i] = ((M*)c)->term_on_state; } return fmi3OK; }
fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Boolean v[], size_t nv) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != VR_TERMSTATE) return fmi3Error; ((M*)c)->term_on_state = v[i]; } return fmi3OK; }
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *s) { M *k = malloc(sizeof(M)); memcpy(k, c, sizeof(M)); *s = k; return fmi3OK; }
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState s) { int mode = ((M*)c)->mode; memcpy(c, s, sizeof(M)); ((M*)c)->mode = mode; return fmi3OK; }
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *s) { free(*s); *s = NULL; return fmi3OK; }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *needed, fmi3Boolean *terminate, fmi3Boolean *nominals,
                                    fmi3Boolean *values, fmi3Boolean *defined, fmi3Float64 *next) {
    int term, changed, def;
    event(c, &term, &changed, &def, next);
    *needed = 0; *terminate = term; *nominals = 0; *values = changed; *defined = def; return fmi3OK; }
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { ((M*)c)->mode = 3; return fmi3OK; }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean nsp, fmi3Boolean *enter, fmi3Boolean *term) {
    *term = 0; *enter = completed(c); return fmi3OK; }
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) { ((M*)c)->time = t; return fmi3OK; }
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) { if (n != 1) return fmi3Error; ((M*)c)->r[VR_X] = x[0]; return fmi3OK; }
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t n) { if (n != 1) return fmi3Error; outputs(c); dx[0] = ((M*)c)->r[VR_DX]; return fmi3OK; }
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n) { if (n != 1) return fmi3Error; outputs(c); z[0] = ((M*)c)->r[VR_Z]; return fmi3OK; }
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) { if (n != 1) return fmi3Error; x[0] = ((M*)c)->r[VR_X]; return fmi3OK; }
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) { if (n != 1) return fmi3Error; x[0] = 1.0; return fmi3OK; }
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) { *n = 1; return fmi3OK; }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) { *n = 1; return fmi3OK; }
#endif
"""

# --------------------------------------------------------------------------- the probe FMU

# name, value reference, causality, variability, start (None: calculated)
_PROBE_VARS = [("a", 0, "parameter", "fixed", "1.0"), ("x0", 1, "parameter", "fixed", "0.0"),
               ("x_thr", 2, "parameter", "fixed", "1e300"), ("x_reset", 3, "parameter", "fixed", "0.0"),
               ("period", 4, "parameter", "fixed", "0.0"), ("t_step", 5, "parameter", "fixed", "1e300"),
               ("t_term", 6, "parameter", "fixed", "1e300"), ("u", 7, "input", "continuous", "0.0"),
               ("x", 8, "output", "continuous", None), ("der(x)", 9, "local", "continuous", None),
               ("y", 10, "output", "continuous", None), ("n_time", 11, "output", "discrete", None),
               ("n_state", 12, "output", "discrete", None), ("n_step", 13, "output", "discrete", None),
               ("n_events", 14, "output", "discrete", None), ("last_event", 15, "output", "discrete", None)]


def _probe_md(fmi_version: int, can_state: bool) -> str:
    state = "true" if can_state else "false"
    if fmi_version == 2:
        rows, index = [], {}
        for i, (name, vr, caus, var, start) in enumerate(_PROBE_VARS, 1):
            index[name] = i
            typed = (f'<Real start="{start}"/>' if start is not None
                     else '<Real derivative="9"/>' if name == "der(x)" else "<Real/>")
            init = "" if start is not None else ' initial="calculated"'
            rows.append(f'<ScalarVariable name="{name}" valueReference="{vr}" causality="{caus}" '
                        f'variability="{var}"{init}>{typed}</ScalarVariable>')
        rows.append('<ScalarVariable name="term_on_state" valueReference="100" causality="parameter" '
                    'variability="fixed"><Boolean start="false"/></ScalarVariable>')
        outs = "".join(f'<Unknown index="{index[n]}" dependencies="{index["u"] if n == "y" else ""}"/>'
                       for n, _, c, _, _ in _PROBE_VARS if c == "output")
        init = "".join(f'<Unknown index="{index[n]}"/>' for n, _, c, _, s in _PROBE_VARS if s is None)
        return ('<?xml version="1.0" encoding="UTF-8"?><fmiModelDescription fmiVersion="2.0" modelName="MeProbe" '
                'guid="{6d0c3f4e-9a51-4b7e-8c2a-000000000002}" numberOfEventIndicators="1">'
                f'<ModelExchange modelIdentifier="MeProbe" canGetAndSetFMUstate="{state}"/>'
                f'<ModelVariables>{"".join(rows)}</ModelVariables><ModelStructure><Outputs>{outs}</Outputs>'
                f'<Derivatives><Unknown index="{index["der(x)"]}" dependencies="{index["x"]} {index["u"]}"/>'
                f'</Derivatives><InitialUnknowns>{init}</InitialUnknowns></ModelStructure></fmiModelDescription>')
    rows = ['<Float64 name="time" valueReference="999" causality="independent" variability="continuous"/>']
    for name, vr, caus, var, start in _PROBE_VARS + [("z", 16, "local", "continuous", None)]:
        extra = f' start="{start}"' if start is not None else (' derivative="8"' if name == "der(x)" else "")
        init = ' initial="calculated"' if start is None and caus == "output" else ""
        rows.append(f'<Float64 name="{name}" valueReference="{vr}" causality="{caus}" variability="{var}"{init}{extra}/>')
    rows.append('<Boolean name="term_on_state" valueReference="100" causality="parameter" variability="fixed" '
                'start="false"/>')
    outs = "".join(f'<Output valueReference="{vr}" dependencies="{7 if n == "y" else ""}"/>'
                   for n, vr, c, _, _ in _PROBE_VARS if c == "output")
    return ('<?xml version="1.0" encoding="UTF-8"?><fmiModelDescription fmiVersion="3.0" modelName="MeProbe" '
            'instantiationToken="{6d0c3f4e-9a51-4b7e-8c2a-000000000003}">'
            f'<ModelExchange modelIdentifier="MeProbe" canGetAndSetFMUState="{state}" '
            'needsCompletedIntegratorStep="true"/>'
            f'<ModelVariables>{"".join(rows)}</ModelVariables><ModelStructure>{outs}'
            '<ContinuousStateDerivative valueReference="9"/><EventIndicator valueReference="16"/>'
            '</ModelStructure></fmiModelDescription>')


def build_probe(dest: Path, fmi_version: int = 2, can_state: bool = True) -> Path:
    """``dest/MeProbe_fmi<v>[_nostate].fmu``: FMI 2.0 or 3.0, Model Exchange only."""
    import fmpy
    from fmpy.fmi3 import FMU3Model

    if shutil.which("gcc") is None:
        pytest.skip("no C compiler (gcc) for the probe FMU")
    tag = f"fmi{fmi_version}" + ("" if can_state else "_nostate")
    work = Path(dest) / f"probe_{tag}"
    shutil.rmtree(work, ignore_errors=True)
    platform = "linux64" if fmi_version == 2 else "x86_64-linux"
    binary = work / "binaries" / platform / "MeProbe.so"
    binary.parent.mkdir(parents=True)
    (work / "modelDescription.xml").write_text(_probe_md(fmi_version, can_state))
    src = work / "MeProbe.c"
    src.write_text(PROBE_C)
    sources = [src]
    if fmi_version == 3:  # fmpy binds every fmi3 function: the ones the probe does not need return fmi3Error
        done = set(re.findall(r"\b(fmi3[A-Za-z0-9]+)\(", PROBE_C.split("#else", 1)[1]))
        needed = sorted(n for n, _ in inspect.getmembers(FMU3Model) if n.startswith("fmi3"))
        stubs = work / "stubs.c"
        stubs.write_text("".join(f"int {n}(void) {{ return 3; }}\n" for n in needed if n not in done))
        sources.append(stubs)
    flags = ["-DPROBE_FMI3"] if fmi_version == 3 else []
    subprocess.run(["gcc", "-std=c99", "-O2", "-shared", "-fPIC", *flags, "-I",
                    str(Path(fmpy.__file__).parent / "c-code"), "-o", str(binary), *map(str, sources), "-lm"],
                   check=True)
    fmu = Path(dest) / f"MeProbe_{tag}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.write(work / "modelDescription.xml", "modelDescription.xml")
        z.write(binary, f"binaries/{platform}/MeProbe.so")
    return fmu


@pytest.fixture(scope="module")
def probes(tmp_path_factory) -> dict:
    dest = tmp_path_factory.mktemp("me_probe")
    return {v: build_probe(dest, v) for v in (2, 3)}


@pytest.fixture(scope="module")
def suite(masterbench_fmus) -> Path:
    """The masterbench FMUs these tests use (MbRamp, MbGain, MbMass, MbBall FMI 2.0): tests/conftest.py."""
    return masterbench_fmus


@pytest.fixture(scope="module")
def balls(ball_fmus) -> dict:
    """{2: FMI 2.0, 3: FMI 3.0} MbBall.fmu (tests/conftest.py)."""
    return ball_fmus


def probe_system(probe: Path, stop: float = 3.0, h: float = 0.1, **params) -> System:
    return System("probe", [Component("probe", probe, params, interface="me")], [], stop_time=stop, step_size=h)


def ball_system(ball: Path, stop: float = 2.0, h: float = 0.01, interface: str = "cs") -> System:
    return System("ball", [Component("ball", ball, {"h0": H0, "g": G, "e": E, "v_min": V_MIN}, interface=interface)],
                  [], stop_time=stop, step_size=h)


def impacts(result) -> np.ndarray:
    return np.array([e.time for e in result.events if e.component == "ball" and "state" in e.kind])


# --------------------------------------------------------------------------- the ball: closed form, CS = ME


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_ball_through_model_exchange_against_the_closed_form(balls, fmi, algorithm):
    from masterbench.cases.state_event.ball import height, impact_times

    info = fmu_info(balls[fmi])
    assert info.has_me and info.has_cs and info.fmi_major == fmi
    r = simulate(ball_system(balls[fmi]), interface={"ball": "me"}, algorithm=algorithm)
    assert r.complete and r.termination is None and len(r) == 201
    err_h = np.max(np.abs(r["ball.h"] - height(r.time, H0, G, E, V_MIN)))
    assert err_h <= BALL_TOL, err_h
    ref = np.array(impact_times(H0, G, E, V_MIN))
    found = impacts(r)
    assert len(found) == len(ref) == 13
    speeds = math.sqrt(2 * G * H0) * E ** np.arange(len(ref))
    assert np.max(np.abs(found - ref) * speeds) <= BALL_TOL
    assert np.max(np.abs(found[:4] - ref[:4])) < 1e-7  # the fast impacts, in seconds
    assert all(e.kind == "state" and e.indicators == (0,) and e.directions == (-1,) for e in r.events)
    assert r["ball.bounces"][-1] == 12
    st = r.me_stats["ball"]
    assert st["state_events"] == 13 and st["macro_steps"] == 200 and st["rtol"] == 1e-8
    assert st["input_events"] == 0 and st["time_events"] == 0 and st["cvode_steps"] > 0


@pytest.mark.parametrize("fmi", [2, 3])
def test_ball_me_equals_its_exact_cs_run(balls, fmi):
    from masterbench.cases.state_event.ball import height

    cs = simulate(ball_system(balls[fmi]))  # default interface: Co-Simulation
    assert cs.me_stats == {} and cs.events == []
    np.testing.assert_allclose(cs["ball.h"], height(cs.time, H0, G, E, V_MIN), rtol=0, atol=1e-12)  # exact
    me = simulate(ball_system(balls[fmi], interface="me"))
    np.testing.assert_array_equal(me.time, cs.time)
    assert np.max(np.abs(me["ball.h"] - cs["ball.h"])) <= BALL_TOL
    assert np.max(np.abs(me["ball.v"] - cs["ball.v"])[np.abs(cs.time - 1.3544) > 0.01]) <= 1e-4
    np.testing.assert_array_equal(me["ball.bounces"], cs["ball.bounces"])


def test_ball_tolerances_are_exposed_and_converge(balls):
    from masterbench.cases.state_event.ball import height

    errors, work = {}, {}
    for rtol in (1e-6, 1e-8, 1e-10):
        r = simulate(ball_system(balls[2], interface="me"), me_options=MeOptions(rtol=rtol))
        errors[rtol] = np.max(np.abs(r["ball.h"] - height(r.time, H0, G, E, V_MIN)))
        work[rtol] = r.me_stats["ball"]["cvode_steps"]
        assert r.me_stats["ball"]["rtol"] == rtol
    assert errors[1e-10] < errors[1e-8] / 10 < errors[1e-6] / 100
    assert errors[1e-10] < 1e-8 and work[1e-6] < work[1e-8] < work[1e-10]
    # an absolute tolerance of its own, and a largest internal step
    r = simulate(ball_system(balls[2], interface="me"), me_options=MeOptions(rtol=1e-8, atol=1e-12, max_step=1e-3))
    assert np.max(np.abs(r["ball.h"] - height(r.time, H0, G, E, V_MIN))) < errors[1e-8]
    assert r.me_stats["ball"]["cvode_steps"] >= 1354  # at most 1 ms each up to the rest at 1.354 s
    with pytest.raises(ValueError, match="rtol"):
        MeOptions(rtol=0)
    with pytest.raises(ValueError, match="me_options"):
        Simulation(ball_system(balls[2]), me_options={"rtol": 1e-6})


def test_ball_events_do_not_depend_on_the_communication_step(balls):
    coarse = simulate(ball_system(balls[2], h=0.1, interface="me"))
    fine = simulate(ball_system(balls[2], h=0.01, interface="me"))
    assert len(impacts(coarse)) == len(impacts(fine)) == 13
    assert np.max(np.abs(impacts(coarse)[:6] - impacts(fine)[:6])) < 1e-6
    np.testing.assert_allclose(coarse["ball.h"], fine["ball.h"][::10], rtol=0, atol=BALL_TOL)


# --------------------------------------------------------------------------- events, inputs, termination (probe)


@pytest.mark.parametrize("fmi", [2, 3])
def test_time_state_and_step_events(probes, fmi):
    """x' = 1: state events at x = 0.77 (reset to 0), time events every 0.3 s, a step event asked by
    completedIntegratorStep at the first integration interval ending at or after t = 1.05."""
    r = simulate(probe_system(probes[fmi], period=0.3, x_thr=0.77, t_step=1.05))
    t = r.time
    np.testing.assert_allclose(r["probe.x"], np.mod(t, 0.77), rtol=0, atol=1e-7)
    kinds = [(round(e.time, 6), e.kind) for e in r.events]
    assert kinds == [(0.3, "time"), (0.6, "time"), (0.77, "state"), (0.9, "time"), (1.1, "step"), (1.2, "time"),
                     (1.5, "time"), (1.54, "state"), (1.8, "time"), (2.1, "time"), (2.31, "state"), (2.4, "time"),
                     (2.7, "time"), (3.0, "time")]
    states = [e for e in r.events if e.kind == "state"]
    assert [abs(e.time - 0.77 * (i + 1)) < 1e-7 for i, e in enumerate(states)] == [True] * 3
    assert r["probe.n_time"][-1] == 10 and r["probe.n_state"][-1] == 3 and r["probe.n_step"][-1] == 1
    st = r.me_stats["probe"]
    assert (st["time_events"], st["state_events"], st["step_events"]) == (10, 3, 1)
    # every event is one event iteration of the FMU (plus the initial one)
    assert r["probe.n_events"][-1] == len(r.events) + 1


def test_time_event_within_1e9_of_a_communication_point_is_handled_there(probes):
    near = simulate(probe_system(probes[2], stop=1.0, h=0.25, period=0.25 * (1 - 3e-10)))
    assert [e.time for e in near.events] == [0.25, 0.5, 0.75, 1.0]  # the communication points themselves
    assert near.me_stats["probe"]["integrations"] == 4  # no extra interval before each point
    apart = simulate(probe_system(probes[2], stop=1.0, h=0.25, period=0.25 * (1 - 1e-7)))
    assert len(apart.events) == 4 and all(e.time < 0.25 * (i + 1) for i, e in enumerate(apart.events))
    assert apart.me_stats["probe"]["integrations"] == 8
    np.testing.assert_allclose(apart["probe.last_event"][1:], [0.25 * (1 - 1e-7) * k for k in range(1, 5)],
                               rtol=1e-15)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_inputs_are_held_and_a_change_is_an_event(probes, suite, algorithm):
    """ramp (CS, y = t) -> probe.u: x_{k+1} = x_k + h (1 + u_k), u_k = t_k (Jacobi) or t_{k+1} (Gauss-Seidel)."""
    h = 0.1
    system = System("held", [Component("ramp", suite / "MbRamp.fmu", {"t_end": 1e9}),
                             Component("probe", probes[2], {}, interface="me")],
                    [Connection("ramp", "y", "probe", "u")], stop_time=2.0, step_size=h)
    r = simulate(system, algorithm=algorithm)
    u = r.time[:-1] if algorithm == "jacobi" else r.time[1:]
    np.testing.assert_allclose(r["probe.x"], np.concatenate([[0.0], np.cumsum(h * (1 + u))]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["probe.y"], 2 * r["ramp.y"] if algorithm == "gauss-seidel"
                               else 2 * np.concatenate([[0.0], r["ramp.y"][:-1]]), atol=1e-15)
    st = r.me_stats["probe"]
    # Gauss-Seidel sets u(t_1) ... u(t_20) (20 changes), Jacobi u(t_1) ... u(t_19) (u(t_0) = 0 is its start value)
    assert st["input_events"] == (20 if algorithm == "gauss-seidel" else 19)
    assert st["resets"] == st["input_events"] - (0 if algorithm == "jacobi" else 1) and r.events == []
    # an input that does not change is not an event: the solver goes on
    quiet = simulate(probe_system(probes[2], stop=2.0))
    assert quiet.me_stats["probe"]["input_events"] == 0 and quiet.me_stats["probe"]["resets"] == 0


@pytest.mark.parametrize("fmi", [2, 3])
def test_terminate_inside_a_step_and_at_a_communication_point(probes, fmi):
    update = "fmi2NewDiscreteStates" if fmi == 2 else "fmi3UpdateDiscreteStates"
    # a time event inside (1.2, 1.3]: the run ends at 1.2, the last communication point, every row kept
    r = simulate(probe_system(probes[fmi], t_term=1.234))
    assert r.complete and r.termination is not None and r.termination.component == "probe"
    assert r.termination.time == pytest.approx(1.2) and len(r) == 13 and r.time[-1] == pytest.approx(1.2)
    assert update in r.termination.reason and "t = 1.234" in r.termination.reason
    assert "asked to end the simulation at t = 1.2" in r.termination.message
    np.testing.assert_allclose(r["probe.x"], r.time, atol=1e-9)
    # at a communication point (within 1e-9): that step is kept
    r = simulate(probe_system(probes[fmi], t_term=1.3 * (1 + 2e-10)))
    assert r.termination.time == pytest.approx(1.3) and len(r) == 14 and r["probe.x"][-1] == pytest.approx(1.3)
    # by a state event
    r = simulate(probe_system(probes[fmi], x_thr=0.55, term_on_state=True))
    assert r.termination.time == pytest.approx(0.5) and "t = 0.55" in r.termination.reason
    assert "state event" in r.termination.reason and len(r) == 6


def test_terminate_keeps_every_components_rows_and_the_cli_exits_0(probes, suite, tmp_path):
    system = System("t", [Component("ramp", suite / "MbRamp.fmu", {"t_end": 1e9}),
                          Component("probe", probes[2], {"t_term": 0.45}, interface="me"),
                          Component("gain", suite / "MbGain.fmu", {"k": 2.0})],
                    [Connection("probe", "x", "gain", "u")], stop_time=1.0, step_size=0.1)
    for algorithm in ("gauss-seidel", "jacobi"):
        r = simulate(system, algorithm=algorithm)
        assert r.termination.component == "probe" and len(r) == 5 and r.time[-1] == pytest.approx(0.4)
        np.testing.assert_allclose(r["ramp.y"], r.time, atol=1e-12)
    ssd = write_ssd(system, tmp_path / "t.ssd")
    assert read_ssd(ssd).component("probe").interface == "me"
    p = subprocess.run([str(ROOT / ".venv/bin/python"), "-m", "cosim", "run", str(ssd), "--out",
                        str(tmp_path / "t.csv")], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    assert "component 'probe' asked to end the simulation at t = 0.4" in p.stderr and "t = 0.45" in p.stderr
    assert len(cosim.read_csv(tmp_path / "t.csv")) == 5


def test_terminate_in_the_initial_event_iteration(probes):
    r = simulate(probe_system(probes[2], t_term=0.0))
    assert len(r) == 1 and r.termination.time == 0.0 and "initial event" in r.termination.reason


# --------------------------------------------------------------------------- rollback, multi-rate


def test_rollback_restores_the_me_component(probes, suite):
    """MbMass refuses steps longer than 0.03 s in [0.5, 1.0]: every FMU is restored and the step halved; the ME
    probe beside it (time and state events) must come out as if nothing had happened."""
    probe = Component("probe", probes[2], {"period": 0.3, "x_thr": 0.77}, interface="me")
    mass = Component("mass", suite / "MbMass.fmu", {"discard_from": 0.5, "discard_to": 1.0, "max_step": 0.03})
    alone = simulate(System("alone", [probe], [], stop_time=2.0, step_size=0.1))
    r = simulate(System("retry", [mass, probe], [], stop_time=2.0, step_size=0.1), on_discard="retry")
    assert len(r.rejections) > 5
    np.testing.assert_allclose(r["probe.x"], alone["probe.x"], rtol=0, atol=1e-7)
    assert [round(e.time, 9) for e in r.events] == [round(e.time, 9) for e in alone.events]
    assert r["probe.n_time"][-1] == alone["probe.n_time"][-1] == 6
    # step doubling (error control) restores and repeats every step
    c = simulate(System("ctl", [probe], [], stop_time=2.0, step_size=0.1),
                 step_control=StepControl(atol=1e-3, rtol=1e-3, max_doublings=2))
    rows = np.isin(np.round(c.time, 9), np.round(alone.time, 9))
    at = np.searchsorted(np.round(alone.time, 9), np.round(c.time[rows], 9))
    np.testing.assert_allclose(c["probe.x"][rows], alone["probe.x"][at], atol=1e-7)
    assert [round(e.time, 6) for e in c.events] == [round(e.time, 6) for e in alone.events]


@pytest.mark.parametrize("fmi", [2, 3])
def test_rollback_restores_a_native_me_fmu(balls, suite, fmi):
    """The native layer keeps its mode (Event / Continuous-Time) in its FMU state: restores across modes.

    Every restore resets CVode, which restarts at order 1 and costs about one local tolerance each: at the
    default rtol 1e-8 the 150 or so restores of this run leave 3.2e-6 m (against 4.6e-8 without them), at
    rtol 1e-10 3.5e-8 m; so this test runs at 1e-10 for the tight bound and checks the default loosely."""
    from masterbench.cases.state_event.ball import height

    ball = Component("ball", balls[fmi], {"h0": H0, "g": G, "e": E, "v_min": V_MIN}, interface="me")
    mass = Component("mass", suite / "MbMass.fmu", {"discard_from": 0.3, "discard_to": 1.0, "max_step": 0.004})
    tight = MeOptions(rtol=1e-10)
    alone = simulate(System("alone", [ball], [], stop_time=2.0, step_size=0.01), me_options=tight)
    retry = System("retry", [mass, ball], [], stop_time=2.0, step_size=0.01)
    r = simulate(retry, on_discard="retry", me_options=tight)
    assert len(r.rejections) >= 70 and r.me_stats["ball"]["resets"] > 100
    np.testing.assert_allclose(r["ball.h"], height(r.time, H0, G, E, V_MIN), rtol=0, atol=BALL_TOL)
    np.testing.assert_allclose(r["ball.h"], alone["ball.h"], rtol=0, atol=BALL_TOL)
    np.testing.assert_allclose(impacts(r), impacts(alone), rtol=0, atol=1e-5)
    loose = simulate(retry, on_discard="retry")
    np.testing.assert_allclose(loose["ball.h"], height(loose.time, H0, G, E, V_MIN), rtol=0, atol=1e-5)
    # step doubling restores and repeats every step
    c = simulate(System("ctl", [ball], [], stop_time=2.0, step_size=0.01), me_options=tight,
                 step_control=StepControl(atol=1e-4, rtol=1e-4, max_doublings=3))
    assert len(impacts(c)) == 13
    np.testing.assert_allclose(c["ball.h"], height(c.time, H0, G, E, V_MIN), rtol=0, atol=BALL_TOL)
    np.testing.assert_allclose(impacts(c)[:6], impacts(alone)[:6], rtol=0, atol=1e-6)


def test_rollback_is_refused_for_an_me_fmu_without_fmu_state(tmp_path, suite):
    nostate = build_probe(tmp_path, 2, can_state=False)
    mass = Component("mass", suite / "MbMass.fmu", {})
    system = System("s", [mass, Component("probe", nostate, {}, interface="me")], [], stop_time=1.0, step_size=0.1)
    with pytest.raises(ValueError, match=r"probe \(Model Exchange\) cannot do"):
        Simulation(system, on_discard="retry")


def test_multi_rate_me_component(probes, suite):
    h = 0.1
    system = System("mr", [Component("ramp", suite / "MbRamp.fmu", {"t_end": 1e9}),
                           Component("probe", probes[2], {}, interface="me", step_multiple=2)],
                    [Connection("ramp", "y", "probe", "u")], stop_time=2.0, step_size=h)
    r = simulate(system)
    # the probe steps by 2h from t_j = 2jh with u = ramp(t_j + h) (Gauss-Seidel: ramp stepped first)
    x = [0.0]
    for j in range(10):
        x.append(x[-1] + 2 * h * (1 + (2 * j + 1) * h))
    np.testing.assert_allclose(r["probe.x"][::2], x, atol=1e-12)
    np.testing.assert_allclose(r["probe.x"][1::2], x[:-1], atol=1e-12)  # held between its steps
    assert r.me_stats["probe"]["macro_steps"] == 10


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_algebraic_loop_through_an_me_component_is_iterated(probes, suite, algorithm):
    """probe.y = 2 probe.u (feedthrough) -> gain (y = 0.25 u + 1) -> probe.u: the fixed point u = 2, so x' = 3."""
    system = System("loop", [Component("probe", probes[2], {}, interface="me"),
                             Component("gain", suite / "MbGain.fmu", {"k": 0.25, "b": 1.0})],
                    [Connection("probe", "y", "gain", "u"), Connection("gain", "y", "probe", "u")],
                    stop_time=1.0, step_size=0.1)
    r = simulate(system, algorithm=algorithm, algebraic_loops="iterate")
    np.testing.assert_allclose(r["gain.y"], 2.0, atol=1e-11)
    np.testing.assert_allclose(r["probe.x"], 3 * r.time, atol=1e-9)
    with pytest.raises(SystemValidationError, match="algebraic loop"):
        Simulation(system, algorithm="gauss-seidel")  # a loop through declared feedthrough: refused by default


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_non_finite_input_is_refused_by_name(probes, fmi):
    sim = Simulation(probe_system(probes[fmi], stop=2.0))
    sim.initialize()
    sim.step(5)
    sim.set_input("probe", "u", 1.0)
    sim.step(5)
    assert sim.get("probe.x") == pytest.approx(0.5 + 2 * 0.5)
    assert sim.result.me_stats["probe"]["input_events"] == 1
    with pytest.raises(FmuCallError) as info:
        sim.set_input("probe", "u", math.nan)
    err = info.value
    assert err.component == "probe" and err.time == pytest.approx(1.0)
    assert "input 'u' = nan is not finite" in str(err) and err.call == ("fmi2SetReal" if fmi == 2 else "fmi3SetFloat64")
    assert len(err.result) == 11


def test_an_infinite_connected_input_is_refused_by_name(probes):
    """p1.y = 2 p1.u overflows to inf (p1.u = 1e308; p1.a = -1e308 keeps p1.x' = 0), and p1.y feeds p2.u."""
    system = System("inf", [Component("p1", probes[2], {"a": -1e308, "u": 1e308}, interface="me"),
                            Component("p2", probes[3], {}, interface="me")],
                    [Connection("p1", "y", "p2", "u")], stop_time=1.0, step_size=0.1)
    with pytest.raises(FmuCallError, match=r"fmi3SetFloat64 failed for component 'p2' .* at t = 0: "
                                           r"input 'u' = inf is not finite"):
        simulate(system)


def test_a_failed_integration_names_the_component_and_the_time(probes):
    sim = Simulation(probe_system(probes[2], stop=1.0))
    sim.initialize()
    sim.step(2)
    sim.set_input("probe", "u", 1e308)  # x' = 1e308: the corrector cannot converge
    with pytest.raises(FmuCallError, match=r"CVode failed for component 'probe' .* at t = 0.2: the integration from "
                                           r"t = 0.2 towards t = 0.3 failed: .*CVode flag -4") as info:
        sim.step()
    assert len(info.value.result) == 3


def test_interface_errors_name_the_component(probes, suite):
    ramp = suite / "MbRamp.fmu"
    # ME asked of an FMU without a ModelExchange element
    with pytest.raises(SystemValidationError, match=r"component 'ramp': FMU MbRamp.fmu does not support Model "
                                                    r"Exchange \(no <ModelExchange> element\)"):
        simulate(System("s", [Component("ramp", ramp, {})], [], stop_time=1.0, step_size=0.1),
                 interface={"ramp": "me"})
    # an ME-only FMU left on Co-Simulation: the message says how to select ME
    with pytest.raises(SystemValidationError, match=r"component 'probe': FMU MeProbe_fmi2.fmu does not support "
                                                    r"co-simulation .* It does support Model Exchange"):
        simulate(System("s", [Component("probe", probes[2], {})], [], stop_time=1.0, step_size=0.1))
    with pytest.raises(SystemValidationError, match=r"no component 'plant' \(components: probe\)"):
        simulate(probe_system(probes[2]), interface={"plant": "me"})
    with pytest.raises(SystemValidationError, match=r"component 'probe': interface 'fast' is not one of"):
        simulate(probe_system(probes[2]), interface={"probe": "fast"})
    with pytest.raises(ValueError, match="interface 'xx'"):
        Component("c", ramp, interface="xx")
    # a container embeds Co-Simulation FMUs only
    with pytest.raises(ValueError, match="component probe set to Model Exchange"):
        cosim.export_container(probe_system(probes[2]), Path("/nonexistent/c.fmu"))


# --------------------------------------------------------------------------- the interface: system file, CLI


def test_interface_in_the_system_file(balls, tmp_path):
    me = ball_system(balls[2], interface="me")
    ssd = write_ssd(me, tmp_path / "ball.ssd")
    root = ET.parse(ssd).getroot()
    ann = [a for a in root.iter("{http://ssp-standard.org/SSP1/SystemStructureCommon}Annotation")
           if a.get("type") == "org.quadrotor-fmus.cosim"]
    assert len(ann) == 1 and ann[0][0].tag == "{urn:quadrotor-fmus:cosim:1}Interface"
    assert ann[0][0].get("value") == "ModelExchange"
    assert read_ssd(ssd).component("ball").interface == "me"
    ssp = write_ssp(me, tmp_path / "ball.ssp")
    assert read_ssp(ssp).component("ball").interface == "me"
    r = simulate(ssp)
    assert len(impacts(r)) == 13 and r.me_stats["ball"]["state_events"] == 13
    # the default stays Co-Simulation: no annotation written, none read
    cs = write_ssd(ball_system(balls[2]), tmp_path / "cs.ssd")
    assert "Interface" not in cs.read_text() and read_ssd(cs).component("ball").interface == "cs"
    assert simulate(cs).me_stats == {}
    # the API overrides the file, both ways
    assert simulate(ssp, interface={"ball": "cs"}).me_stats == {}
    assert simulate(cs, interface={"ball": "ModelExchange"}).me_stats["ball"]["state_events"] == 13
    # both spellings are read; a wrong one is a problem named in the file
    text = ssd.read_text()
    (tmp_path / "me2.ssd").write_text(text.replace('value="ModelExchange"', 'value="me"'))
    assert read_ssd(tmp_path / "me2.ssd").component("ball").interface == "me"
    (tmp_path / "bad.ssd").write_text(text.replace('value="ModelExchange"', 'value="Hybrid"'))
    with pytest.raises(SystemValidationError, match=r"component 'ball': cosim:Interface value='Hybrid'"):
        read_ssd(tmp_path / "bad.ssd")


def test_interface_on_the_command_line(balls, tmp_path):
    py = str(ROOT / ".venv/bin/python")
    cs = write_ssd(ball_system(balls[2]), tmp_path / "ball.ssd")

    def run(*args):
        return subprocess.run([py, "-m", "cosim", *args], capture_output=True, text=True, cwd=ROOT)

    p = run("run", str(cs), "--out", str(tmp_path / "me.csv"), "--interface", "ball=me")
    assert p.returncode == 0, p.stderr
    assert "'ball' Model Exchange (CVode rtol 1e-08" in p.stdout and "13 state" in p.stdout
    from masterbench.cases.state_event.ball import height

    me = cosim.read_csv(tmp_path / "me.csv")
    assert np.max(np.abs(me["ball.h"] - height(me["time"], H0, G, E, V_MIN))) <= BALL_TOL
    p = run("run", str(cs), "--out", str(tmp_path / "me6.csv"), "--interface", "ball=me", "--me-rtol", "1e-6")
    assert p.returncode == 0 and "CVode rtol 1e-06" in p.stdout, p.stderr
    p = run("run", str(cs), "--out", str(tmp_path / "cs.csv"))
    assert p.returncode == 0 and "Model Exchange" not in p.stdout
    p = run("run", str(cs), "--out", str(tmp_path / "x.csv"), "--interface", "plant=me")
    assert p.returncode == 2 and "no component 'plant' (components: ball)" in p.stderr
    p = run("run", str(cs), "--out", str(tmp_path / "x.csv"), "--interface", "ball")
    assert p.returncode == 2 and "expected NAME=me or NAME=cs" in p.stderr
    # the ssp command writes the choice into the system file; validate checks it
    p = run("ssp", str(cs), "--out", str(tmp_path / "me.ssp"), "--interface", "ball=me")
    assert p.returncode == 0, p.stderr
    assert read_ssp(tmp_path / "me.ssp").component("ball").interface == "me"
    assert run("validate", str(cs), "--interface", "ball=me").returncode == 0
    from cosim.cli import parse_interfaces

    assert parse_interfaces(["a=me,b=cs", "c=ModelExchange"]) == {"a": "me", "b": "cs", "c": "me"}


# --------------------------------------------------------------------------- the master benchmark


def test_masterbench_state_event_case(suite, tmp_path):
    from masterbench.cases import NAMES, load
    from masterbench.masters import load as load_master
    from masterbench.suite import run_suite

    assert "state-event" in NAMES
    case = load("state-event")
    committed = (case.folder / "state-event.ssd").read_text()
    with zipfile.ZipFile(suite / "state-event.ssp") as z:
        assert z.read("SystemStructure.ssd").decode() == committed
    assert 'cosim:Interface value="ModelExchange"' in committed
    names = ["cosim-gauss-seidel", "cosim-jacobi", "container", "container-sequential", "libcosim"]
    results = run_suite([case], [load_master(n) for n in names], tmp_path, suite, log=lambda *a: None)
    cells = results[0].scores
    for ours in ("cosim-gauss-seidel", "cosim-jacobi"):
        assert cells[ours].status == "pass", cells[ours]
        assert cells[ours].max_error < 2e-7 and cells[ours].us_per_step is not None
    for other in ("container", "container-sequential", "libcosim"):
        assert cells[other].status == "not supported" and "Co-Simulation FMUs only" in cells[other].note
    # the criterion fails a run whose impacts are taken at the communication points, and a missed impact
    from masterbench.case import Run
    from masterbench.cases.state_event.ball import height, impact_times

    def run(h, shift_events=True, drop=0):
        t = np.arange(int(round(2.0 / h)) + 1) * h
        ev = [float(np.ceil(x / h) * h) if shift_events else x for x in impact_times(H0, G, E, V_MIN)][drop:]
        return Run(h, t, {"ball.h": height(t, H0, G, E, V_MIN), "ball.bounces": np.full(len(t), 12.0)},
                   events=[{"component": "ball", "time": x, "kind": "state"} for x in ev])

    assert case.score(case, [run(0.01, False), run(0.1, False)]).status == "pass"
    late = case.score(case, [run(0.01), run(0.1)])
    assert late.status == "fail" and late.max_error > 1e-3
    missed = case.score(case, [run(0.01, False, drop=1), run(0.1, False)])
    assert missed.status == "fail" and "12 impacts reported, the closed form has 13" in missed.note


# --------------------------------------------------------------------------- the plants: every shipped system, ME = CS
#
# The Co-Simulation plants integrate with fixed RK4 substeps (QuadrotorTestbed: max_substep = 0.0125 s, 8 per
# 0.1 s, stops located by bisection inside a substep; Quadrotor6DOF: substeps = 2 per 0.01 s); through Model
# Exchange the master integrates the same right-hand side with CVode (rtol 1e-8) and finds the stops as state
# events.  Neither is exact, so the tolerance is derived per run from both errors, each estimated by refining
# it:
#
#   e_cs = |CS(substep) - CS(substep / 2)|     (RK4: the error of CS(substep) is 16/15 of this)
#   e_me = |ME(rtol) - ME(rtol / 100)|         (the error of ME(rtol) is about 100/99 of this)
#   |ME - CS| <= 2 (e_cs + e_me) + 1e-9 (1 + max |y|)     per plant output y, over every row
#
# (the factor 2 covers the crudeness of the estimates, the last term round-off on outputs that stay at 0).
# On a smooth run the two must also converge to one trajectory: |ME(rtol / 100) - CS(substep / 2)| is at
# most |ME - CS| / 8 (RK4 order 4 gives 16) on the output where they differ most; with stop contacts, whose
# times the CS plant finds by bisection, at most |ME - CS| / 1.5.
#
# The testbed's encoder quantization (0.088 deg levels on the measured angles the controller sees) makes the
# closed loop discontinuous: a difference of 1e-6 deg that moves a sample across a level changes the
# controller's input by a whole level, and the trajectories part by up to a few tenths of a degree (measured:
# up to 2.5 deg, rbfarxlqr_anti_disturbance, where CS(substep) and CS(substep / 2) part as much).  The
# shipped systems are therefore held to the bound only; the convergence is shown on the same systems with
# quantization = 0 (noise and turbulence on, on the same grid: ME draws them at time events every
# noise_period = 0.1 s, CS at every communication point).
#
# The runs cover each system's first HORIZON seconds (below; the bound needs no length, and every event
# kind of the whole runs falls inside).  Measured (noise on; close to the whole runs' ranges): 6-DOF
# |ME - CS| 1e-7 .. 1e-5 m or rad (1e-3 just before the two crashes), e_cs 5e-12 .. 1.1e-5 (the
# *_matlab_qxu_neg controllers drive the plant hardest), e_me 1e-7 .. 7e-6, the refined pair 14 .. 130 times
# closer; testbed without quantization |ME - CS| 6e-7 .. 9e-6 deg without stop contacts (refined 15 .. 20
# times closer; but 4.6e-3 deg for lqg1_one_by_one, whose hard-driven loop gives RK4 an error of 4.8e-3 deg,
# refined 23 times closer), 5e-4 .. 6e-3 deg with them (2 .. 11 times); at most 1e-2 deg is asserted.  A system whose CS plant fails (a crash: tilt beyond max_tilt)
# must end at the same communication point through ME, where the crash is a state event and the plant asks
# to terminate; the rows before it obey the same bound.

PLANT_VARIABLES = {"Quadrotor6DOF": ("x", "y", "z", "phi", "theta", "psi"),
                   "QuadrotorTestbed": ("pitch_true", "roll_true", "yaw_true")}
#: the project's native plants in both FMI versions: the session's build (tests/conftest.py fmu_dir)
FLAVOURS: dict[int, Path] = {}


@pytest.fixture(autouse=True, scope="module")
def _project_fmus(fmu_dir):
    FLAVOURS.update({2: fmu_dir / "native", 3: fmu_dir / "fmi3"})
TESTBED_SYSTEMS = sorted(SYSTEMS.glob("testbed_*.ssd"))
PLANT_SYSTEMS = TESTBED_SYSTEMS + sorted(SYSTEMS.glob("quad6_*.ssd"))


def _me_capable(fmu: Path) -> bool:
    try:
        return fmu.is_file() and fmu_info(fmu).has_me
    except (OSError, ValueError):
        return False


def _with_plant(system: System, **params) -> System:
    return replace(system, components=[replace(c, parameters={**c.parameters, **params}) if c.name == "plant" else c
                                       for c in system.components])


def plant_system(path: Path, fmi: int = 2, **params) -> System:
    system = cosim.load_system(path, fmu_dir=FLAVOURS[fmi])
    plant = system.component("plant")
    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler: the native (Model Exchange) plants are not built")
    assert _me_capable(system.resolve(plant)), f"{system.resolve(plant)}: the build made no Model Exchange plant"
    return _with_plant(system, **params)


def _halved_substep(system: System) -> System:
    plant = system.component("plant")
    if plant.source.stem == "Quadrotor6DOF":
        info = fmu_info(system.resolve(plant))
        return _with_plant(system, substeps=2 * int(plant.parameters.get("substeps", info.variables["substeps"].start)))
    import json

    from plant_model.params import TestbedParams

    extra = json.loads(plant.parameters.get("params_json") or "{}")
    extra["max_substep"] = extra.get("max_substep", TestbedParams().max_substep) / 2
    return _with_plant(system, params_json=json.dumps(extra))


def _run(system: System, **options):
    """The result, or for a failed run (CS plant crash) its partial result and the error."""
    try:
        return simulate(system, **options), None
    except FmuCallError as err:
        return err.result, err


def _compare(system: System) -> dict:
    """The figures of the comment above for one system, as plain data (they cross processes)."""
    plant = system.component("plant").source.stem
    names = [f"plant.{v}" for v in PLANT_VARIABLES[plant]]
    cs, cs_err = _run(system)
    cs2, _ = _run(_halved_substep(system))
    me, me_err = _run(system, interface={"plant": "me"})
    me2, _ = _run(system, interface={"plant": "me"}, me_options=MeOptions(rtol=1e-10))
    assert me_err is None, me_err  # through ME a crash is a termination, never an error
    n = min(len(cs), len(cs2), len(me), len(me2))

    def diff(a, b, v):
        return float(np.max(np.abs(a[v][:n] - b[v][:n])))

    rows = {}
    for v in names:
        scale = 1.0 + float(np.max(np.abs(cs[v][:n])))
        rows[v] = dict(d=diff(me, cs, v), e_cs=diff(cs, cs2, v), e_me=diff(me, me2, v),
                       refined=diff(me2, cs2, v), floor=1e-9 * scale, scale=scale)
    term = me.termination
    return {"rows": rows, "n_cs": len(cs), "n_me": len(me),
            "cs_error": None if cs_err is None else (str(cs_err).splitlines()[0], cs_err.time),
            "termination": None if term is None else (term.component, term.time, term.reason),
            "same_times": bool(len(me) == len(cs) and np.array_equal(me.time, cs.time)),
            "me_stats": dict(me.me_stats["plant"])}


#: horizon of the ME = CS runs [s] (the rows bound holds at every row, it needs no length): the 6-DOF
#: systems' first 10 s (take-off, the noise's time events, the disturbance, the two crashes at 0.18 s and
#: 0.95 s) and at most the testbed's simultaneous experiment, 45 s (every testbed stop contact comes at
#: 5-6 s, with the first step or pulse; the sweeps visit 4 of their 16 regions)
HORIZON = {"Quadrotor6DOF": 10.0, "QuadrotorTestbed": 45.0}


def _compare_job(path: str, native_dir: str, params: dict) -> dict:
    """One :func:`_compare` in a pool process: the figures, or the traceback of what went wrong."""
    import traceback

    try:
        system = _with_plant(cosim.load_system(Path(path), fmu_dir=Path(native_dir)), **params)
        stop = min(system.stop_time, system.start_time + HORIZON[system.component("plant").source.stem])
        return _compare(replace(system, stop_time=stop))
    except Exception:
        return {"error": traceback.format_exc()}


#: the ME = CS tests and the plant parameters of each: computed together by ``plant_comparisons``
COMPARED = {"test_every_shipped_plant_system_runs_with_the_me_plant": {},
            "test_testbed_me_and_cs_converge_without_quantization": {"quantization": 0.0}}


@pytest.fixture(scope="module")
def plant_comparisons(request, fmu_dir) -> dict:
    """:func:`_compare` of every selected (test, system) of the ME = CS tests, {(test, stem): figures}.

    Four whole runs per system (CS, CS at half the substep, ME, ME at rtol / 100) for about 80
    systems: the slowest part of this module. The runs are independent (each has its own FMU
    instances), so they go to a pool of fresh processes, one per core."""
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor

    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler: the native (Model Exchange) plants are not built")
    jobs = {(item.originalname, item.callspec.params["path"].stem):
            (str(item.callspec.params["path"]), str(fmu_dir / "native"), COMPARED[item.originalname])
            for item in request.session.items if item.module is request.module and item.originalname in COMPARED}
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    workers = min(4, cores, len(jobs))
    if workers <= 1:
        return {key: _compare_job(*job) for key, job in jobs.items()}
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {key: pool.submit(_compare_job, *job) for key, job in jobs.items()}
        return {key: f.result() for key, f in futures.items()}


def _figures(comparisons: dict, test: str, path: Path) -> dict:
    c = comparisons[test, path.stem]
    if "error" in c:
        pytest.fail(f"{path.name}: the runs failed:\n{c['error']}")
    return c


def _check(c: dict, *, converge: bool) -> None:
    if c["cs_error"] is None:
        assert c["termination"] is None and c["n_me"] == c["n_cs"]
    else:  # the CS plant failed (a crash): through ME the plant asks to end at the same communication point
        error, t_error = c["cs_error"]
        assert c["termination"] is not None and c["termination"][0] == "plant", (error, c["termination"])
        assert c["termination"][1] == pytest.approx(t_error, abs=1e-9)
        assert c["n_me"] == c["n_cs"] and "state" in c["termination"][2]
    assert c["same_times"], "the ME run's communication points differ from the CS run's"
    for v, row in c["rows"].items():
        assert row["d"] <= 2 * (row["e_cs"] + row["e_me"]) + row["floor"], (v, row)
    st = c["me_stats"]
    # (a termination inside a step counts that step, whose row is not kept)
    assert st["macro_steps"] in (c["n_me"] - 1, c["n_me"]) and st["input_events"] > 0
    worst = max(c["rows"].values(), key=lambda row: row["d"] / row["scale"])
    if converge and worst["d"] > 100 * worst["floor"]:
        assert worst["refined"] <= worst["d"] / (1.5 if st["state_events"] else 8), worst


@pytest.mark.parametrize("path", PLANT_SYSTEMS, ids=lambda p: p.stem)
def test_every_shipped_plant_system_runs_with_the_me_plant(path, plant_comparisons):
    system = plant_system(path)
    c = _figures(plant_comparisons, "test_every_shipped_plant_system_runs_with_the_me_plant", path)
    _check(c, converge=system.component("plant").source.stem == "Quadrotor6DOF")


@pytest.mark.parametrize("path", TESTBED_SYSTEMS, ids=lambda p: p.stem)
def test_testbed_me_and_cs_converge_without_quantization(path, plant_comparisons):
    plant_system(path)
    c = _figures(plant_comparisons, "test_testbed_me_and_cs_converge_without_quantization", path)
    _check(c, converge=True)
    assert max(row["d"] for row in c["rows"].values()) <= 1e-2  # deg


@pytest.mark.parametrize("name", ["testbed_physicallqr_anti_disturbance", "quad6_circle_disturbance_noise_lqr"])
def test_fmi3_me_plant_equals_the_fmi2_one(name):
    path = SYSTEMS / f"{name}.ssd"
    me2 = simulate(plant_system(path, 2), interface={"plant": "me"}, stop_time=20.0)
    system3 = plant_system(path, 3)
    me3 = simulate(system3, interface={"plant": "me"}, stop_time=20.0)
    cs3 = simulate(system3, stop_time=20.0)
    plant = system3.component("plant").source.stem
    for v in PLANT_VARIABLES[plant]:
        np.testing.assert_allclose(me3[f"plant.{v}"], me2[f"plant.{v}"], rtol=0, atol=1e-9)
    assert me3.me_stats["plant"]["cvode_steps"] == me2.me_stats["plant"]["cvode_steps"]
    assert [e.time for e in me3.events] == pytest.approx([e.time for e in me2.events], abs=1e-12)
    assert len(cs3) == len(me3)
