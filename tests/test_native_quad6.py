"""Native (C) 6-DOF models == their Python cores (issue 9).

Each model of ``native/models/`` (Quadrotor6DOF, Quad6LQR, Quad6LQG, Trajectory) is
compiled with ``native/common/*.c`` and a small test shim into a shared library and
driven through the model contract ``native/include/qfmu.h`` (``qf_set_start_values``,
``qf_initialize``, ``qf_do_step``) with ctypes; its ModelData fields are read and written
at the offsets of the FMU variables (``offsetof`` in the shim).  The oracle is the
Python core the pythonfmu FMU runs (plant_model/quadrotor6dof.py, controller_fmu/quad6.py
on controller_fmu/lqg.py, signals/trajectory.py): on seeded random input sequences with
noise on, and on the 36 closed loops of systems/quad6_*.ssd, the C trajectories are
compared with the Python ones; the maximum difference is printed (``-s``) and bound by
1e-9 (it is 0: same doubles).
"""
from __future__ import annotations

import ctypes
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from controller_fmu import quad6 as q6
from controller_fmu.lqg import LQGDesign
from experiments import quad6_inprocess as q6run
from helpers.fmi import FmuInstance
from plant_model import quadrotor6dof as qp
from signals.trajectory import Trajectory

ROOT = Path(__file__).resolve().parent.parent
NATIVE = ROOT / "native"
MODELS = ("Quadrotor6DOF", "Quad6LQR", "Quad6LQG", "Trajectory")
QF_STRING_MAX = 4096
TOL = 1e-9

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None,
                                reason="no C compiler")

SHIM = r"""
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>
#include "qfmu.h"
#include "%(model)s.h"

static char LOG[1 << 16];
static size_t LOGN;
static char CONTEXT[256];  /* as the FMI layer (native/layer): errors get the call's context */
void shim_set_context(const char *c) { snprintf(CONTEXT, sizeof CONTEXT, "%%s", c); }

static void shim_log(const qf_env *env, qf_status status, const char *fmt, ...) {
    char buf[1 << 14];
    va_list ap;
    (void)env;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (LOGN < sizeof LOG)
        LOGN += (size_t)snprintf(LOG + LOGN, sizeof LOG - LOGN, "%%d|%%s%%s\n", (int)status,
                                 status >= QF_ERROR ? CONTEXT : "", buf);
    if (LOGN > sizeof LOG) LOGN = sizeof LOG;
}
const char *shim_log_text(void) { return LOG; }
void shim_log_clear(void) { LOG[0] = '\0'; LOGN = 0; }
size_t shim_env_size(void) { return sizeof(qf_env); }
void shim_env_init(qf_env *env, const char *resource_dir) {
    memset(env, 0, sizeof *env);
    env->instance_name = "test";
    env->resource_dir = resource_dir;
    env->log = shim_log;
}
size_t shim_data_size(void) { return QF_DATA_SIZE; }
static const size_t OFFSETS[] = {%(offsets)s};
size_t shim_offset(int i) { return OFFSETS[i]; }
"""


# ---------------------------------------------------------------------------------- harness
@pytest.fixture(scope="module")
def py_fmus(fmu_dir) -> Path:
    """The four FMUs in every flavour: the session's build (tests/conftest.py fmu_dir; the pythonfmu
    modelDescription gives the variables)."""
    return fmu_dir


@pytest.fixture(scope="module")
def resources(tmp_path_factory) -> Path:
    """The design resources build_fmus.py puts into the FMUs."""
    import build_fmus

    d = tmp_path_factory.mktemp("q6res")
    for spec in build_fmus.FMUS:
        if spec.name in MODELS:
            for name, data in spec.resources().items():
                (d / name).write_bytes(data)
    return d


