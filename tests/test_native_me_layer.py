"""Model Exchange in the native FMI layers (native/layer, native/fmi2, native/fmi3; DESIGN section 11).

On masterbench/cases/state_event/MbBall (a bouncing ball: states h, v, one event indicator,
exact Co-Simulation) and on a probe model written here (faults on demand): the build
(modelDescription, validate_fmu), fmpy's Model Exchange simulation against the closed form,
Co-Simulation against the closed form, FMI 3.0 against FMI 2.0, bounded event count, and the
bad-input list (each an error status with a message through the logger, never a crash).

Tolerances: fmpy's CVode (BDF) at relative_tolerance 1e-10 with nominals 1 (abstol 1e-10):
measured here 2.5e-10 on the first three impact times and 5.0e-10 on h(t); asserted 1e-8
(h errors scale with the tolerance: 4.5e-5 at rtol 1e-5, 4.5e-4 at 1e-4, asserted < 100 rtol
at loose tolerances). Co-Simulation is the exact piecewise parabola: asserted 1e-12
(measured 2.2e-16).
"""
from __future__ import annotations

import ctypes as C
import math
import re
import zipfile

import numpy as np
import pytest

from fmu_support import native_build as nb
from fmu_support.native_build import NativeBuildError, NativeVar
from masterbench.cases.state_event.ball import BALL_VARIABLES, HERE, height, impact_times

pytestmark = pytest.mark.skipif(nb.find_c_compiler() is None, reason="no C compiler")

ME_TOL_T = 1e-8   # impact times, ME (CVode rtol 1e-10)
ME_TOL_H = 1e-8   # h(t), ME
CS_TOL = 1e-12    # CS, exact parabola


@pytest.fixture(scope="module")
def ball(ball_fmus):
    """{2: FMI 2.0, 3: FMI 3.0} MbBall.fmu (tests/conftest.py: the masterbench's build, once); read-only."""
    return ball_fmus


# ---------------------------------------------------------------- build products


def test_validate_fmu_clean_and_both_interfaces(ball):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    for v, path in ball.items():
        assert validate_fmu(str(path)) == [], v
        md = read_model_description(str(path))
        assert md.modelExchange is not None and md.coSimulation is not None
        assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier == "MbBall"
        assert md.modelExchange.needsExecutionTool is False
        assert md.modelExchange.canGetAndSetFMUstate and md.modelExchange.canSerializeFMUstate
        assert md.numberOfContinuousStates == 2 and md.numberOfEventIndicators == 1
        by_name = {x.name: x for x in md.modelVariables}
        assert [d.variable.name for d in md.derivatives] == ["der(h)", "der(v)"]
        assert by_name["der(h)"].derivative is by_name["h"] and by_name["der(v)"].derivative is by_name["v"]
        names = zipfile.ZipFile(path).namelist()
        assert "sources/qf_config.h" in names
        cfg = zipfile.ZipFile(path).read("sources/qf_config.h").decode()
        assert "#define QF_MODEL_EXCHANGE 1" in cfg
        if v == 3:
            assert [u.variable.name for u in md.eventIndicators] == ["z_floor"]
            root = zipfile.ZipFile(path).read("modelDescription.xml").decode()
            assert root.index("<ModelExchange") < root.index("<CoSimulation")
            assert 'needsCompletedIntegratorStep="true"' in root and 'providesEvaluateDiscreteStates="false"' in root
    # one token for both FMI versions of one build
    assert read_model_description(str(ball[2])).guid == read_model_description(str(ball[3])).instantiationToken


def test_output_dependencies_keep_inputs_only_for_the_cs_master(ball):
    """cosim reads only the input part of an output's dependencies: ME adds the states, no input."""
    from cosim.fmuinfo import fmu_info

    for path in ball.values():
        info = fmu_info(path)
        assert info.output_dependencies == {"h": frozenset(), "v": frozenset(), "bounces": frozenset()}


def test_a_cs_only_build_has_no_model_exchange(qfgain_fmus):
    for v, p in qfgain_fmus.items():  # the native layer's test model, built without model_exchange
        z = zipfile.ZipFile(p)
        assert "#define QF_MODEL_EXCHANGE 0" in z.read("sources/qf_config.h").decode()
        md = z.read("modelDescription.xml").decode()
        assert "<ModelExchange" not in md and "derivative=" not in md and "<EventIndicator" not in md
        if v == 2:
            assert 'numberOfEventIndicators="0"' in md and "<Derivatives" not in md


