"""The native RBFARXLQR model (native/models/RBFARXLQR.c) equals the Python core to 1e-9.

The model alone: compiled with native/common/*.c and the accessor of tests/helpers/native_model.py
(a qf_env whose log collects messages and whose resource folder holds the design, field offsets
of ModelData) into a shared library and driven through ctypes: qf_set_start_values, qf_initialize,
qf_do_step, as the FMI layers call them. The Python side is controller_fmu.rbfarx_lqr.RbfArxLQRController behind
the sampling logic of fmu_support.testbed_controller_shell.TestbedControllerShell.step, reading the same design
resource (the JSON text build_fmus.py puts into RBFARXLQR.fmu). Then the FMUs of every flavour
(tests/conftest.py fmu_dir) against the pythonfmu one, open loop and in the shipped systems.
"""
from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
import pytest

from controller_fmu.rbfarx_lqr import RbfArxLqrDesign, RbfArxLQRController
from experiments.identification import identify
from helpers.native_model import NativeModel, build_native_model

pytestmark = pytest.mark.skipif(__import__("shutil").which("gcc") is None, reason="needs gcc")

DESIGN_FILE = "rbfarx_lqr_design.json"
VARIABLES = ("pitch", "roll", "yaw", "pitch_ref", "roll_ref", "yaw_ref", "Vf", "Vr", "Vl", "Vb",
             "u_start_Vf", "u_start_Vr", "u_start_Vl", "u_start_Vb")
#: the ModelData fields the tests read besides the variables (DareSolver counters, K)
INTERNAL = (("n_calls", "Long"), ("n_fallback", "Long"), ("nx", "Integer"), ("K", "Real"))
FIELDS = [*((name, "Real") for name in VARIABLES), *INTERNAL]


def native_model(lib: ctypes.CDLL, resource_dir: Path, u_start=(0.0, 0.0, 0.0, 0.0)) -> NativeModel:
    """One ModelData instance of the compiled model (start values, then ``u_start``), driven
    like the FMI layer does, reading its design from ``resource_dir``."""
    nat = NativeModel(lib, FIELDS, resource_dir)
    for name, v in zip(("u_start_Vf", "u_start_Vr", "u_start_Vl", "u_start_Vb"), u_start):
        nat.set(name, v)
    return nat


def outputs(nat: NativeModel) -> list[float]:
    return [nat.get(n) for n in ("Vf", "Vr", "Vl", "Vb")]


class PythonShell:
    """fmu_support.testbed_controller_shell.TestbedControllerShell's sampling around the Python core."""

    def __init__(self, design: RbfArxLqrDesign, u_start, t0: float = 0.0) -> None:
        self.core = RbfArxLQRController(design, u_start=u_start)
        self.Ts, self.start, self.n_samples, self.next_sample = design.Ts, t0, 0, t0
        self.u = list(self.core.u)

    def do_step(self, t: float, h: float, y, ref) -> list[float]:
        if h > self.Ts + 1e-9:
            raise ValueError("step longer than Ts")
        if t + 1e-9 >= self.next_sample:
            self.u = self.core.step(y, ref)
            self.n_samples = max(self.n_samples + 1, math.ceil((t + h - self.start) / self.Ts - 1e-9))
            self.next_sample = self.start + self.n_samples * self.Ts
        return self.u


@pytest.fixture(scope="module")
def design_text() -> str:
    return RbfArxLqrDesign(identify().rbfarx).to_json()  # what build_fmus.py writes into the FMU


@pytest.fixture(scope="module")
def native(tmp_path_factory, design_text):
    out = tmp_path_factory.mktemp("rbfarx")
    lib = build_native_model("RBFARXLQR", FIELDS, out)
    res = out / "resources"
    res.mkdir()
    (res / DESIGN_FILE).write_text(design_text)
    return lib, res


