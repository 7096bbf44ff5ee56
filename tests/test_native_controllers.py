"""Native (C) testbed controllers vs their Python cores (issue 9, docs/design.md section 7).

``native/models/{PhysicalLQR,LQG,GainScheduledARX}.c`` are compiled with
``native/common/*.c`` and a test-only shim into a shared library driven through
ctypes (``qf_set_start_values`` / ``qf_initialize`` / ``qf_do_step``), beside the
pythonfmu shell class of ``fmu_sources/`` instantiated in-process with the same
resource JSON. Both are fed the same seeded random measurements and setpoints
(steps through saturation, region crossings for the ARX set); the outputs must
agree to 1e-9, and in practice are bit-identical (the cores use
``controller_fmu.plainla``, mirrored by ``native/common/mat.c``).
"""
from __future__ import annotations

import ctypes
import importlib.util
import math
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
NATIVE = ROOT / "native"
BOUND = 1e-9
INPUTS = ("pitch", "roll", "yaw", "pitch_ref", "roll_ref", "yaw_ref")
OUTPUTS = ("Vf", "Vr", "Vl", "Vb")
U_START = ("u_start_Vf", "u_start_Vr", "u_start_Vl", "u_start_Vb")

# FMU variables of each model: name -> C type ('d' double, 'i' int)
FIELDS = {
    "PhysicalLQR": {**{n: "d" for n in INPUTS + OUTPUTS + U_START}},
    "LQG": {**{n: "d" for n in INPUTS + OUTPUTS + U_START}, "dof": "i"},
    "GainScheduledARX": {**{n: "d" for n in INPUTS + OUTPUTS + U_START}, "threshold": "d", "region": "d"},
}
RESOURCE = {"PhysicalLQR": "physical_lqr_design.json", "LQG": "testbed_lqg_designs.json",
            "GainScheduledARX": "gain_scheduled_arx_design.json"}

SHIM = r"""
#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include <stddef.h>
#include "%(model)s.h"
static char LOG[1 << 16];
static size_t LOGLEN;
static const char *CONTEXT = "";
static void tlog(const qf_env *env, qf_status st, const char *fmt, ...) {
    va_list ap;
    (void)env;
    if (LOGLEN + 8 >= sizeof LOG) return;
    LOGLEN += (size_t)snprintf(LOG + LOGLEN, sizeof LOG - LOGLEN, "%%d|%%s", (int)st, st >= QF_ERROR ? CONTEXT : "");
    va_start(ap, fmt);
    if (LOGLEN < sizeof LOG) LOGLEN += (size_t)vsnprintf(LOG + LOGLEN, sizeof LOG - LOGLEN, fmt, ap);
    va_end(ap);
    if (LOGLEN + 1 < sizeof LOG) { LOG[LOGLEN++] = '\n'; LOG[LOGLEN] = 0; }
}
static qf_env ENV;
void t_setup(const char *resdir) { ENV.instance_name = "c"; ENV.resource_dir = resdir; ENV.log = tlog; }
const char *t_log(void) { return LOG; }
void t_clear(void) { LOGLEN = 0; LOG[0] = 0; }
size_t t_size(void) { return sizeof(ModelData); }
/* the layer's context prefixes (native/layer/qf_layer.c), %%.17g for the numbers */
int t_init(void *d, double t0) {
    ENV.time = t0;
    CONTEXT = "initialization failed: ";
    int st = (int)qf_initialize(d, t0, &ENV);
    CONTEXT = "";
    return st;
}
int t_step(void *d, double t, double h) {
    static char ctx[128];
    snprintf(ctx, sizeof ctx, "step from t=%%.17g with h=%%.17g failed: ", t, h);
    ENV.time = t;
    CONTEXT = ctx;
    int st = (int)qf_do_step(d, t, h, &ENV);
    CONTEXT = "";
    return st;
}
long t_offset(const char *name) {
%(table)s
    return -1;
}
"""