def test_declarations_are_checked(tmp_path):
    c, inc = [HERE / "MbBall.c"], [HERE]

    def build(variables, me=True):
        return nb.build_native_fmu("MbBall", variables, c, tmp_path, include_dirs=inc, model_exchange=me)

    with pytest.raises(NativeBuildError, match="model_exchange is False"):
        build(BALL_VARIABLES, me=False)
    plain = [x for x in BALL_VARIABLES if x.derivative_of is None and not x.event_indicator]
    with pytest.raises(NativeBuildError, match="at least one continuous state"):
        build(plain)
    der_h = next(x for x in BALL_VARIABLES if x.name == "der(h)")

    def swap(new):
        return [new if x.name == "der(h)" else x for x in BALL_VARIABLES]

    with pytest.raises(NativeBuildError, match="C identifier"):
        build(swap(NativeVar(**{**der_h.__dict__, "field": None})))
    with pytest.raises(NativeBuildError, match="is not a ModelData lvalue"):
        build(swap(NativeVar(**{**der_h.__dict__, "field": "der_h[i]"})))
    with pytest.raises(NativeBuildError, match="names no variable"):
        build(swap(NativeVar(**{**der_h.__dict__, "derivative_of": "height"})))
    with pytest.raises(NativeBuildError, match="not a Real continuous"):
        build(swap(NativeVar(**{**der_h.__dict__, "derivative_of": "bounces"})))
    with pytest.raises(NativeBuildError, match="already holds"):
        build(swap(NativeVar(**{**der_h.__dict__, "field": "der_v"})))
    with pytest.raises(NativeBuildError, match="not an FMI structured name"):
        build(swap(NativeVar(**{**der_h.__dict__, "name": "der h"})))
    # a field of the wrong size and an index outside the array are compile-time errors
    with pytest.raises(NativeBuildError, match="qf_size_check_bounces"):
        build([NativeVar(**{**x.__dict__, "type": "Real", "variability": "continuous"}) if x.name == "bounces"
               else x for x in BALL_VARIABLES])


# ---------------------------------------------------------------- simulation against the closed form


def _me(path, **kw):
    import fmpy

    args = dict(fmi_type="ModelExchange", stop_time=3.0, relative_tolerance=1e-10, output_interval=0.001,
                record_events=True, output=["h", "v", "bounces"])
    args.update(kw)
    return fmpy.simulate_fmu(str(path), **args)


def _event_times(r):
    b = np.asarray(r["bounces"])
    return np.asarray(r["time"])[np.nonzero(np.diff(b))[0] + 1]


def test_model_exchange_matches_the_closed_form(ball):
    ti = np.array(impact_times())
    for v, path in ball.items():
        r = _me(path)
        ev = _event_times(r)
        assert len(ev) == len(ti) - 1  # every rebound; the last impact is the rest
        assert np.max(np.abs(ev[:3] - ti[:3])) < ME_TOL_T, (v, ev[:3] - ti[:3])
        err = np.abs(r["h"] - height(r["time"]))
        assert err.max() < ME_TOL_H, (v, err.max(), r["time"][err.argmax()])
        assert r["bounces"][-1] == len(ti) - 1 and r["h"][-1] == 0.0 and r["v"][-1] == 0.0


def test_fmi3_model_exchange_equals_fmi2(ball):
    r2, r3 = _me(ball[2]), _me(ball[3])
    assert len(r2) == len(r3)
    for n in ("time", "h", "v", "bounces"):
        assert np.max(np.abs(r2[n] - r3[n])) <= 1e-12, n


@pytest.mark.parametrize("dt", [0.01, 0.0137, 0.5])
def test_co_simulation_is_exact(ball, dt):
    import fmpy

    ti = impact_times()
    for path in ball.values():
        r = fmpy.simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=3.0, output_interval=dt,
                              output=["h", "v", "bounces"])
        t = r["time"]
        assert np.max(np.abs(r["h"] - height(t))) <= CS_TOL
        k = np.searchsorted(ti, t, side="right")  # impacts up to t
        assert np.array_equal(r["bounces"], np.minimum(k, len(ti) - 1))