class NativeModel:
    """One instance of a native model in a ctypes buffer, fields by FMU variable name."""

    def __init__(self, lib: ctypes.CDLL, variables: list, resource_dir: Path | None):
        self.lib = lib
        self.size = lib.shim_data_size()
        self.buf = (ctypes.c_double * (self.size // 8 + 1))()
        self.base = ctypes.addressof(self.buf)
        self.vars = {v.name: (lib.shim_offset(i), v.type) for i, v in enumerate(variables)}
        self._rd = ctypes.create_string_buffer(str(resource_dir).encode()) if resource_dir else None
        self.env = ctypes.create_string_buffer(lib.shim_env_size())  # a qf_env, kept alive here
        lib.shim_env_init(self.env, self._rd)
        lib.shim_log_clear()
        lib.qf_set_start_values(self.buf)

    def __getitem__(self, name):
        off, typ = self.vars[name]
        if typ == "Real":
            return ctypes.c_double.from_address(self.base + off).value
        if typ in ("Integer", "Boolean", "Enumeration"):
            return ctypes.c_int.from_address(self.base + off).value
        return ctypes.string_at(self.base + off).decode()

    def __setitem__(self, name, value):
        off, typ = self.vars[name]
        if typ == "Real":
            ctypes.c_double.from_address(self.base + off).value = float(value)
        elif typ in ("Integer", "Boolean", "Enumeration"):
            ctypes.c_int.from_address(self.base + off).value = int(value)
        else:
            raw = str(value).encode()
            assert len(raw) < QF_STRING_MAX
            ctypes.memmove(self.base + off, raw + b"\0", len(raw) + 1)

    def get(self, names):
        return [self[n] for n in names]

    def initialize(self, t0: float = 0.0) -> int:
        self.lib.shim_set_context(b"initialization failed: ")
        return self.lib.qf_initialize(self.buf, ctypes.c_double(t0), self.env)

    def step(self, t: float, h: float) -> int:
        self.lib.shim_set_context(f"step from t={t!r} with h={h!r} failed: ".encode())
        return self.lib.qf_do_step(self.buf, ctypes.c_double(t), ctypes.c_double(h), self.env)

    def log(self) -> str:
        return self.lib.shim_log_text().decode()

    def save(self) -> bytes:
        return ctypes.string_at(self.base, self.size)

    def restore(self, state: bytes) -> None:
        ctypes.memmove(self.base, state, self.size)


@pytest.fixture(scope="module")
def native(py_fmus, resources, tmp_path_factory):
    """``native(name)`` -> a new NativeModel of that model (libraries compiled once)."""
    from fmpy import read_model_description

    build = tmp_path_factory.mktemp("q6native")
    cc = shutil.which("gcc") or shutil.which("cc")
    libs = {}
    for name in MODELS:
        md = read_model_description(str(py_fmus / f"{name}.fmu"))
        variables = list(md.modelVariables)
        shim = build / f"{name}_shim.c"
        shim.write_text(SHIM % {"model": name, "offsets": ", ".join(f"offsetof(ModelData, {v.name})"
                                                                      for v in variables)})
        so = build / f"lib{name}.so"
        cmd = [cc, "-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Werror", "-shared", "-o", str(so),
               f"-I{NATIVE / 'include'}", f"-I{NATIVE / 'common'}", f"-I{NATIVE / 'models'}",
               str(NATIVE / "models" / f"{name}.c"), str(shim), *map(str, sorted((NATIVE / "common").glob("*.c"))),
               "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        assert r.returncode == 0, f"compiling {name} failed:\n{r.stderr}"
        lib = ctypes.CDLL(str(so))
        lib.shim_log_text.restype = ctypes.c_char_p
        lib.shim_env_size.restype = ctypes.c_size_t
        lib.shim_set_context.argtypes = [ctypes.c_char_p]
        lib.shim_env_init.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.shim_data_size.restype = ctypes.c_size_t
        lib.shim_offset.restype = ctypes.c_size_t
        lib.qf_initialize.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
        lib.qf_do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_void_p]
        lib.qf_set_start_values.argtypes = [ctypes.c_void_p]
        libs[name] = (lib, variables)

    def make(name: str) -> NativeModel:
        lib, variables = libs[name]
        return NativeModel(lib, variables, resources)

    make.variables = {k: v[1] for k, v in libs.items()}
    make.library = {k: build / f"lib{k}.so" for k in libs}
    make.resources = resources
    return make


def _report(what: str, diff: float) -> None:
    print(f"\n  {what}: max |C - Python| = {diff:.3g}")


STATE = list(qp.STATE_NAMES)
MEAS = [n + "_meas" for n in qp.STATE_NAMES]
REFS = list(q6.REF_NAMES)
UNAMES = ["U1", "U2", "U3", "U4"]


# ---------------------------------------------------------------------------------- start values
@pytest.mark.parametrize("name", MODELS)
def test_start_values_equal_the_twins(native, name):
    """qf_set_start_values gives every start value of the pythonfmu modelDescription (the
    exact Python defaults: the XML rounds them to 16 digits)."""
    m = native(name)
    checked = 0
    for v in native.variables[name]:
        if v.start is None:
            continue
        want = {"Real": float, "Integer": int, "Boolean": lambda s: int(s in (True, "true", "1")),
                "String": str}[v.type](v.start)
        if v.type == "Real":  # pythonfmu writes 16 significant digits; the C has Python's exact double
            assert m[v.name] == pytest.approx(want, rel=1e-15, abs=0.0), (v.name, m[v.name], want)
        else:
            assert m[v.name] == want, (v.name, m[v.name], want)
        checked += 1
    assert checked >= 4


# ---------------------------------------------------------------------------------- plant
def _plant_pair(native, *, seed=3, noise=(0.01, 0.02, 0.003, 0.05), substeps=2, params=None, x0=(0.2, -0.1, 1.5, 0.3)):
    m = native("Quadrotor6DOF")
    for k, v in (params or {}).items():
        m[k] = v
    m["seed"], m["substeps"] = seed, substeps
    m["noise_pos"], m["noise_vel"], m["noise_angle"], m["noise_rate"] = noise
    m["x0"], m["y0"], m["z0"], m["psi0"] = x0
    P = qp.QuadrotorParams(**{k: v for k, v in (params or {}).items()})
    std = [noise[0]] * 3 + [noise[1]] * 3 + [noise[2]] * 3 + [noise[3]] * 3
    plant = qp.QuadrotorPlant(P, qp.hover_state(*x0), noise_std=std, seed=seed, substeps=substeps)
    return m, plant


@pytest.mark.parametrize("seed,substeps,h", [(3, 2, 0.01), (-7, 1, 0.02), (123456, 5, 0.005)])
def test_plant_equals_core_on_random_inputs(native, seed, substeps, h):
    """600 steps of random thrust/moment commands and disturbances, noise on every state."""
    m, plant = _plant_pair(native, seed=seed, substeps=substeps)
    assert m.initialize(0.0) == 0, m.log()
    rng = np.random.default_rng(seed & 0xFFFF)
    P = plant.params
    diff = max(abs(a - b) for a, b in zip(m.get(STATE + MEAS), list(plant.x) + list(plant.y_meas)))
    for k in range(600):
        u = P.u_hover + np.array([0.5, 0.004, 0.004, 0.002]) * rng.uniform(-1, 1, 4)
        d = np.array([0.2, 0.002, 0.002, 0.001]) * rng.uniform(-1, 1, 4)
        for i, n in enumerate(UNAMES):
            m[n], m["d" + n] = u[i], d[i]
        t = k * h
        assert m.step(t, h) == 0, m.log()
        plant.step(u, d, h, t=t)
        c, p = np.array(m.get(STATE + MEAS)), np.concatenate([plant.x, plant.y_meas])
        diff = max(diff, float(np.max(np.abs(c - p))))
    _report(f"Quadrotor6DOF seed {seed}, substeps {substeps}, h {h}", diff)
    assert diff <= TOL
    assert diff == 0.0  # same operations in the same order: the same doubles


def test_plant_state_save_restore_replays_the_future(native):
    m, _ = _plant_pair(native)
    assert m.initialize(0.0) == 0

    def run(k0, n):
        out = []
        for k in range(k0, k0 + n):
            m["U2"] = 1e-3 * np.sin(0.1 * k)
            assert m.step(0.01 * k, 0.01) == 0
            out.append(m.get(STATE + MEAS))
        return out

    run(0, 50)
    saved = m.save()
    first = run(50, 40)
    m.restore(saved)
    assert run(50, 40) == first
    assert np.std(np.asarray(first)[:, 12]) > 0  # the noise really was redrawn


def test_plant_noise_is_the_portable_stream(native):
    """Measurement k = x + std * the 12 normals of prng.Stream(seed, 1), draw 12 k .. 12 k + 11."""
    import prng

    m, _ = _plant_pair(native, seed=11, noise=(1.0, 1.0, 1.0, 1.0), x0=(0.0, 0.0, 100.0, 0.0))
    assert m.initialize(0.0) == 0
    s = prng.Stream(11, qp.SENSOR_NOISE_PURPOSE)
    n0 = s.normals(12)
    x = m.get(STATE)
    assert m.get(MEAS) == [xi + ni for xi, ni in zip(x, n0)]


def _crash_messages(native, setup, steps=400, h=0.01):
    m, plant = _plant_pair(native, noise=(0.0, 0.0, 0.0, 0.0), x0=(0.0, 0.0, 1.0, 0.0))
    assert m.initialize(0.0) == 0
    c_msg = py_msg = None
    for k in range(steps):
        u, d = setup(k)
        for i, n in enumerate(UNAMES):
            m[n], m["d" + n] = u[i], d[i]
        before = m.get(STATE + MEAS)
        st = m.step(k * h, h)
        try:
            plant.step(u, d, h, t=k * h)
        except qp.QuadrotorCrash as e:
            py_msg = f"step from t={k * h!r} with h={h!r} failed: {e}"
        if st != 0:
            c_msg = m.log().strip()
            assert m.get(STATE + MEAS) == before  # outputs keep their last valid values
            assert all(np.isfinite(before))
            break
    return c_msg, py_msg


def test_plant_crash_is_an_error_with_the_python_message(native):
    P = qp.QuadrotorParams()
    # thrust cut: falls to the floor
    c, p = _crash_messages(native, lambda k: (P.u_hover, np.array([-P.m * P.g, 0, 0, 0])))
    assert c is not None and p is not None and c == f"3|{p}", (c, p)
    assert "below the floor z_floor = 0 m (z = -" in c
    # roll moment: overturns
    c, p = _crash_messages(native, lambda k: (P.u_hover + np.array([0, 0.5, 0, 0]), np.zeros(4)))
    assert c == f"3|{p}" and "tilt beyond max_tilt = 80 deg (phi = " in c, (c, p)


def test_plant_divergence_is_an_error_not_nan(native):
    """Steps far beyond RK4's stability (h = 50 s against the 11.5 1/s yaw drag) blow the state
    up: an error with the Python text (non-finite state), and the outputs stay finite."""
    m, plant = _plant_pair(native, noise=(0.0, 0.0, 0.0, 0.0), x0=(0.0, 0.0, 1.0, 0.0))
    assert m.initialize(0.0) == 0
    m["U4"] = 1.0
    u, d = np.array([m["U1"], 0.0, 0.0, 1.0]), np.zeros(4)
    status, h = 0, 50.0
    for k in range(100):
        status = m.step(k * h, h)
        assert all(np.isfinite(m.get(STATE + MEAS)))
        try:
            plant.step(u, d, h, t=k * h)
        except qp.QuadrotorCrash as e:
            assert status == 3 and m.log().strip() == f"3|step from t={k * h!r} with h={h!r} failed: {e}"
            break
        assert status == 0
    assert status == 3 and "non-finite state" in m.log(), m.log()


@pytest.mark.parametrize("params,match", [
    ({"kf": 0.0}, "initialization failed: QuadrotorParams: kf must be > 0 (it divides in the model), got 0.0"),
    ({"m": 0.0, "Jz": 0.0}, "Jz must be > 0 (it divides in the model), got 0.0; m must be > 0"),
    ({"z0": -0.5}, "initialization failed: initial state: quadrotor crash at t = 0 s: below the floor "
                   "z_floor = 0 m (z = -0.5)"),
])
def test_plant_bad_parameters_have_python_messages(native, params, match):
    m = native("Quadrotor6DOF")
    for k, v in params.items():
        m[k] = v
    assert m.initialize(0.0) == 3
    assert match in m.log()
    # the Python core refuses the same values with the same text
    fields = {k: v for k, v in params.items() if k != "z0"}
    with pytest.raises((ValueError, qp.QuadrotorCrash)) as ei:
        qp.QuadrotorPlant(qp.QuadrotorParams(**fields), qp.hover_state(0.0, 0.0, params.get("z0", 1.0)))
    assert str(ei.value).split("QuadrotorParams: ")[-1].split(": ")[-1] in m.log()
    assert m.step(0.0, 0.01) == 3 and "plant not initialised" in m.log()


# ---------------------------------------------------------------------------------- trajectory
@pytest.mark.parametrize("kind,params", [("circle", {}), ("helix", {}),
                                         ("helix", {"radius": 2.5, "period": 7.3, "z0": 0.4, "climb_rate": -0.03,
                                                    "psi": 0.7})])
def test_trajectory_equals_core(native, kind, params):
    m = native("Trajectory")
    m["kind"] = kind
    for k, v in params.items():
        m[k] = v
    tr = Trajectory(kind, **params)
    assert m.initialize(0.0) == 0
    diff = max(abs(a - b) for a, b in zip(m.get(REFS), tr.reference(0.0)))
    h = 0.01
    for k in range(4000):
        assert m.step(k * h, h) == 0
        diff = max(diff, max(abs(a - b) for a, b in zip(m.get(REFS), tr.reference(k * h + h))))
    _report(f"Trajectory {kind} {params}", diff)
    assert diff == 0.0


@pytest.mark.parametrize("params,match", [
    ({"kind": "spiral", "period": 0.0},
     "parameters: kind must be one of ('circle', 'helix'), got 'spiral'; period must be > 0, got 0.0"),
    ({"radius": -1.0}, "parameters: radius must be >= 0, got -1.0"),
    ({"kind": "it's"}, "got \"it's\""),
])
def test_trajectory_bad_parameters_have_python_messages(native, params, match):
    from signals.trajectory import TrajectoryError

    m = native("Trajectory")
    for k, v in params.items():
        m[k] = v
    assert m.initialize(0.0) == 3
    log = m.log()
    assert match in log
    with pytest.raises(TrajectoryError) as ei:
        Trajectory(**{"kind": "circle", **params})
    assert f"parameters: {ei.value}" in log
    assert m.step(0.0, 0.01) == 3 and "not initialised (parameters were invalid)" in m.log()


# ---------------------------------------------------------------------------------- controllers
def _lqr_core(resources, feedforward):
    d = q6.Quad6LQRDesign.from_dict(json.loads((resources / "quad6_lqr_design.json").read_text()))
    return q6.SampledController(q6.Quad6LQR(d, feedforward), d.Ts, d.u_ss)


def _lqg_core(resources, reading, dof, feedforward):
    designs = json.loads((resources / "quad6_lqg_designs.json").read_text())
    d = LQGDesign.from_dict(designs[reading][str(dof)])
    return q6.SampledController(q6.Quad6LQG(d, feedforward), d.Ts, d.u_op)


CONTROLLER_CASES = [("Quad6LQR", {"feedforward": ff}) for ff in (True, False)] + [
    ("Quad6LQG", {"reading": rd, "dof": dof, "feedforward": ff})
    for rd in q6.LQG_READINGS for dof in (1, 2) for ff in (True, False)]


def _controller_pair(native, resources, name, params):
    m = native(name)
    for k, v in params.items():
        m[k] = v
    if name == "Quad6LQR":
        core = _lqr_core(resources, params["feedforward"])
    else:
        core = _lqg_core(resources, params["reading"], params["dof"], params["feedforward"])
    return m, core


@pytest.mark.parametrize("name,params", CONTROLLER_CASES, ids=lambda v: str(v))
def test_controller_equals_core_on_random_inputs(native, resources, name, params):
    """400 steps of h = 0.005 s (a sample every other step) with random measurements and references."""
    m, core = _controller_pair(native, resources, name, params)
    assert m.initialize(0.0) == 0, m.log()
    rng = np.random.default_rng(sum(map(ord, str(params))))
    diff = max(abs(a - b) for a, b in zip(m.get(UNAMES), core.u))
    h = 0.005
    for k in range(400):
        y = qp.hover_state(0.3, -0.2, 1.0, 0.1) + 0.05 * rng.standard_normal(12)
        r = [np.cos(0.01 * k), np.sin(0.01 * k), 1.0 + 0.001 * k, 0.05] + 0.01 * rng.standard_normal(4)
        for n, v in zip(MEAS + REFS, list(y) + list(r)):
            m[n] = v
        t = k * h
        assert m.step(t, h) == 0, m.log()
        u = core.sample(t, list(y), list(r))
        diff = max(diff, max(abs(a - b) for a, b in zip(m.get(UNAMES), u)))
    _report(f"{name} {params}", diff)
    assert diff <= TOL
    assert diff == 0.0


@pytest.mark.parametrize("name,params", [CONTROLLER_CASES[0], CONTROLLER_CASES[2], CONTROLLER_CASES[-2]],
                         ids=lambda v: str(v))
def test_controller_state_save_restore_replays_the_future(native, resources, name, params):
    m, _ = _controller_pair(native, resources, name, params)
    assert m.initialize(0.0) == 0
    rng = np.random.default_rng(2)
    inputs = [(list(qp.hover_state() + 0.02 * rng.standard_normal(12)), list(0.1 * rng.standard_normal(4)))
              for _ in range(120)]

    def run(k0, n):
        out = []
        for k in range(k0, k0 + n):
            for nm, v in zip(MEAS + REFS, inputs[k][0] + inputs[k][1]):
                m[nm] = v
            assert m.step(0.01 * k, 0.01) == 0
            out.append(m.get(UNAMES))
        return out

    run(0, 60)
    saved = m.save()
    first = run(60, 60)
    m.restore(saved)
    assert run(60, 60) == first


def test_controller_errors_have_python_messages(native, resources, tmp_path):
    m = native("Quad6LQG")
    m["reading"] = "fancy"
    assert m.initialize(0.0) == 3
    assert ("parameter reading = 'fancy': expected one of ['matlab', 'matlab_qxu_neg', 'state_reference']"
            in m.log())
    assert m.step(0.0, 0.01) == 3 and "controller not initialised (initialization failed earlier)" in m.log()
    m = native("Quad6LQR")
    assert m.initialize(0.0) == 0
    assert m.step(0.0, 0.015) == 3
    assert "step from t=0.0 with h=0.015 failed: communication step 0.015 s is not a whole multiple of the " \
           "sample period Ts = 0.01 s (h / Ts = 1.5)" in m.log()
    lib, variables = m.lib, native.variables["Quad6LQR"]
    nores = NativeModel(lib, variables, tmp_path)
    assert nores.initialize(0.0) == 3
    assert f"cannot read the design: resource 'quad6_lqr_design.json' not found in {tmp_path}" in nores.log()
    (tmp_path / "quad6_lqr_design.json").write_text('{"K": [[1, 2]], "u_ss": [0, 0, 0, 0], "Ts": 0.01}')
    small = NativeModel(lib, variables, tmp_path)
    assert small.initialize(0.0) == 3 and "design K (4 x 12)" in small.log()
    # a non-finite command is an error naming the command, as in Python
    m = native("Quad6LQR")
    assert m.initialize(0.0) == 0
    m["x_meas"] = float("inf")  # (the FMI layer refuses it; the model must not publish it either)
    assert m.step(0.0, 0.01) == 3
    core = _lqr_core(resources, True)
    with pytest.raises(ArithmeticError) as ei:
        core.sample(0.0, [float("inf")] + [0.0, 0.0, 1.0] + [0.0] * 8, [0.0, 0.0, 1.0, 0.0])
    assert f"step from t=0.0 with h=0.01 failed: {ei.value}" in m.log()
    assert "control law returned a non-finite command [" in m.log()
    assert all(np.isfinite(m.get(UNAMES)))


# ---------------------------------------------------------------------------------- closed loops
def _native_closed_loop(native, traj, case, label, duration, seed=0):
    """The loop of experiments.quad6_inprocess.simulate (Gauss-Seidel, plant first) on the C models."""
    kind, opts = _LABELS[label]
    tr_params = {"kind": traj}
    tr = native("Trajectory")
    tr["kind"] = traj
    plant = native("Quadrotor6DOF")
    ctrl = native(kind)
    for k, v in opts.items():
        ctrl[k] = v
    c = q6run.islam_cases()[case]
    r0 = Trajectory(**tr_params).reference(0.0)
    plant["x0"], plant["y0"], plant["z0"], plant["psi0"] = r0
    plant["seed"] = seed
    for i, n in enumerate(UNAMES):
        plant["d" + n] = c.disturbance[i]
    std = c.noise_std
    plant["noise_pos"], plant["noise_vel"], plant["noise_angle"], plant["noise_rate"] = std[0], std[3], std[6], std[9]
    assert std == tuple([std[0]] * 3 + [std[3]] * 3 + [std[6]] * 3 + [std[9]] * 3)
    for m in (tr, plant, ctrl):
        assert m.initialize(0.0) == 0, m.log()
    h = 0.01
    n = int(round(duration / h))
    X = [plant.get(STATE)]
    U = []
    crashed = None
    u = ctrl.get(UNAMES)
    for k in range(n):
        t = h * k
        U.append(u)
        for nm, v in zip(UNAMES, u):
            plant[nm] = v
        if plant.step(t, h):
            crashed = plant.log()
            break
        X.append(plant.get(STATE))
        assert tr.step(t, h) == 0
        for nm, v in zip(MEAS + REFS, plant.get(MEAS) + tr.get(REFS)):
            ctrl[nm] = v
        assert ctrl.step(t, h) == 0, ctrl.log()
        u = ctrl.get(UNAMES)
    return np.array(X), np.array(U), crashed


_LABELS = {"LQR": ("Quad6LQR", {"feedforward": True})}
for _rd in q6.LQG_READINGS:
    for _dof in (1, 2):
        _LABELS[f"LQG-{_dof}DOF" + ("" if _rd == q6.MAIN_READING else f" {_rd}")] = (
            "Quad6LQG", {"reading": _rd, "dof": _dof, "feedforward": True})


def _shipped_configs():
    from experiments import quad6_study as st

    out = []
    for traj in st.TRAJECTORIES:
        for case in st.CASES:
            for label, _, _ in st.CONTROLLERS:
                out.append((traj, case, label))
    return out


def _python_closed_loop(traj, case, label, duration, seed=0):
    """The same loop on the Python cores, as the pythonfmu FMUs run them under cosim
    (references at ``t + h`` as Trajectory.fmu publishes them)."""
    from experiments import quad6_study as st

    kind, reading = {lab: (k, r) for lab, k, r in st.CONTROLLERS}[label]
    P = qp.QuadrotorParams()
    c = q6run.islam_cases()[case]
    tr = Trajectory(traj)
    r0 = tr.reference(0.0)
    plant = qp.QuadrotorPlant(P, qp.hover_state(*r0), noise_std=np.asarray(c.noise_std), seed=seed)
    sampled = q6.SampledController(q6run.make_controller(kind, reading=reading or q6.MAIN_READING), st.STEP,
                                   P.u_hover)
    h = st.STEP
    X, U, crashed = [plant.x.copy()], [], None
    u = sampled.u
    for k in range(int(round(duration / h))):
        t = h * k
        U.append(u.copy())
        try:
            y = plant.step(u, np.asarray(c.disturbance), h, t=t)
        except qp.QuadrotorCrash as e:
            crashed = str(e)
            break
        X.append(plant.x.copy())
        u = sampled.sample(t, list(y), tr.reference(t + h))
    return np.array(X), np.array(U), crashed


@pytest.mark.parametrize("traj,case,label", _shipped_configs(), ids=lambda v: str(v))
def test_shipped_closed_loops_native_equal_core(native, traj, case, label):
    """Every configuration of systems/quad6_*.ssd, 10 s (the whole 40 s for the main
    2-DOF LQG with noise): the loop of the C models equals the same loop of the Python
    cores bit for bit, and experiments.quad6_inprocess.simulate (references at ``(k + 1) h``,
    not ``k h + h``) to 1e-9."""
    from experiments import quad6_study as st

    duration = 40.0 if (label == "LQG-2DOF" and case == "disturbance+noise") else 10.0
    X, U, crashed = _native_closed_loop(native, traj, case, label, duration)
    Xp, Up, crashed_p = _python_closed_loop(traj, case, label, duration)
    assert (crashed is None) == (crashed_p is None), (crashed, crashed_p)
    if crashed is not None:
        assert crashed_p in crashed
    assert X.shape == Xp.shape and U.shape == Up.shape
    diff = max(float(np.max(np.abs(X - Xp))), float(np.max(np.abs(U - Up))) if len(U) else 0.0)
    core = st.run_inprocess(traj, case, label, duration=duration)
    assert (core.crashed is None) == (crashed is None)
    n = min(len(X), len(core.x))
    dsim = max(float(np.max(np.abs(X[:n] - core.x[:n]))), float(np.max(np.abs(U[:n] - core.u[:n]))))
    _report(f"closed loop {traj} {case} {label} ({duration:g} s{', crashed' if crashed else ''}): same loop "
            f"{diff:.3g}; vs simulate()", dsim)
    assert diff == 0.0
    assert dsim <= TOL


# ---------------------------------------------------------------------------------- through FMUs
def test_shipped_systems_native_fmus_equal_pythonfmu(py_fmus):
    """All 36 systems/quad6_*.ssd through cosim.simulate, 5 s each (the crashing readings crash
    before): the native FMI 2.0 FMUs give the pythonfmu flavour's results bit for bit, and
    the same crash at the same time with the same message."""
    import time
    import warnings

    import cosim

    shipped = sorted((ROOT / "systems").glob("quad6_*.ssd"))
    assert len(shipped) == 36
    worst, crashes, seconds = 0.0, 0, {"fmus": 0.0, "native": 0.0}
    for path in shipped:
        out = {}
        for flavour, folder in (("fmus", py_fmus), ("native", py_fmus / "native")):
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    res, err = cosim.simulate(str(path), fmu_dir=folder, stop_time=5.0), None
                except cosim.FmuCallError as e:
                    res, err = e.result, str(e)
            seconds[flavour] += time.perf_counter() - t0
            out[flavour] = (res, err)
        (a, ea), (b, eb) = out["fmus"], out["native"]
        assert (ea is None) == (eb is None), (path.name, ea, eb)
        if ea is not None:
            crashes += 1
            crash = ea[ea.index("quadrotor crash"):].split("\n")[0]
            assert crash in eb, (crash, eb)
        assert a.names == b.names and len(a) == len(b), path.name
        worst = max(worst, max(float(np.max(np.abs(a[n] - b[n]))) for n in a.names))
    print(f"\n  36 systems x 5 s, native FMI 2.0 vs pythonfmu: max |difference| = {worst:.3g} "
          f"({crashes} crashed alike); cosim time pythonfmu {seconds['fmus']:.1f} s, native {seconds['native']:.1f} s")
    assert worst <= TOL
    assert worst == 0.0
    assert crashes == 4


def _Fmu(path: Path, instance: str, params: dict) -> FmuInstance:
    """One FMU instance through fmpy (FMI 2.0 or 3.0), ``params`` set, out of initialization mode."""
    inst = FmuInstance(path, instance, logging_on=False)
    for k, v in params.items():
        inst.set(k, v)
    inst.f.exitInitializationMode()
    return inst


def _fmu_loop(folder: Path, traj, case, label, k0, n, comps=None):
    """Hand-stepped Gauss-Seidel loop (trajectory, plant, controller) of one study case."""
    from experiments import quad6_study as st

    if comps is None:
        system = st.quad6_system(traj, case, label, fmu_dir=folder)
        comps = [_Fmu(folder / c.source.name, c.name, c.parameters) for c in system.components]
    tr, pl, ct = comps
    rows = []
    for k in range(k0, k0 + n):
        t = 0.01 * k
        tr.step(t, 0.01)
        r = tr.get(REFS)
        pl.put(UNAMES, ct.get(UNAMES))
        pl.step(t, 0.01)
        ct.put(MEAS + REFS, pl.get(MEAS) + r)
        ct.step(t, 0.01)
        rows.append(pl.get(STATE + MEAS) + ct.get(UNAMES) + r)
    return comps, rows


@pytest.mark.parametrize("label", ["LQR", "LQG-1DOF", "LQG-2DOF", "LQG-2DOF matlab"])
def test_fmi3_equals_fmi2_equals_pythonfmu_and_states_replay(py_fmus, label):
    """2.5 s of the noisy helix hand-stepped through fmpy in the three flavours: the same
    numbers; in each flavour the FMU states saved at 1.5 s (also serialized to bytes and
    back) replay the same 1 s of future."""
    runs = {}
    for folder in (py_fmus, py_fmus / "native", py_fmus / "fmi3"):
        comps, rows = _fmu_loop(folder, "helix", "disturbance+noise", label, 0, 150)
        try:
            saved = [c.f.getFMUState() for c in comps]
            _, first = _fmu_loop(folder, None, None, None, 150, 100, comps)
            for c, s_ in zip(comps, saved):
                c.f.setFMUState(s_)
            _, again = _fmu_loop(folder, None, None, None, 150, 100, comps)
            assert again == first, folder.name
            for c, s_ in zip(comps, saved):  # serialized to bytes and back
                if c.fmi3:
                    c.f.setFMUState(c.f.deserializeFMUState(c.f.serializeFMUState(s_)))
                else:
                    c.f.setFMUstate(c.f.deSerializeFMUstate(c.f.serializeFMUstate(s_)))
            _, again = _fmu_loop(folder, None, None, None, 150, 100, comps)
            assert again == first, folder.name
        finally:
            for c in comps:
                c.close()
        runs[folder.name] = np.array(rows + first)
    assert np.std(runs["fmus"][:, 12]) > 0  # noisy measurements
    d_native = float(np.max(np.abs(runs["native"] - runs["fmus"])))
    d_fmi3 = float(np.max(np.abs(runs["fmi3"] - runs["native"])))
    print(f"\n  {label}, 2.5 s through fmpy: max |native FMI 2.0 - pythonfmu| = {d_native:.3g}, "
          f"max |FMI 3.0 - FMI 2.0| = {d_fmi3:.3g}")
    assert d_native == 0.0 and d_fmi3 == 0.0


def test_native_fmu_crash_is_fmi2_error_with_the_message(py_fmus):
    """The thrust-cut crash of test_quad6_study through the native FMUs: fmi2Error, same message."""
    import cosim
    from experiments import quad6_study as st

    s = st.quad6_system("circle", "disturbance+noise", "LQG-1DOF", fmu_dir=py_fmus / "native", duration=3.0)
    s.component("plant").parameters["dU1"] = -20.0
    with pytest.warns(UserWarning), pytest.raises(
            cosim.FmuCallError, match=r"(?s)fmi2DoStep failed for component 'plant'.*returned fmi2Error.*"
                                      r"quadrotor crash at t = 0\.27 s: below the floor z_floor = 0 m \(z = -") as ei:
        cosim.simulate(s)
    assert ei.value.result is not None and len(ei.value.result) > 10


@pytest.mark.parametrize("component,params,text", [
    ("controller", {"reading": "fancy"},
     "parameter reading = 'fancy': expected one of ['matlab', 'matlab_qxu_neg', 'state_reference']"),
    ("controller", {"dof": 1, "reading": "nope"}, "parameter reading = 'nope': expected one of"),
    ("trajectory", {"kind": "spiral"}, "parameters: kind must be one of ('circle', 'helix'), got 'spiral'"),
    ("plant", {"kf": 0.0}, "QuadrotorParams: kf must be > 0 (it divides in the model), got 0.0"),
    ("plant", {"z0": -1.0}, "initial state: quadrotor crash at t = 0 s: below the floor z_floor = 0 m (z = -1)"),
])
def test_bad_parameters_native_fmu_error_as_pythonfmu(py_fmus, component, params, text):
    """fmi2ExitInitializationMode fails in both flavours with the same text (pythonfmu adds the
    exception's class name and a traceback)."""
    import warnings

    import cosim
    from experiments import quad6_study as st

    msgs = {}
    for folder in (py_fmus, py_fmus / "native"):
        s = st.quad6_system("circle", "clean", "LQG-2DOF", fmu_dir=folder, duration=0.1)
        s.component(component).parameters.update(params)
        with warnings.catch_warnings(), pytest.raises(cosim.FmuCallError, match="fmi2ExitInitializationMode") as ei:
            warnings.simplefilter("ignore")
            cosim.simulate(s)
        msgs[folder.name] = str(ei.value)
    assert f"initialization failed: {text}" in msgs["native"], msgs["native"]
    assert text in msgs["fmus"], msgs["fmus"]


# ---------------------------------------------------------------------------------- fuzz
def fuzz(name: str, library: str, fmu: str, resources: str, seed: int, episodes: int) -> str:
    """Random parameters (declared ranges and their edges), inputs and step sizes on one
    native model; returns a summary.  Run in a subprocess: a crash fails the test, not pytest."""
    from fmpy import read_model_description

    variables = list(read_model_description(fmu).modelVariables)
    lib = ctypes.CDLL(library)
    for fn, res, args in (("shim_log_text", ctypes.c_char_p, None), ("shim_data_size", ctypes.c_size_t, None),
                          ("shim_offset", ctypes.c_size_t, None), ("shim_env_size", ctypes.c_size_t, None),
                          ("shim_env_init", None, [ctypes.c_void_p, ctypes.c_void_p]),
                          ("shim_set_context", None, [ctypes.c_char_p]),
                          ("qf_set_start_values", None, [ctypes.c_void_p]),
                          ("qf_initialize", ctypes.c_int, [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]),
                          ("qf_do_step", ctypes.c_int, [ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                                                        ctypes.c_void_p])):
        f = getattr(lib, fn)
        f.restype = res
        if args is not None:
            f.argtypes = args
    rng = np.random.default_rng(seed)
    outputs = [v.name for v in variables if v.causality == "output"]
    counts = {"ok": 0, "init_error": 0, "step_error": 0, "steps": 0}
    strings = ["circle", "helix", "", "x" * 4000, "state_reference", "matlab", "matlab_qxu_neg", "\x01'\"\\", "é"]

    def value(v):
        lo = float(v.min) if v.min is not None else -1e6
        hi = float(v.max) if v.max is not None else 1e6
        if v.type == "Real":
            if rng.random() < 0.8:  # mostly a plausible value, sometimes an edge
                return float(np.clip(float(v.start or 0.0) * rng.uniform(0.5, 2.0) + 0.01 * rng.normal(), lo, hi))
            return float(np.clip(rng.choice([lo, hi, 0.0, rng.uniform(lo, hi), 1e-300, -1e-300]), lo, hi))
        if v.type == "Integer":
            lo, hi = max(int(lo), -2**31), min(int(hi), 2**31 - 1)
            return int(rng.choice([lo, hi, int(rng.integers(lo, hi, endpoint=True))]))
        if v.type == "Boolean":
            return int(rng.integers(0, 2))
        return str(rng.choice(strings))

    for _ in range(episodes):
        m = NativeModel(lib, variables, Path(resources))
        for v in variables:
            if v.causality == "parameter" and rng.random() < 0.15:
                if v.name == "substeps":
                    m[v.name] = int(rng.integers(1, 20))
                else:
                    m[v.name] = value(v)
        if m.initialize(float(rng.choice([0.0, 1e-3, -5.0, 1e6]))) != 0:
            counts["init_error"] += 1
            assert m.step(0.0, 0.01) == 3
            continue
        t = 0.0
        for _k in range(int(rng.integers(1, 200))):
            for v in variables:
                if v.causality == "input" and rng.random() < 0.5:
                    m[v.name] = value(v) if rng.random() < 0.02 else float(v.start or 0.0) + 0.01 * rng.normal()
            h = float(rng.choice([0.01] * 150 + [0.005, 0.0, 1e-9, 0.02, 1.0, rng.uniform(0, 0.01)]))
            st = m.step(t, h)
            counts["steps"] += 1
            assert st in (0, 3), st
            if st:
                counts["step_error"] += 1
                assert m.log().strip(), "an error without a message"
                break
            vals = m.get(outputs)
            assert all(np.isfinite(vals)), (name, dict(zip(outputs, vals)))
            t += h
        else:
            counts["ok"] += 1
    return f"{name}: {episodes} episodes, {counts}"


@pytest.mark.parametrize("name", MODELS)
def test_fuzz_native_model_in_its_own_process(native, py_fmus, name):
    import sys

    code = ("import sys; sys.path[:0] = [%r, %r]; import test_native_quad6 as t; "
            "print(t.fuzz(%r, %r, %r, %r, 5, 60))" % (str(ROOT), str(ROOT / "tests"), name,
                                                      str(native.library[name]), str(py_fmus / f"{name}.fmu"),
                                                      str(native.resources)))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert r.returncode == 0, f"fuzz of {name} failed (exit {r.returncode}):\n{r.stdout}\n{r.stderr[-3000:]}"
    print("\n  fuzz " + r.stdout.strip())


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
@pytest.mark.parametrize("name,flavour,start", [
    ("Quadrotor6DOF", "native", {"noise_pos": 0.01, "noise_rate": 0.02, "seed": 9, "U2": 1e-3}),
    ("Quad6LQG", "fmi3", {"dof": 1, "z_meas": 1.1, "x_ref": 0.3}),
])
def test_source_only_copy_rebuilds_and_runs_equal(py_fmus, tmp_path, name, flavour, start):
    """The FMU's sources/ (model, quad6_util, prng, qjson, layer) rebuild with
    fmpy.build.build_platform_binary and give the same results."""
    import zipfile

    import fmpy
    from fmpy.build import build_platform_binary

    fmu = py_fmus / flavour / f"{name}.fmu"
    d = tmp_path / "src"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(d)
    shutil.rmtree(d / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(str(d), build_dir=str(tmp_path / "build"))
    kw = dict(stop_time=1.0, output_interval=0.01, start_values=start)
    rebuilt = fmpy.simulate_fmu(str(d), **kw)
    original = fmpy.simulate_fmu(str(fmu), **kw)
    assert len(original) == 101
    for n in original.dtype.names:
        assert np.array_equal(rebuilt[n], original[n]), n