def random_sequences(seed: int, n: int):
    """Measurements: a random walk over the envelope (pitch 2..42, roll 5..35 deg) with noise;
    setpoints: piecewise constant, a new random one every 2..6 s."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array([2.0, 5.0, -20.0]), np.array([42.0, 35.0, 20.0])
    y = np.empty((n, 3))
    ref = np.empty((n, 3))
    cur = rng.uniform(lo, hi)
    r = rng.uniform(lo, hi)
    next_change = 0
    for k in range(n):
        if k >= next_change:
            r = rng.uniform(lo, hi)
            next_change = k + int(rng.integers(20, 60))
        cur = np.clip(cur + 0.15 * (r - cur) * rng.uniform(0, 1) + rng.normal(0.0, 0.4, 3), lo - 3, hi + 3)
        y[k] = cur + rng.normal(0.0, 0.05, 3)
        ref[k] = r
    return y, ref


def run_both(lib, res, design, y, ref, u_start, h: float, t0: float = 0.0):
    nat = native_model(lib, res, u_start)
    assert nat.initialize(t0) == 0, nat.log()
    py = PythonShell(design, u_start, t0)
    uc, up = [outputs(nat)], [list(py.u)]
    for k in range(y.shape[0]):
        t = t0 + k * h
        for name, v in zip(VARIABLES[:6], (*y[k], *ref[k])):
            nat.set(name, v)
        assert nat.step(t, h) == 0, nat.log()
        uc.append(outputs(nat))
        up.append(list(py.do_step(t, h, list(y[k]), list(ref[k]))))
    return np.array(uc), np.array(up), nat, py


def test_native_equals_the_python_core_on_random_sequences(native, design_text):
    lib, res = native
    design = RbfArxLqrDesign.from_json(design_text)
    from helpers.controller_fmus import U_HOME

    worst, worst_K, fallbacks = 0.0, 0.0, []
    for seed in range(6):
        y, ref = random_sequences(seed, 300)
        u_start = tuple(float(v) for v in U_HOME) if seed % 2 == 0 else (0.0, 0.0, 0.0, 0.0)
        h = 0.1 if seed < 4 else 0.05  # two communication steps per sample
        uc, up, nat, py = run_both(lib, res, design, y if h == 0.1 else np.repeat(y, 2, 0),
                                   ref if h == 0.1 else np.repeat(ref, 2, 0), u_start, h)
        assert np.all(np.isfinite(uc))
        worst = max(worst, float(np.abs(uc - up).max()))
        nx = nat.get("nx")
        K = np.array(nat.doubles("K", 4 * nx)).reshape(4, nx)
        worst_K = max(worst_K, float(np.abs(K - py.core.K).max() / np.abs(py.core.K).max()))
        assert nat.get("n_calls") == py.core.solver.n_calls
        fallbacks.append((nat.get("n_fallback"), py.core.solver.n_fallback))
    print(f"\nnative vs Python core: max |dU| {worst:.2e} V, max relative dK {worst_K:.2e}; "
          f"cold starts (C, Python) per run {fallbacks}")
    assert worst <= 1e-9


def test_resource_errors_are_reported(native, tmp_path, design_text):
    import json

    lib, _ = native
    cases = {"missing": (None, "not found"), "garbage": ("\x00{not json", "not valid JSON"),
             "wrong": (json.dumps({"kind": "Other"}), "not an RbfArxLqrDesign")}
    d = json.loads(design_text)
    d["model"]["lam_Y"] = [[-1.0, 1.0]]
    cases["lambda"] = (json.dumps(d), "lambda must be positive")
    d = json.loads(design_text)
    d["model"]["h"] = 20
    cases["too large"] = (json.dumps(d), "too large for the native FMU")
    d = json.loads(design_text)
    del d["Vmax"]
    cases["no Vmax"] = (json.dumps(d), "KeyError: 'Vmax'")
    for name, (text, match) in cases.items():
        res = tmp_path / name.replace(" ", "_")
        res.mkdir()
        if text is not None:
            (res / DESIGN_FILE).write_bytes(text.encode())
        nat = native_model(lib, res)
        assert nat.initialize() == 3, name
        log = nat.log()
        assert DESIGN_FILE in log and match in log, (name, log)
        assert nat.step(0.0, 0.1) == 3 and "not initialised" in nat.log()


def test_step_longer_than_ts_is_an_error(native):
    lib, res = native
    nat = native_model(lib, res)
    assert nat.initialize() == 0
    assert nat.step(0.0, 0.25) == 3
    assert "communication step 0.25 s is not a whole multiple of the sample period Ts = 0.1 s (h / Ts = 2.5)" in nat.log()


def test_state_is_one_memcpy(native, design_text):
    """A copy of ModelData replays the same future (what fmi2Get/SetFMUstate do)."""
    lib, res = native
    y, ref = random_sequences(11, 80)
    nat = native_model(lib, res)
    assert nat.initialize() == 0
    for k in range(40):
        for name, v in zip(VARIABLES[:6], (*y[k], *ref[k])):
            nat.set(name, v)
        assert nat.step(0.1 * k, 0.1) == 0
    saved = nat.save()
    first = []
    for k in range(40, 80):
        for name, v in zip(VARIABLES[:6], (*y[k], *ref[k])):
            nat.set(name, v)
        nat.step(0.1 * k, 0.1)
        first.append(outputs(nat))
    nat.restore(saved)
    again = []
    for k in range(40, 80):
        for name, v in zip(VARIABLES[:6], (*y[k], *ref[k])):
            nat.set(name, v)
        nat.step(0.1 * k, 0.1)
        again.append(outputs(nat))
    assert first == again


# ---------------------------------------------------------------------- the FMUs (fmpy)
@pytest.fixture(scope="module")
def rbfarx_fmus(fmu_dir) -> Path:
    """Every FMU of build_fmus.py (tests/conftest.py): RBFARXLQR in fmus/, fmus/native/ (FMI 2.0),
    fmus/fmi3/; read-only."""
    return fmu_dir


def run_fmu(path: Path, y: np.ndarray, ref: np.ndarray, u_start, h: float = 0.1, save_at: int | None = None):
    """Drive one FMU with fmpy through the input sequences; returns the (N + 1, 4) outputs (and,
    with save_at, the outputs after restoring the FMU state saved before step save_at)."""
    import shutil as _sh

    from fmpy import extract, read_model_description
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(path))
    names_in = list(VARIABLES[:6])
    outs = ["Vf", "Vr", "Vl", "Vb"]
    try:
        if md.fmiVersion.startswith("3"):
            from fmpy.fmi3 import FMU3Slave
            fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                            instanceName="rbfarx")
            fmu.instantiate()
            fmu.enterInitializationMode(startTime=0.0)
            setr, getr = fmu.setFloat64, fmu.getFloat64
        else:
            from fmpy.fmi2 import FMU2Slave
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                            instanceName="rbfarx")
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            setr, getr = fmu.setReal, fmu.getReal
        setr([vr["u_start_" + n] for n in outs], list(u_start))
        fmu.exitInitializationMode()
        res = [getr([vr[n] for n in outs])]
        state, again = None, []
        for k in range(y.shape[0]):
            if k == save_at:
                state = fmu.getFMUState() if hasattr(fmu, "getFMUState") else fmu.getFMUstate()
            setr([vr[n] for n in names_in], [*y[k], *ref[k]])
            fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
            res.append(getr([vr[n] for n in outs]))
        if state is not None:
            (fmu.setFMUState if hasattr(fmu, "setFMUState") else fmu.setFMUstate)(state)
            for k in range(save_at, y.shape[0]):
                setr([vr[n] for n in names_in], [*y[k], *ref[k]])
                fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
                again.append(getr([vr[n] for n in outs]))
        fmu.terminate()
        fmu.freeInstance()
    finally:
        _sh.rmtree(unzip, ignore_errors=True)
    return (np.array(res), np.array(again)) if save_at is not None else np.array(res)


def test_native_fmus_equal_the_pythonfmu_fmu(rbfarx_fmus):
    from helpers.controller_fmus import U_HOME

    u0 = tuple(float(v) for v in U_HOME)
    worst = {}
    for seed in (21, 22):
        y, ref = random_sequences(seed, 200)
        base = run_fmu(rbfarx_fmus / "RBFARXLQR.fmu", y, ref, u0)
        for flavour in ("native", "fmi3"):
            out, replay = run_fmu(rbfarx_fmus / flavour / "RBFARXLQR.fmu", y, ref, u0, save_at=120)
            assert np.all(np.isfinite(out))
            worst[flavour] = max(worst.get(flavour, 0.0), float(np.abs(out - base).max()))
            assert np.array_equal(replay, out[121:])  # the saved state replays the same future
    print(f"\nRBFARXLQR.fmu native FMI 2.0 / FMI 3.0 vs pythonfmu: max |dU| {worst['native']:.2e} / "
          f"{worst['fmi3']:.2e} V")
    assert max(worst.values()) <= 1e-9


# ---------------------------------------------------------------------- closed loops (shipped systems)
@pytest.fixture(scope="module")
def loop_fmus(fmu_dir) -> Path:
    """The FMUs of the testbed RBF-ARX systems, pythonfmu (fmu_dir) and native FMI 2.0 (fmu_dir/native)."""
    return fmu_dir


SYSTEMS = sorted(p.name for p in (Path(__file__).resolve().parent.parent / "systems").glob("testbed_rbfarx*.ssd"))


@pytest.mark.parametrize("name", SYSTEMS)
def test_shipped_rbfarx_systems_natively_equal_the_pythonfmu_run(loop_fmus, name):
    import cosim
    from helpers import ROOT

    base = cosim.simulate(ROOT / "systems" / name, fmu_dir=loop_fmus)
    res = cosim.simulate(ROOT / "systems" / name, fmu_dir=loop_fmus / "native")  # the master is FMI 2.0
    assert res.data.dtype.names == base.data.dtype.names and res.data.shape == base.data.shape
    worst = max(float(np.max(np.abs(res.data[f] - base.data[f]))) for f in base.data.dtype.names)
    print(f"\n{name}: {base.data.shape[0]} rows, max |native - pythonfmu| {worst:.2e}")
    assert worst <= 1e-9