@pytest.mark.parametrize("rtol", [1e-4, 1e-6])
def test_loose_tolerances_stay_bounded_and_above_the_floor(ball, rtol):
    """At a loose tolerance the integrator's error in h exceeds the last tiny flights: the ball
    must still never sink through the floor nor chatter (at most one event per closed-form impact)."""
    params = dict(v_min=1e-3)
    ti = impact_times(**params)
    for path in ball.values():
        r = _me(path, stop_time=5.0, output_interval=0.01, relative_tolerance=rtol, start_values=params)
        t = np.asarray(r["time"])
        assert 0 < int(np.sum(np.diff(t) == 0.0)) <= len(ti)
        assert np.max(np.abs(r["h"] - height(t, **params))) < 100 * rtol
        assert r["h"][-1] == 0.0 and r["v"][-1] == 0.0


def test_event_count_is_bounded_and_the_ball_comes_to_rest(ball):
    """e = 0.9: 80 impacts up to t = 8.6 s, then resting (no Zeno): exactly one event per impact."""
    params = dict(e=0.9, v_min=1e-3)
    ti = impact_times(**params)
    for path in ball.values():
        r = _me(path, stop_time=12.0, output_interval=0.01, start_values=params)
        t = np.asarray(r["time"])
        n_events = int(np.sum(np.diff(t) == 0.0))
        assert n_events == len(ti), (n_events, len(ti))
        assert r["bounces"][-1] == len(ti) - 1
        rest = t > ti[-1] + 1e-6
        assert np.all(r["h"][rest] == 0.0) and np.all(r["v"][rest] == 0.0)


# ---------------------------------------------------------------- the low-level calls


class Log:
    def __init__(self):
        self.messages: list[tuple[int, str]] = []

    def text(self) -> str:
        return "\n".join(m for _, m in self.messages)

    def clear(self):
        self.messages.clear()