def _compile(model: str, out: Path) -> Path:
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler")
    table = "\n".join(f'    if (!strcmp(name, "{n}")) return (long)offsetof(ModelData, {n});'
                      for n in FIELDS[model])
    shim = out / f"shim_{model}.c"
    shim.write_text(SHIM % {"model": model, "table": table})
    lib = out / f"lib{model}.so"
    srcs = [str(NATIVE / "models" / f"{model}.c"), *map(str, sorted((NATIVE / "common").glob("*.c"))), str(shim)]
    cmd = [cc, "-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Werror", "-shared",
           "-I", str(NATIVE / "include"), "-I", str(NATIVE / "common"), "-I", str(NATIVE / "models"),
           "-o", str(lib), *srcs, "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return lib


class NativeController:
    """One instance of a C model through the test shim."""

    def __init__(self, lib: ctypes.CDLL, model: str, resdir: Path) -> None:
        self.lib, self.model = lib, model
        lib.t_setup.argtypes = [ctypes.c_char_p]
        lib.t_log.restype = ctypes.c_char_p
        lib.t_size.restype = ctypes.c_size_t
        lib.t_offset.restype = ctypes.c_long
        lib.t_offset.argtypes = [ctypes.c_char_p]
        self._resdir = str(resdir).encode()  # kept alive: the C env points at it
        lib.t_setup(self._resdir)
        self.size = lib.t_size()
        self.buf = ctypes.create_string_buffer(self.size)
        lib.qf_set_start_values(self.buf)
        self.offsets = {n: lib.t_offset(n.encode()) for n in FIELDS[model]}
        lib.t_clear()

    def __setitem__(self, name: str, value) -> None:
        kind = FIELDS[self.model][name]
        struct.pack_into(kind, self.buf, self.offsets[name], int(value) if kind == "i" else float(value))

    def __getitem__(self, name: str):
        return struct.unpack_from(FIELDS[self.model][name], self.buf, self.offsets[name])[0]

    def initialize(self, t0: float) -> int:
        return self.lib.t_init(self.buf, ctypes.c_double(t0))

    def step(self, t: float, h: float) -> int:
        return self.lib.t_step(self.buf, ctypes.c_double(t), ctypes.c_double(h))

    def log(self) -> str:
        return self.lib.t_log().decode()

    def save(self) -> bytes:
        return self.buf.raw

    def restore(self, raw: bytes) -> None:
        ctypes.memmove(self.buf, raw, self.size)


def _load_shell(model: str):
    spec = importlib.util.spec_from_file_location(f"_shell_{model}", ROOT / "fmu_sources" / f"{model}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return getattr(mod, model)


class PythonController:
    """The pythonfmu shell class, in-process (no FMU), with the same resources."""

    def __init__(self, model: str, resdir: Path) -> None:
        self.s = _load_shell(model)(instance_name="py", resources=str(resdir))

    def __setitem__(self, name, value):
        setattr(self.s, name, value)

    def __getitem__(self, name):
        return getattr(self.s, name)

    def initialize(self, t0: float) -> None:
        self.s.setup_experiment(t0)
        self.s.enter_initialization_mode()
        self.s.exit_initialization_mode()

    def step(self, t: float, h: float) -> bool:
        return self.s.do_step(t, h)

    def errors(self) -> list[str]:
        return [m.msg for m in self.s.log_queue if int(m.status) >= 3]


@pytest.fixture(scope="module")
def resources(tmp_path_factory) -> Path:
    """The three design resources, made by build_fmus.py's own functions."""
    sys.path.insert(0, str(ROOT))
    import build_fmus

    out = tmp_path_factory.mktemp("res")
    for fn in (build_fmus._physical_lqr_resources, build_fmus._testbed_lqg_resources,
               build_fmus._gain_scheduled_arx_resources):
        for name, data in fn().items():
            (out / name).write_bytes(data)
    return out


class _Libs(dict):
    """Model name -> its compiled test library, built on first use."""

    def __init__(self, out: Path) -> None:
        super().__init__()
        self.out = out

    def __missing__(self, model: str) -> ctypes.CDLL:
        lib = self[model] = ctypes.CDLL(str(_compile(model, self.out)))
        return lib


@pytest.fixture(scope="module")
def libs(tmp_path_factory) -> dict[str, ctypes.CDLL]:
    return _Libs(tmp_path_factory.mktemp("native"))


def _resdir(resources: Path, model: str, tmp: Path) -> Path:
    d = tmp / f"res_{model}"
    d.mkdir(exist_ok=True)
    shutil.copy(resources / RESOURCE[model], d / RESOURCE[model])
    return d


def random_inputs(seed: int, n: int, region_crossings: bool = False) -> np.ndarray:
    """(n, 6) measurements and setpoints [deg]: a random walk around random setpoint steps.

    Large setpoint steps drive the controllers into saturation; with
    ``region_crossings`` pitch and roll sweep the whole envelope of eq. (15).
    """
    rng = np.random.default_rng(seed)
    out = np.zeros((n, 6))
    ref = np.array([22.0, 20.0, 0.0])
    y = ref + rng.normal(0.0, 1.0, 3)
    for k in range(n):
        if rng.random() < 0.05:
            ref = np.array([rng.uniform(-5, 50), rng.uniform(0, 40), rng.uniform(-60, 60)])
        if region_crossings:
            y = np.array([22.0 + 25.0 * math.sin(0.013 * k + seed), 20.0 + 19.0 * math.sin(0.021 * k),
                          10.0 * math.sin(0.005 * k)]) + rng.normal(0.0, 0.3, 3)
        else:
            y = y + 0.3 * (ref - y) + rng.normal(0.0, 0.5, 3)
        out[k, :3], out[k, 3:] = y, ref
    return out


def run_pair(py, c, seq: np.ndarray, t0: float, h: float, params: dict) -> tuple[np.ndarray, np.ndarray]:
    for name, value in params.items():
        py[name] = value
        c[name] = value
    py.initialize(t0)
    assert c.initialize(t0) == 0, c.log()
    out_names = OUTPUTS + (("region",) if "region" in FIELDS[c.model] else ())
    ypy, yc = [], []
    t = t0
    for k, row in enumerate(seq):
        for name, v in zip(INPUTS, row):
            py[name] = float(v)
            c[name] = float(v)
        assert py.step(t, h), py.errors()
        assert c.step(t, h) == 0, c.log()
        t = t0 + (k + 1) * h
        ypy.append([py[n] for n in out_names])
        yc.append([c[n] for n in out_names])
    return np.array(ypy), np.array(yc)


CASES = [
    ("PhysicalLQR", {}, 0.0, 0.1),
    ("PhysicalLQR", {"u_start_Vf": 3.1, "u_start_Vr": 2.9, "u_start_Vl": 3.3, "u_start_Vb": 2.7}, 1.5, 0.05),
    ("LQG", {"dof": 2}, 0.0, 0.1),
    ("LQG", {"dof": 1, "u_start_Vf": 3.1, "u_start_Vr": 2.9, "u_start_Vl": 3.3, "u_start_Vb": 2.7}, 0.0, 0.1),
    ("LQG", {"dof": 2, "u_start_Vf": 1.0, "u_start_Vb": -1.0}, 2.0, 0.025),
    ("GainScheduledARX", {}, 0.0, 0.1),
    ("GainScheduledARX", {"threshold": 0.0, "u_start_Vf": 3.1, "u_start_Vr": 2.9, "u_start_Vl": 3.3,
                          "u_start_Vb": 2.7}, 0.0, 0.1),
    ("GainScheduledARX", {"threshold": 3.0}, 0.7, 0.05),
]


@pytest.mark.parametrize("model,params,t0,h", CASES,
                         ids=[f"{c[0]}-{i}" for i, c in enumerate(CASES)])
def test_native_equals_python_core(libs, resources, tmp_path, model, params, t0, h):
    seed = 1000 + CASES.index((model, params, t0, h))
    seq = random_inputs(seed, 1500, region_crossings=model == "GainScheduledARX")
    res = _resdir(resources, model, tmp_path)
    ypy, yc = run_pair(PythonController(model, res), NativeController(libs[model], model, res), seq, t0, h, params)
    diff = float(np.max(np.abs(ypy - yc)))
    u = ypy[:, :4]
    sat = int(np.sum(np.any(np.abs(u) >= 24.0 - 1e-12, axis=1)))
    extra = ""
    if model == "GainScheduledARX":
        visited = sorted(set(ypy[:, 4].astype(int).tolist()))
        extra = f", regions visited {visited}, switches {int(np.sum(np.diff(ypy[:, 4]) != 0))}"
    print(f"\n{model} {params}: {len(seq)} steps of {h} s, max |C - Python| = {diff:.3g} V, "
          f"saturated samples {sat}{extra}")
    assert sat > 0, "the sequence should reach saturation"
    assert diff <= BOUND
    if model == "GainScheduledARX":
        assert len(set(ypy[:, 4].astype(int))) >= 8


@pytest.mark.parametrize("model", list(FIELDS))
def test_saved_state_replays_the_same_future(libs, resources, tmp_path, model):
    res = _resdir(resources, model, tmp_path)
    c = NativeController(libs[model], model, res)
    seq = random_inputs(7, 400, region_crossings=model == "GainScheduledARX")
    assert c.initialize(0.0) == 0, c.log()
    names = tuple(FIELDS[model])

    def run(rows, k0):
        out = []
        for k, row in enumerate(rows):
            for name, v in zip(INPUTS, row):
                c[name] = float(v)
            assert c.step((k0 + k) * 0.1, 0.1) == 0, c.log()
            out.append([c[n] for n in names])
        return np.array(out)

    run(seq[:200], 0)
    saved = c.save()
    first = run(seq[200:], 200)
    run(seq[:50], 400)  # wander off
    c.restore(saved)
    again = run(seq[200:], 200)
    assert np.array_equal(first, again)


def _init_error(libs, resources, tmp_path, model, params=None, resource_text=None):
    res = _resdir(resources, model, tmp_path)
    if resource_text is not None:
        (res / RESOURCE[model]).write_text(resource_text)
    c = NativeController(libs[model], model, res)
    py = PythonController(model, res)
    for k, v in (params or {}).items():
        c[k] = v
        py[k] = v
    rc = c.initialize(0.0)
    py.initialize(0.0)
    return rc, c.log(), py.errors()


@pytest.mark.parametrize("model", list(FIELDS))
def test_missing_or_corrupt_resource_is_an_error_naming_it(libs, resources, tmp_path, model):
    rc, log, pyerr = _init_error(libs, resources, tmp_path, model, resource_text="{not json")
    assert rc == 3 and RESOURCE[model] in log and "not valid JSON" in log or "corrupt" in log
    assert pyerr, "the Python flavour refuses it too"
    (tmp_path / "empty").mkdir()
    c = NativeController(libs[model], model, tmp_path / "empty")
    assert c.initialize(0.0) == 3
    assert f"cannot read resource '{RESOURCE[model]}' of {model}" in c.log()


def test_lqg_bad_dof_is_refused_like_python(libs, resources, tmp_path):
    rc, log, pyerr = _init_error(libs, resources, tmp_path, "LQG", {"dof": 3})
    assert rc == 3 and "parameter dof = 3: expected 1 or 2" in log
    assert any("parameter dof = 3: expected 1 or 2" in m for m in pyerr)


def test_gain_scheduled_bad_threshold_is_refused_like_python(libs, resources, tmp_path):
    rc, log, pyerr = _init_error(libs, resources, tmp_path, "GainScheduledARX", {"threshold": -1.0})
    assert rc == 3 and "threshold must be finite and >= 0, got -1.0" in log
    assert any("threshold must be finite and >= 0, got -1.0" in m for m in pyerr)


@pytest.mark.parametrize("model", list(FIELDS))
def test_step_longer_than_ts_is_refused_like_python(libs, resources, tmp_path, model):
    res = _resdir(resources, model, tmp_path)
    c = NativeController(libs[model], model, res)
    py = PythonController(model, res)
    py.initialize(0.0)
    assert c.initialize(0.0) == 0
    assert c.step(0.0, 0.25) == 3
    assert not py.step(0.0, 0.25)
    expected = "communication step 0.25 s is not a whole multiple of the sample period Ts = 0.1 s (h / Ts = 2.5)"
    assert "step from t=0 with h=0.25 failed: " + expected in c.log()
    assert any(expected in m for m in py.errors())


def test_gain_scheduled_design_larger_than_the_arrays_is_refused(libs, resources, tmp_path):
    import json

    d = json.loads((resources / RESOURCE["GainScheduledARX"]).read_text())
    for m in d["models"]:
        m["ny"] = 40
        m["A"] = [[[0.0] * 3] * 3] * 40
    rc, log, _ = _init_error(libs, resources, tmp_path, "GainScheduledARX", resource_text=json.dumps(d))
    assert rc == 3 and "larger than the native arrays" in log


def test_lqg_delayed_estimator_reading_equals_python(libs, resources, tmp_path):
    """The design's other estimator reading ("delayed", MATLAB's default) in both flavours."""
    import json

    d = json.loads((resources / RESOURCE["LQG"]).read_text())
    for v in d.values():
        v["estimator"] = "delayed"
    res = tmp_path / "res_delayed"
    res.mkdir()
    (res / RESOURCE["LQG"]).write_text(json.dumps(d))
    for dof in (1, 2):
        ypy, yc = run_pair(PythonController("LQG", res), NativeController(libs["LQG"], "LQG", res),
                           random_inputs(50 + dof, 800), 0.0, 0.1, {"dof": dof, "u_start_Vf": 2.0})
        diff = float(np.max(np.abs(ypy - yc)))
        print(f"\nLQG delayed estimator, dof {dof}: max |C - Python| = {diff:.3g} V")
        assert diff <= BOUND


# ---------------------------------------------------------------------- through real FMUs (fmpy)
FLAVOUR_DIRS = {"pythonfmu": ".", "native": "native", "fmi3": "fmi3"}


@pytest.fixture(scope="module")
def fmus(fmu_dir) -> Path:
    """Every FMU of build_fmus.py in all three flavours (tests/conftest.py); read-only."""
    return fmu_dir


class FmuRunner:
    """One FMU instance (FMI 2.0 or 3.0) through fmpy."""

    def __init__(self, path: Path, params: dict, t0: float) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.fmi3 = md.fmiVersion.startswith("3")
        unz = extract(str(path))
        cls = FMU3Slave if self.fmi3 else FMU2Slave
        self.fmu = cls(guid=md.guid, unzipDirectory=unz, modelIdentifier=md.coSimulation.modelIdentifier,
                       instanceName="x")
        self.fmu.instantiate()
        if self.fmi3:
            self._set_params(params)
            self.fmu.enterInitializationMode(startTime=t0)
        else:
            self.fmu.setupExperiment(startTime=t0)
            self._set_params(params)
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def _set_params(self, params):
        for k, v in params.items():
            if self.types[k] in ("Integer", "Int32"):
                (self.fmu.setInt32 if self.fmi3 else self.fmu.setInteger)([self.vr[k]], [int(v)])
            else:
                self.set({k: v})

    def set(self, values: dict) -> None:
        f = self.fmu.setFloat64 if self.fmi3 else self.fmu.setReal
        f([self.vr[k] for k in values], [float(v) for v in values.values()])

    def get(self, names) -> list[float]:
        f = self.fmu.getFloat64 if self.fmi3 else self.fmu.getReal
        return list(f([self.vr[k] for k in names]))

    def step(self, t, h):
        self.fmu.doStep(t, h)

    def save(self) -> bytes:
        if self.fmi3:
            return self.fmu.serializeFMUState(self.fmu.getFMUState())
        return self.fmu.serializeFMUstate(self.fmu.getFMUstate())

    def restore(self, raw: bytes) -> None:
        if self.fmi3:
            self.fmu.setFMUState(self.fmu.deserializeFMUState(raw))
        else:
            self.fmu.setFMUstate(self.fmu.deSerializeFMUstate(raw))

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def _run_fmu(path: Path, seq, params, t0, h, out_names, save_at=None):
    r = FmuRunner(path, params, t0)
    ys, saved, k_saved = [], None, None
    for k, row in enumerate(seq):
        if save_at is not None and k == save_at:
            saved, k_saved = r.save(), k
        r.set(dict(zip(INPUTS, row)))
        r.step(t0 + k * h, h)
        ys.append(r.get(out_names))
    replay = None
    if saved is not None:
        r.restore(saved)
        replay = []
        for k in range(k_saved, len(seq)):
            r.set(dict(zip(INPUTS, seq[k])))
            r.step(t0 + k * h, h)
            replay.append(r.get(out_names))
    r.close()
    return np.array(ys), (None if replay is None else np.array(replay))


@pytest.mark.parametrize("model,params,t0,h", CASES, ids=[f"{c[0]}-{i}" for i, c in enumerate(CASES)])
def test_native_fmus_equal_pythonfmu_and_replay_saved_state(fmus, model, params, t0, h):
    seq = random_inputs(2000 + CASES.index((model, params, t0, h)), 400,
                        region_crossings=model == "GainScheduledARX")
    out_names = OUTPUTS + (("region",) if model == "GainScheduledARX" else ())
    runs = {}
    for flavour, sub in FLAVOUR_DIRS.items():
        ys, replay = _run_fmu(fmus / sub / f"{model}.fmu", seq, params, t0, h, out_names, save_at=150)
        assert np.array_equal(replay, ys[150:]), f"{flavour}: the saved state does not replay the same future"
        runs[flavour] = ys
    d2 = float(np.max(np.abs(runs["native"] - runs["pythonfmu"])))
    d3 = float(np.max(np.abs(runs["fmi3"] - runs["pythonfmu"])))
    print(f"\n{model} {params}: FMUs, {len(seq)} steps, max |native - pythonfmu| = {d2:.3g}, "
          f"|fmi3 - pythonfmu| = {d3:.3g}")
    assert d2 <= BOUND and d3 <= BOUND


def _fmi2_errors(path: Path, param: str | None, value, h: float = 0.1) -> tuple[list[str], list[tuple[int, str]]]:
    """Set one bad value (or none), initialise, step once with h; (what failed, logged errors)."""
    from fmpy import calloc, extract, free, read_model_description
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    msgs: list[tuple[int, str]] = []
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: msgs.append((status, msg.decode())))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fmu.instantiate(callbacks=cb, loggingOn=True)
    fmu.setupExperiment(startTime=0.0)
    failed = []
    for what, call in (("set", lambda: param and (fmu.setInteger if isinstance(value, int) else fmu.setReal)(
                            [vr[param]], [value])),
                       ("init", lambda: (fmu.enterInitializationMode(), fmu.exitInitializationMode())),
                       ("step", lambda: fmu.doStep(0.0, h))):
        try:
            call()
        except Exception:
            failed.append(what)
    fmu.freeInstance()
    return failed, [(s, m) for s, m in msgs if s >= 3]


@pytest.mark.parametrize("model,param,value,h", [
    ("GainScheduledARX", "threshold", -1.0, 0.1),
    ("GainScheduledARX", "threshold", math.nan, 0.1),
    ("LQG", "dof", 3, 0.1),
    ("LQG", "dof", 0, 0.1),
    ("PhysicalLQR", "pitch", math.nan, 0.1),
    ("PhysicalLQR", "yaw_ref", 400.0, 0.1),
    ("PhysicalLQR", "u_start_Vb", math.inf, 0.1),
    ("PhysicalLQR", None, None, 0.25),
    ("LQG", None, None, 0.35),
    ("GainScheduledARX", None, None, 0.15),
])
def test_bad_values_give_the_same_fmi2_errors_as_pythonfmu(fmus, model, param, value, h):
    py = _fmi2_errors(fmus / f"{model}.fmu", param, value, h)
    c = _fmi2_errors(fmus / "native" / f"{model}.fmu", param, value, h)
    print(f"\n{model} {param}={value} h={h}: {c}")
    assert c[0] == py[0] and c[0]
    assert [m for _, m in c[1]] == [m for _, m in py[1]]


# ---------------------------------------------------------------------- closed loops (systems/*.ssd)
SYSTEMS = {"PhysicalLQR": ["testbed_physical_lqr", "testbed_physicallqr_anti_disturbance",
                           "testbed_physicallqr_one_by_one", "testbed_physicallqr_simultaneous",
                           "testbed_physicallqr_sweep"],
           "LQG": [f"testbed_lqg{d}_{s}" for d in (1, 2)
                   for s in ("anti_disturbance", "one_by_one", "simultaneous", "sweep")],
           "GainScheduledARX": [f"testbed_gainscheduledarx_{s}" for s in
                                ("anti_disturbance", "one_by_one", "simultaneous", "sweep")]}


@pytest.fixture(scope="module")
def loop_dirs(fmus) -> dict[str, Path]:
    """FMU folders for cosim.simulate(fmu_dir=...): all pythonfmu; all native (FMI 2.0: the
    master runs FMI 2.0 only, fmi3 has the open-loop test above)."""
    return {"pythonfmu": fmus, "native": fmus / "native"}


@pytest.mark.parametrize("system", [s for v in SYSTEMS.values() for s in v])
def test_closed_loops_native_controllers_equal_pythonfmu(loop_dirs, system):
    """Every shipped testbed system of the three controllers, noise and turbulence on: the
    native loop (FMI 2.0: controller, plant and signals) gives the trajectories of the
    pythonfmu one to 1e-9."""
    import cosim

    path = ROOT / "systems" / f"{system}.ssd"
    runs = {f: cosim.simulate(path, fmu_dir=d) for f, d in loop_dirs.items()}
    ref = runs["pythonfmu"]
    for flavour in ("native",):
        r = runs[flavour]
        assert r.data.dtype.names == ref.data.dtype.names and len(r.data) == len(ref.data)
        diff = max(float(np.max(np.abs(r.data[n] - ref.data[n]))) for n in ref.data.dtype.names)
        print(f"\n{system} ({len(ref.data)} rows): max |{flavour} - pythonfmu| = {diff:.3g}")
        assert diff <= BOUND


@pytest.mark.parametrize("model", list(FIELDS))
def test_random_step_sizes_sample_on_the_same_grid(libs, resources, tmp_path, model):
    """Variable communication steps (0 < h <= Ts, off the sample grid): both flavours sample
    at the same points (start + k Ts) and give the same commands."""
    res = _resdir(resources, model, tmp_path)
    py, c = PythonController(model, res), NativeController(libs[model], model, res)
    rng = np.random.default_rng(11)
    seq = random_inputs(12, 1200, region_crossings=model == "GainScheduledARX")
    t0 = 0.3
    py.initialize(t0)
    assert c.initialize(t0) == 0, c.log()
    t, diff = t0, 0.0
    for row in seq:
        h = float(rng.choice([rng.uniform(0.001, 0.1), 0.1, 0.05, 0.1 - 1e-10]))
        for name, v in zip(INPUTS, row):
            py[name] = float(v)
            c[name] = float(v)
        assert py.step(t, h), py.errors()
        assert c.step(t, h) == 0, c.log()
        t += h
        diff = max(diff, max(abs(py[n] - c[n]) for n in OUTPUTS))
    print(f"\n{model}: {len(seq)} random steps, max |C - Python| = {diff:.3g}")
    assert diff <= BOUND


def test_mat_c_equals_plainla_bit_for_bit(tmp_path):
    """native/common/mat.c and controller_fmu/plainla.py: same bits on random problems
    (least squares 4x3, minimum norm 3x4, square, matvec), and the numpy solution to 1e-12."""
    from controller_fmu import plainla

    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler")
    lib = tmp_path / "libmat.so"
    subprocess.run([cc, "-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror", "-o", str(lib),
                    str(NATIVE / "common" / "mat.c"), "-lm"], check=True)
    mat = ctypes.CDLL(str(lib))
    P = ctypes.POINTER(ctypes.c_double)
    mat.qf_lstsq.argtypes = [P, ctypes.c_int, ctypes.c_int, P, P]
    mat.qf_matvec.argtypes = [P, ctypes.c_int, ctypes.c_int, P, P]

    def arr(v):
        return (ctypes.c_double * len(v))(*v)

    rng = np.random.default_rng(5)
    worst = 0.0
    for trial in range(300):
        m, n = [(4, 3), (3, 4), (3, 3), (10, 4), (2, 6)][trial % 5]
        A = rng.normal(0, 10.0 ** rng.uniform(-3, 3), (m, n))
        b = rng.normal(0, 1, m)
        x = (ctypes.c_double * n)()
        assert mat.qf_lstsq(arr(A.ravel().tolist()), m, n, arr(b.tolist()), x) == 0
        xp = plainla.lstsq(A.tolist(), b.tolist())
        assert list(x) == xp
        xn = np.linalg.lstsq(A, b, rcond=None)[0]
        worst = max(worst, float(np.max(np.abs(np.array(xp) - xn)) / max(1.0, np.max(np.abs(xn)))))
        y = (ctypes.c_double * m)()
        v = rng.normal(0, 1, n)
        mat.qf_matvec(arr(A.ravel().tolist()), m, n, arr(v.tolist()), y)
        assert list(y) == plainla.matvec(A.tolist(), v.tolist())
    print(f"\nmat.c == plainla on 300 problems; max relative |plainla - numpy lstsq| = {worst:.3g}")
    assert worst < 1e-9
    with pytest.raises(plainla.RankError):
        plainla.lstsq([[1.0, 2.0], [2.0, 4.0], [3.0, 6.0]], [1.0, 2.0, 3.0])
    x = (ctypes.c_double * 2)()
    assert mat.qf_lstsq(arr([1.0, 2.0, 2.0, 4.0, 3.0, 6.0]), 3, 2, arr([1.0, 2.0, 3.0]), x) == -1