def _open(path, tmp_path, kind="ME", name="b1"):
    """(fmu object, log) instantiated, with a collecting logger."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.fmi3 import FMU3Model, FMU3Slave

    md = read_model_description(str(path))
    d = extract(str(path), unzipdir=str(tmp_path / f"{name}_{md.fmiVersion}_{kind}"))
    log = Log()
    common = dict(guid=md.guid, unzipDirectory=d, modelIdentifier="MbBall", instanceName=name)
    if md.fmiVersion == "2.0":
        def logger(env, inst, status, category, message):
            log.messages.append((status, message.decode()))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        fmu = (FMU2Model if kind == "ME" else FMU2Slave)(**common)
        fmu.instantiate(callbacks=cb)
        fmu._keep = (cb, logger)
    else:
        def logger(env, status, category, message):
            log.messages.append((status, message.decode()))

        fmu = (FMU3Model if kind == "ME" else FMU3Slave)(**common)
        fmu.instantiate(logMessage=logger)
    return fmu, log


def _start(fmu, v, t0=0.0):
    """Initialized, after the start event, in continuous-time mode."""
    if v == 2:
        fmu.setupExperiment(startTime=t0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        assert fmu.newDiscreteStates()[1] is False
    else:
        fmu.enterInitializationMode(startTime=t0)
        fmu.exitInitializationMode()
        assert fmu.updateDiscreteStates()[1] is False
    fmu.enterContinuousTimeMode()


def _fails(call, log, *words):
    """call() returns an error status (fmpy raises), and the log names every word."""
    from fmpy.fmi1 import FMICallException

    log.clear()
    with pytest.raises(FMICallException) as e:
        call()
    assert e.value.status == 3, e.value
    text = log.text()
    assert text, "no message"
    for w in words:
        assert w in text, (w, text)
    assert re.search(r"^\[(MbBall|MeProbe)/\w+ t=[^\]]+\] ", text, re.M), text  # qf_log's prefix
    return text


def _arr(*x):
    return (C.c_double * len(x))(*x)


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def v(request):
    return request.param


def _names(v):
    if v == 2:
        return dict(set_time="fmi2SetTime", set_x="fmi2SetContinuousStates", dx="fmi2GetDerivatives",
                    z="fmi2GetEventIndicators", x="fmi2GetContinuousStates", upd="fmi2NewDiscreteStates",
                    done="fmi2CompletedIntegratorStep", cont="fmi2EnterContinuousTimeMode", step="fmi2DoStep")
    return dict(set_time="fmi3SetTime", set_x="fmi3SetContinuousStates", dx="fmi3GetContinuousStateDerivatives",
                z="fmi3GetEventIndicators", x="fmi3GetContinuousStates", upd="fmi3UpdateDiscreteStates",
                done="fmi3CompletedIntegratorStep", cont="fmi3EnterContinuousTimeMode", step="fmi3DoStep")


def _dx(fmu, v, arr, n):
    return fmu.getDerivatives(arr, n) if v == 2 else fmu.getContinuousStateDerivatives(arr, n)


def test_lazy_evaluation_and_derivative_variables(ball, v, tmp_path):
    fmu, log = _open(ball[v], tmp_path)
    try:
        _start(fmu, v)
        get = fmu.getReal if v == 2 else fmu.getFloat64
        fmu.setTime(0.25)
        fmu.setContinuousStates(_arr(0.5, -2.0), 2)
        # derivative and indicator variables are fresh without fmi2GetDerivatives
        assert get([4, 5, 7, 8, 9]) == [0.5, -2.0, -2.0, -9.81, 0.5]
        dx, z = _arr(0, 0), _arr(0)
        _dx(fmu, v, dx, 2)
        fmu.getEventIndicators(z, 1)
        assert list(dx) == [-2.0, -9.81] and list(z) == [0.5]
        # the state event: at the floor going down -> v := -e v, h just above the floor
        fmu.setContinuousStates(_arr(0.0, -4.0), 2)
        fmu.enterEventMode()
        info = fmu.newDiscreteStates() if v == 2 else fmu.updateDiscreteStates()
        assert info[1] is False and info[3] is True and info[4] is False  # no terminate, states changed
        x = _arr(0, 0)
        fmu.getContinuousStates(x, 2)
        assert x[0] == pytest.approx(0.0, abs=1e-300) and x[0] > 0.0 and x[1] == 2.0
        assert (fmu.getInteger([6]) if v == 2 else fmu.getInt32([6])) == [1]
        nom = _arr(0, 0)
        fmu.getNominalsOfContinuousStates(nom, 2)
        assert list(nom) == [1.0, 1.0]
        if v == 3:
            n = C.c_size_t()
            fmu.fmi3GetNumberOfContinuousStates(fmu.component, C.byref(n))
            assert n.value == 2
            fmu.fmi3GetNumberOfEventIndicators(fmu.component, C.byref(n))
            assert n.value == 1
        assert not [m for s, m in log.messages if s >= 2], log.messages
    finally:
        fmu.freeInstance()


def test_fmu_state_in_model_exchange(ball, v, tmp_path):
    fmu, log = _open(ball[v], tmp_path)
    try:
        _start(fmu, v)
        fmu.setTime(0.1)
        fmu.setContinuousStates(_arr(0.9, -1.0), 2)
        s = fmu.getFMUstate() if v == 2 else fmu.getFMUState()
        ser = fmu.serializeFMUstate(s) if v == 2 else fmu.serializeFMUState(s)
        fmu.setTime(0.2)
        fmu.setContinuousStates(_arr(0.3, -2.0), 2)
        dx = _arr(0, 0)
        _dx(fmu, v, dx, 2)
        assert dx[0] == -2.0
        s2 = fmu.deSerializeFMUstate(ser) if v == 2 else fmu.deserializeFMUState(ser)
        (fmu.setFMUstate if v == 2 else fmu.setFMUState)(s2)
        _dx(fmu, v, dx, 2)  # restore marks the evaluation stale
        assert list(dx) == [-1.0, -9.81]
        assert (fmu.getReal([4]) if v == 2 else fmu.getFloat64([4])) == [0.9]
        fmu.setTime(0.15)  # still in continuous-time mode after the restore
    finally:
        fmu.freeInstance()


def test_bad_input_is_an_error_with_a_message(ball, v, tmp_path):
    n = _names(v)
    fmu, log = _open(ball[v], tmp_path)
    c = fmu.component
    try:
        # calls out of order: before initialization
        _fails(lambda: fmu.setTime(0.1), log, n["set_time"], "wrong state", "instantiated")
        _fails(lambda: fmu.setContinuousStates(_arr(1.0, 0.0), 2), log, n["set_x"], "wrong state")
        _fails(lambda: _dx(fmu, v, _arr(0, 0), 2), log, n["dx"], "wrong state")
        _fails(lambda: fmu.enterContinuousTimeMode(), log, n["cont"], "wrong state")
        _start(fmu, v)
        # in continuous-time mode: event-mode calls are out of order
        _fails(lambda: fmu.newDiscreteStates() if v == 2 else fmu.updateDiscreteStates(), log, n["upd"],
               "continuous-time mode")
        _fails(lambda: fmu.enterContinuousTimeMode(), log, n["cont"], "continuous-time mode")
        # NULL pointers
        _fails(lambda: fmu.setContinuousStates(None, 2), log, n["set_x"], "NULL")
        _fails(lambda: _dx(fmu, v, None, 2), log, n["dx"], "NULL")
        _fails(lambda: fmu.getEventIndicators(None, 1), log, n["z"], "NULL")
        _fails(lambda: fmu.getContinuousStates(None, 2), log, n["x"], "NULL")
        if v == 2:
            _fails(lambda: fmu.fmi2CompletedIntegratorStep(c, 1, None, None), log, n["done"], "NULL")
        else:
            _fails(lambda: fmu.fmi3CompletedIntegratorStep(c, True, None, None), log, n["done"], "NULL")
        # array lengths other than QF_NX / QF_NZ
        _fails(lambda: fmu.setContinuousStates(_arr(1, 2, 3), 3), log, n["set_x"], "3 continuous states", "has 2")
        _fails(lambda: _dx(fmu, v, _arr(0), 1), log, n["dx"], "1 derivatives", "has 2")
        _fails(lambda: fmu.getEventIndicators(_arr(0, 0), 2), log, n["z"], "2 event indicators", "has 1")
        # non-finite states: named, with the value; the states are kept
        _fails(lambda: fmu.setContinuousStates(_arr(math.nan, 0.0), 2), log, "state h = nan", "not finite")
        _fails(lambda: fmu.setContinuousStates(_arr(0.5, math.inf), 2), log, "state v = inf", "not finite")
        x = _arr(0, 0)
        fmu.getContinuousStates(x, 2)
        assert list(x) == [1.0, 0.0]
        # non-finite time, time before the start time
        _fails(lambda: fmu.setTime(math.nan), log, n["set_time"], "nan", "not finite")
        _fails(lambda: fmu.setTime(-math.inf), log, n["set_time"], "-inf")
        _fails(lambda: fmu.setTime(-1.0), log, n["set_time"], "-1.0", "before the start time 0.0")
        # garbage FMU state
        deser = fmu.deSerializeFMUstate if v == 2 else fmu.deserializeFMUState
        _fails(lambda: deser(bytes(range(256)) * 2), log, "not a serialized FMU state")
        s = fmu.getFMUstate() if v == 2 else fmu.getFMUState()
        ser = bytearray(fmu.serializeFMUstate(s) if v == 2 else fmu.serializeFMUState(s))
        ser[60] ^= 0xFF
        _fails(lambda: deser(bytes(ser)), log, "checksum")
        # a Co-Simulation call on a Model Exchange instance
        do_step = fmu.dll[n["step"]]
        log.clear()
        if v == 2:
            do_step.argtypes = [C.c_void_p, C.c_double, C.c_double, C.c_int]
            st = do_step(c, 0.0, 0.1, 1)
        else:
            do_step.argtypes = [C.c_void_p, C.c_double, C.c_double, C.c_bool] + [C.c_void_p] * 4
            b = [C.c_bool() for _ in range(3)]
            tl = C.c_double()
            st = do_step(c, 0.0, 0.1, True, *[C.byref(x) for x in b], C.byref(tl))
        assert st == 3 and "Co-Simulation call" in log.text() and "Model Exchange" in log.text()
        # the instance still works after all that
        fmu.setTime(0.1)
        fmu.setContinuousStates(_arr(0.5, -1.0), 2)
        dx = _arr(0, 0)
        _dx(fmu, v, dx, 2)
        assert list(dx) == [-1.0, -9.81]
        fmu.terminate()
    finally:
        fmu.freeInstance()


def test_model_exchange_calls_on_a_cs_instance_are_errors(ball, v, tmp_path):
    n = _names(v)
    fmu, log = _open(ball[v], tmp_path, kind="CS")
    try:
        if v == 2:
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
        else:
            fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        f = fmu.dll[n["set_time"]]
        f.argtypes = [C.c_void_p, C.c_double]
        log.clear()
        assert f(fmu.component, 0.5) == 3
        assert "Model Exchange call" in log.text() and "Co-Simulation" in log.text()
        g = fmu.dll[n["dx"]]
        g.argtypes = [C.c_void_p, C.c_void_p, C.c_size_t]
        assert g(fmu.component, C.cast(_arr(0, 0), C.c_void_p), 2) == 3
        # CS still runs, exactly
        if v == 2:
            fmu.doStep(0.0, 0.3)
            h = fmu.getReal([4])[0]
        else:
            fmu.doStep(0.0, 0.3)
            h = fmu.getFloat64([4])[0]
        assert h == pytest.approx(1.0 - 0.5 * 9.81 * 0.09, abs=1e-15)
        # a CS state cannot be restored into an ME instance
        s = fmu.getFMUstate() if v == 2 else fmu.getFMUState()
        ser = fmu.serializeFMUstate(s) if v == 2 else fmu.serializeFMUState(s)
    finally:
        fmu.freeInstance()
    me, log = _open(ball[v], tmp_path, name="b2")
    try:
        _start(me, v)
        st = me.deSerializeFMUstate(ser) if v == 2 else me.deserializeFMUState(ser)
        _fails(lambda: me.setFMUstate(st) if v == 2 else me.setFMUState(st), log, "Co-Simulation instance")
    finally:
        me.freeInstance()


# ---------------------------------------------------------------- model faults (a probe model)

PROBE_H = """#ifndef MEPROBE_H
#define MEPROBE_H
typedef struct { double k, x, der_x, z; int fault; } ModelData;
#endif
"""

# fault: 1 terminate at an event, 2 error at an event, 3 terminate at a completed step,
# 4 error at a completed step, 5 NaN derivative, 6 a next time event not after now,
# 7 a time event 0.25 s later, 8 NaN state after an event
PROBE_C = """#include <math.h>
#include <stddef.h>
#include "qfmu.h"
#include "@STEM@.h"
const size_t QF_DATA_SIZE = sizeof(ModelData);
const size_t QF_NX = @NX@;
const size_t QF_NZ = 1;
void qf_set_start_values(void *data) { ModelData *d = data; d->k = 1.0; }
qf_status qf_initialize(void *data, double t0, const qf_env *env) {
    ModelData *d = data; (void)t0; (void)env; d->x = 1.0; d->der_x = -d->k; d->z = 2.0; return QF_OK; }
qf_status qf_do_step(void *data, double t, double h, const qf_env *env) {
    ModelData *d = data; (void)t; (void)env; d->x *= exp(-d->k * h); return QF_OK; }
void qf_me_get_states(const void *data, double *x) { x[0] = ((const ModelData *)data)->x; }
void qf_me_set_states(void *data, const double *x) { ((ModelData *)data)->x = x[0]; }
void qf_me_nominals(const void *data, double *n) { (void)data; n[0] = 1.0; }
qf_status qf_me_eval(void *data, double t, double *dx, double *z, const qf_env *env) {
    ModelData *d = data; (void)t; (void)env;
    d->der_x = d->fault == 5 ? NAN : -d->k * d->x;
    d->z = d->x + 1.0;
    if (dx) dx[0] = d->der_x;
    if (z) z[0] = d->z;
    return QF_OK; }
qf_status qf_me_event(void *data, double t, qf_me_event_info *info, const qf_env *env) {
    ModelData *d = data;
    if (d->fault == 1) { env->log(env, QF_WARNING, "probe: end the simulation at t = %g", t); return QF_TERMINATE; }
    if (d->fault == 2) { env->log(env, QF_ERROR, "probe: the event fails"); return QF_ERROR; }
    if (d->fault == 6) { info->next_time_defined = 1; info->next_time = t; }
    if (d->fault == 7) { info->next_time_defined = 1; info->next_time = t + 0.25; }
    if (d->fault == 8) { d->x = NAN; info->states_changed = 1; }
    return QF_OK; }
qf_status qf_me_completed_step(void *data, double t, int *enter, const qf_env *env) {
    ModelData *d = data; (void)t; *enter = 0;
    if (d->fault == 3) { env->log(env, QF_WARNING, "probe: done"); return QF_TERMINATE; }
    if (d->fault == 4) { env->log(env, QF_ERROR, "probe: the step fails"); return QF_ERROR; }
    return QF_OK; }
"""

PROBE_VARS = [
    NativeVar("k", 0, "Real", "parameter", "fixed", "rate", start=1.0),
    NativeVar("fault", 1, "Integer", "parameter", "tunable", "fault on demand", start=0),
    NativeVar("x", 2, "Real", "output", "continuous", "state", initial="calculated", depends_on=()),
    NativeVar("der(x)", 3, "Real", "local", "continuous", "derivative", initial="calculated", field="der_x",
              derivative_of="x"),
    NativeVar("z", 4, "Real", "local", "continuous", "x + 1 (never crosses zero)", initial="calculated", event_indicator=True),
]


@pytest.fixture(scope="module")
def probe(tmp_path_factory):
    out = {}
    for stem, nx in (("MeProbe", 1), ("MeProbeBad", 2)):
        src = tmp_path_factory.mktemp(stem.lower())
        (src / f"{stem}.h").write_text(PROBE_H)
        (src / f"{stem}.c").write_text(PROBE_C.replace("@STEM@", stem).replace("@NX@", str(nx)))
        for v in (2, 3):
            out[stem, v] = nb.build_native_fmu(stem, PROBE_VARS, [src / f"{stem}.c"],
                                               tmp_path_factory.mktemp(f"{stem}{v}"), fmi_version=v,
                                               model_exchange=True)
    return out


def _open_probe(path, tmp_path, stem="MeProbe"):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.fmi3 import FMU3Model

    md = read_model_description(str(path))
    d = extract(str(path), unzipdir=str(tmp_path / f"p{md.fmiVersion}"))
    log = Log()
    common = dict(guid=md.guid, unzipDirectory=d, modelIdentifier=stem, instanceName="p1")
    if md.fmiVersion == "2.0":
        def logger(env, inst, status, category, message):
            log.messages.append((status, message.decode()))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        fmu = FMU2Model(**common)
        fmu._keep = (cb, logger)
        fmu.instantiate(callbacks=cb)
    else:
        def logger(env, status, category, message):
            log.messages.append((status, message.decode()))

        fmu = FMU3Model(**common)
        fmu._keep = logger
        fmu.instantiate(logMessage=logger)
    return fmu, log


def _set_fault(fmu, v, fault):
    (fmu.setInteger if v == 2 else fmu.setInt32)([1], [fault])


def _update(fmu, v):
    return fmu.newDiscreteStates() if v == 2 else fmu.updateDiscreteStates()


def test_model_statuses_map_to_terminate_and_error(probe, v, tmp_path):
    from fmpy.fmi1 import FMICallException

    path = probe["MeProbe", v]
    # QF_TERMINATE at an event -> terminateSimulation, OK status; CT mode then refused
    fmu, log = _open_probe(path, tmp_path / "a")
    try:
        _start(fmu, v)
        fmu.enterEventMode()
        _set_fault(fmu, v, 1)
        info = _update(fmu, v)
        assert info[1] is True and "end the simulation" in log.text()
        _fails(lambda: fmu.enterContinuousTimeMode(), log, "asked to end the simulation")
        fmu.terminate()
    finally:
        fmu.freeInstance()
    # QF_ERROR at an event -> error status, error mode (only get/free/reset after)
    fmu, log = _open_probe(path, tmp_path / "b")
    try:
        _start(fmu, v)
        fmu.enterEventMode()
        _set_fault(fmu, v, 2)
        _fails(lambda: _update(fmu, v), log, "event handling at t=0.0 failed: probe: the event fails")
        _fails(lambda: fmu.enterContinuousTimeMode(), log, "error (after a failed call)")
        assert (fmu.getReal([2]) if v == 2 else fmu.getFloat64([2])) == [1.0]
    finally:
        fmu.freeInstance()
    # QF_TERMINATE / QF_ERROR at a completed integrator step
    for fault, term in ((3, True), (4, False)):
        fmu, log = _open_probe(path, tmp_path / f"c{fault}")
        try:
            _start(fmu, v)
            fmu.enterEventMode()
            _set_fault(fmu, v, fault)
            _update(fmu, v)
            fmu.enterContinuousTimeMode()
            fmu.setTime(0.1)
            if term:
                assert fmu.completedIntegratorStep() == (False, True)
            else:
                _fails(lambda: fmu.completedIntegratorStep(), log, "completed integrator step at t=0.1 failed",
                       "probe: the step fails")
                with pytest.raises(FMICallException):
                    fmu.setTime(0.2)
        finally:
            fmu.freeInstance()


def test_model_faults_are_errors_with_messages(probe, v, tmp_path):
    path = probe["MeProbe", v]
    for fault, words in ((5, []),
                         (6, ["time event at t=0.0, not after the current time 0.0"]),
                         (8, ["after the event, the state x = nan"])):
        fmu, log = _open_probe(path, tmp_path / f"f{fault}")
        try:
            _start(fmu, v)
            fmu.enterEventMode()
            _set_fault(fmu, v, fault)
            if fault == 5:
                _update(fmu, v)
                fmu.enterContinuousTimeMode()
                text = _fails(lambda: _dx(fmu, v, _arr(0), 1), log)
                assert "evaluation at t=0.0 failed" in text and "der(x) = nan" in text and "x = 1.0" in text
            else:
                _fails(lambda: _update(fmu, v), log, *words)
        finally:
            fmu.freeInstance()


def test_time_events_reach_fmpy(probe):
    """A time event (nextEventTime) reaches fmpy's ME loop (fault 7: every 0.25 s, also at the stop time)."""
    import fmpy

    for v in (2, 3):
        r = fmpy.simulate_fmu(str(probe["MeProbe", v]), fmi_type="ModelExchange", stop_time=1.0,
                              output_interval=0.1, record_events=True, start_values={"fault": 7},
                              relative_tolerance=1e-10, output=["x"])
        t = np.asarray(r["time"])
        events = t[1:][np.diff(t) == 0.0]
        assert np.allclose(events, [0.25, 0.5, 0.75, 1.0], atol=1e-12), events  # 1.0: the last, at the stop
        assert np.max(np.abs(r["x"] - np.exp(-t))) < 1e-8


def test_a_model_whose_state_count_differs_from_its_declaration_is_refused(probe, tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    from fmpy.fmi3 import FMU3Model

    for v in (2, 3):
        path = probe["MeProbeBad", v]
        md = read_model_description(str(path))
        d = extract(str(path), unzipdir=str(tmp_path / f"bad{v}"))
        msgs = []
        common = dict(guid=md.guid, unzipDirectory=d, modelIdentifier="MeProbeBad", instanceName="p1")
        if v == 2:
            def logger(env, inst, status, category, message):
                msgs.append(message.decode())

            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(logger)
            fmu = FMU2Model(**common)
            with pytest.raises(Exception, match="instantiate"):
                fmu.instantiate(callbacks=cb)
        else:
            def logger(env, status, category, message):
                msgs.append(message.decode())

            fmu = FMU3Model(**common)
            with pytest.raises(Exception, match="instantiate"):
                fmu.instantiate(logMessage=logger)
        assert any("QF_NX = 2" in m and "declares 1" in m for m in msgs), msgs


@pytest.mark.skipif(__import__("shutil").which("cmake") is None, reason="cmake not installed")
@pytest.mark.parametrize("version", [2, 3])
def test_sources_rebuild_with_fmpy_cmake(ball, tmp_path, version):
    """sources/ (with the generated qf_config.h) rebuilds the ME + CS binary on fmpy's cmake path."""
    import shutil

    import fmpy
    from fmpy.build import build_platform_binary

    d = tmp_path / "src"
    with zipfile.ZipFile(ball[version]) as z:
        z.extractall(d)
    shutil.rmtree(d / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(str(d), build_dir=str(tmp_path / "build"))
    for kind in ("ModelExchange", "CoSimulation"):
        kw = dict(fmi_type=kind, stop_time=1.5, output_interval=0.01, relative_tolerance=1e-10, output=["h"])
        rebuilt, original = fmpy.simulate_fmu(str(d), **kw), fmpy.simulate_fmu(str(ball[version]), **kw)
        assert np.array_equal(rebuilt["h"], original["h"]), kind


def test_bad_parameters_fail_initialization_with_a_message(ball, v, tmp_path):
    fmu, log = _open(ball[v], tmp_path)
    try:
        (fmu.setReal if v == 2 else fmu.setFloat64)([1], [0.0])  # g = 0
        if v == 2:
            fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode(**({} if v == 2 else {"startTime": 0.0}))
        _fails(lambda: fmu.exitInitializationMode(), log, "initialization failed: parameter g = 0 must be positive")
        _fails(lambda: fmu.setTime(0.1), log, "wrong state", "error (after a failed call)")
    finally:
        fmu.freeInstance()
