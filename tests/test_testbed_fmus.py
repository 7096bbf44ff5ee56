"""The testbed FMUs: modelDescription, state save/restore, FMU == core, bad input, self-containment."""
import importlib.util
import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

import cosim
from controller_fmu.physical_lqr import PhysicalLQRController, design_physical_lqr
from experiments.inprocess import run_loop
from experiments.systems import PHYSICAL_LQR_STEPS
from helpers import ROOT, clean_env, system_with_fmus
from helpers.fmi import open_fmu2, texts
from plant_model.params import TestbedParams
from plant_model.testbed import TestbedPlant
from signals.schedule import PulseSchedule, SetpointSchedule

TESTBED_FMUS = ("QuadrotorTestbed", "PhysicalLQR", "Setpoints", "Disturbance")
FIXTURE = Path(__file__).parent / "fmu_fixtures" / "run_testbed_loop.py"
SCHEDULE = "0 22 20 0; 3 30 25 10; 8 22 20 0"
PULSES = "5 1 20 0 0 0"


def _runner():
    spec = importlib.util.spec_from_file_location("run_testbed_loop", FIXTURE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.run


def core_run(schedule, pulses, seed, stop, u_start=(0.0, 0.0, 0.0, 0.0), algorithm="gauss-seidel"):
    return run_loop(TestbedPlant(TestbedParams(), seed=seed), PhysicalLQRController(design_physical_lqr(), u_start),
                    SetpointSchedule.parse(schedule), PulseSchedule.parse(pulses), stop, algorithm=algorithm)


@pytest.mark.parametrize("name", TESTBED_FMUS)
def test_validate_fmu_reports_nothing(fmu_dir, name):
    assert validate_fmu(str(fmu_dir / f"{name}.fmu")) == []


@pytest.mark.parametrize("name", TESTBED_FMUS)
def test_model_description_has_units_descriptions_and_no_feedthrough(fmu_dir, name):
    md = read_model_description(str(fmu_dir / f"{name}.fmu"))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.description
    for v in md.modelVariables:
        assert v.description, f"{name}.{v.name} has no description"
        if v.type == "Real" and v.causality in ("input", "output"):
            assert v.unit, f"{name}.{v.name} has no unit"
    assert md.outputs and all(o.dependencies == [] for o in md.outputs)  # outputs depend on no input
    assert {u.variable.name for u in md.initialUnknowns} == {o.variable.name for o in md.outputs}


def test_contract_names_and_units(fmu_dir):
    """docs/design.md section 4: matching names let a loop connect by name."""
    def vars_of(n):
        md = read_model_description(str(fmu_dir / f"{n}.fmu"))
        return {(v.name, v.causality): v.unit for v in md.modelVariables}
    plant, ctrl = vars_of("QuadrotorTestbed"), vars_of("PhysicalLQR")
    for a in ("pitch", "roll", "yaw"):
        assert plant[(a, "output")] == "deg" and ctrl[(a, "input")] == "deg"
        assert ctrl[(a + "_ref", "input")] == "deg"
        assert vars_of("Setpoints")[(a + "_ref", "output")] == "deg"
    for v in ("Vf", "Vr", "Vl", "Vb"):
        assert plant[(v, "input")] == "V" and plant[("d" + v, "input")] == "V"
        assert ctrl[(v, "output")] == "V"
        assert vars_of("Disturbance")[("d" + v, "output")] == "V"


def test_fmu_loop_equals_the_pure_cores(fmu_dir):
    """Plain fmpy loop over the four FMUs vs the in-process cores: equal to 1e-9 (in fact exactly)."""
    fmu = _runner()(str(fmu_dir), SCHEDULE, PULSES, 5, 12.0)
    core = core_run(SCHEDULE, PULSES, 5, 12.0)
    y = np.column_stack([core["plant." + a] for a in ("pitch", "roll", "yaw")])
    u = np.column_stack([core["controller." + v] for v in ("Vf", "Vr", "Vl", "Vb")])
    assert np.abs(np.array(fmu["y"]) - y).max() <= 1e-9
    assert np.abs(np.array(fmu["u"]) - u).max() <= 1e-9


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_master_on_the_shipped_system_equals_the_pure_cores(fmu_dir, algorithm):
    system = system_with_fmus(ROOT / "systems" / "testbed_physical_lqr.ssd", fmu_dir)
    # at the system's own 0.1 s step, both schemes (the in-process reference steps at 0.1 s;
    # without step=, Jacobi would follow the file's libcosim step hints)
    res = cosim.simulate(system, stop_time=20.0, algorithm=algorithm, step=system.step_size)
    cp = system.component("controller").parameters
    u0 = [cp["u_start_" + v] for v in ("Vf", "Vr", "Vl", "Vb")]
    core = core_run(PHYSICAL_LQR_STEPS.schedule, "", PHYSICAL_LQR_STEPS.seed, 20.0, u0, algorithm)
    for f in core.dtype.names:
        assert np.abs(res.data[f] - core[f]).max() <= 1e-9, f


def test_shipped_system_file_is_what_experiments_systems_writes(fmu_dir):
    """cosim's SSD writer reads the FMUs' connectors: write next to the test's fmus/ folder."""
    from experiments.systems import shipped, write_systems

    dest = fmu_dir.parent / "systems"
    systems = [e.system(fmu_dir=Path("..") / "fmus", base_dir=dest) for e in shipped()]
    for p in write_systems(dest, systems=systems):
        assert p.read_text() == (ROOT / "systems" / p.name).read_text(), \
            f"systems/{p.name} is stale: run python -m experiments.systems"


class Loop:
    """The four FMUs stepped by hand (Gauss-Seidel), for state save/restore tests."""

    def __init__(self, fmu_dir, seed=4):
        self.f, self.v = {}, {}
        for name, fmu in (("setpoints", "Setpoints"), ("disturbance", "Disturbance"),
                          ("plant", "QuadrotorTestbed"), ("controller", "PhysicalLQR")):
            path = str(fmu_dir / f"{fmu}.fmu")
            md = read_model_description(path)
            self.f[name] = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                                     modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
            self.v[name] = {x.name: x.valueReference for x in md.modelVariables}
        for s in self.f.values():
            s.instantiate()
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
        self.f["setpoints"].setString([self.v["setpoints"]["schedule"]], [SCHEDULE])
        self.f["disturbance"].setString([self.v["disturbance"]["pulses"]], [PULSES])
        self.f["plant"].setInteger([self.v["plant"]["seed"]], [seed])
        for s in self.f.values():
            s.exitInitializationMode()
        self.k = 0

    def _get(self, c, names):
        return self.f[c].getReal([self.v[c][n] for n in names])

    def _set(self, c, names, vals):
        self.f[c].setReal([self.v[c][n] for n in names], vals)

    def step(self):
        t, h = self.k * 0.1, 0.1
        V = ("Vf", "Vr", "Vl", "Vb")
        A = ("pitch", "roll", "yaw")
        self.f["setpoints"].doStep(t, h)
        self.f["disturbance"].doStep(t, h)
        self._set("plant", V, self._get("controller", V))
        self._set("plant", ["d" + v for v in V], self._get("disturbance", ["d" + v for v in V]))
        self.f["plant"].doStep(t, h)
        self._set("controller", A, self._get("plant", A))
        self._set("controller", [a + "_ref" for a in A], self._get("setpoints", [a + "_ref" for a in A]))
        self.f["controller"].doStep(t, h)
        self.k += 1
        return self._get("plant", A + ("pitch_true", "roll_true", "yaw_true")) + self._get("controller", V)

    def close(self):
        for s in self.f.values():
            s.terminate()
            s.freeInstance()


def test_get_set_and_serialized_fmu_state_replay_the_identical_trajectory(fmu_dir):
    loop = Loop(fmu_dir)
    try:
        for _ in range(40):
            loop.step()
        saved = {n: s.getFMUstate() for n, s in loop.f.items()}
        blobs = {n: s.serializeFMUstate(saved[n]) for n, s in loop.f.items()}
        k0 = loop.k
        first = [loop.step() for _ in range(60)]  # crosses a setpoint switch and the pulse
        for n, s in loop.f.items():
            s.setFMUstate(saved[n])
        loop.k = k0
        second = [loop.step() for _ in range(60)]
        for n, s in loop.f.items():
            s.setFMUstate(s.deSerializeFMUstate(blobs[n]))
        loop.k = k0
        third = [loop.step() for _ in range(60)]
        assert first == second == third  # bit-identical, seeded noise and turbulence included
        for n, s in loop.f.items():
            s.freeFMUstate(saved[n])
    finally:
        loop.close()


@pytest.mark.parametrize("value", [math.nan, math.inf, 5000.0, -1e6])
def test_plant_rejects_non_finite_and_absurd_voltage_with_fmi2error(fmu_dir, value):
    fmu, vr, msgs = open_fmu2(fmu_dir / "QuadrotorTestbed.fmu")
    try:
        fmu.exitInitializationMode()
        for k in range(3):
            fmu.doStep(k * 0.1, 0.1)
        with pytest.raises(FMICallException) as exc:
            fmu.setReal([vr["dVr"]], [value])
        assert exc.value.status == 3  # fmi2Error
        text = "\n".join(texts(msgs))
        assert "dVr" in text and "t=0.3" in text and "QuadrotorTestbed" in text
        assert fmu.getReal([vr["dVr"]]) == [0.0]  # the bad value was not applied
    finally:
        fmu.freeInstance()


def test_voltage_beyond_vmax_is_saturated_not_an_error(fmu_dir):
    res = []
    for v in (24.0, 30.0, 900.0):
        fmu, vr, _ = open_fmu2(fmu_dir / "QuadrotorTestbed.fmu")
        fmu.exitInitializationMode()
        fmu.setReal([vr["Vf"]], [v])
        for k in range(5):
            fmu.doStep(k * 0.1, 0.1)
        res.append(fmu.getReal([vr["pitch_true"], vr["roll_true"]]))
        fmu.terminate()
        fmu.freeInstance()
    assert res[0] == res[1] == res[2]


def test_controller_rejects_nan_angle_and_keeps_working(fmu_dir):
    fmu, vr, msgs = open_fmu2(fmu_dir / "PhysicalLQR.fmu")
    try:
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 0.1)
        with pytest.raises(FMICallException) as exc:
            fmu.setReal([vr["roll"]], [math.nan])
        assert exc.value.status == 3
        assert any("roll" in m and "t=0.1" in m for m in texts(msgs))
    finally:
        fmu.freeInstance()


def test_setpoints_with_a_malformed_schedule_fail_initialization(fmu_dir):
    fmu, vr, msgs = open_fmu2(fmu_dir / "Setpoints.fmu")
    try:
        fmu.setString([vr["schedule"]], ["0 22 20; 5 30 25 10"])
        with pytest.raises(FMICallException) as exc:
            fmu.exitInitializationMode()
        assert exc.value.status == 3
        assert any("schedule" in m and "expected 4 numbers" in m for m in texts(msgs))
    finally:
        fmu.freeInstance()


def test_master_stops_on_an_absurd_disturbance_and_keeps_the_results(fmu_dir, tmp_path):
    """A 5 kV pulse at t = 2 s: the plant refuses it; the master names FMU, call and time."""
    system = system_with_fmus(ROOT / "systems" / "testbed_physical_lqr.ssd", fmu_dir)
    system.component("disturbance").parameters["pulses"] = "2 1 5000 0 0 0"
    out = tmp_path / "partial.csv"
    with pytest.raises(cosim.FmuCallError) as exc:
        cosim.simulate(system, stop_time=10.0, output=out)
    msg = str(exc.value)
    assert "plant" in msg and "fmi2SetReal" in msg and "dVf" in msg
    res = exc.value.result
    assert res is not None and len(res.data) >= 19
    assert res.data["time"][-1] == pytest.approx(1.9, abs=0.11)
    assert out.exists() and len(out.read_text().splitlines()) == len(res.data) + 1


def test_fmus_run_in_a_fresh_venv_with_only_fmpy_numpy_scipy(fmu_dir, fresh_python, tmp_path):
    shutil.copy(FIXTURE, tmp_path)
    r = subprocess.run([str(fresh_python), "run_testbed_loop.py", str(fmu_dir), SCHEDULE, PULSES, "5", "6"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300, env=clean_env())
    assert r.returncode == 0, r.stderr
    fresh = json.loads(r.stdout)
    core = core_run(SCHEDULE, PULSES, 5, 6.0)
    y = np.column_stack([core["plant." + a] for a in ("pitch", "roll", "yaw")])
    assert np.abs(np.array(fresh["y"]) - y).max() <= 1e-9


def test_serialized_state_continues_in_a_fresh_instance(fmu_dir):
    """A state serialized at t = 1 s, set into a new instance still in initialization mode, goes on identically."""
    def open_plant(name):
        path = str(fmu_dir / "QuadrotorTestbed.fmu")
        md = read_model_description(path)
        f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        return f, {v.name: v.valueReference for v in md.modelVariables}

    a, vr = open_plant("plant_a")
    a.setInteger([vr["seed"]], [9])
    a.exitInitializationMode()
    V = [vr[n] for n in ("Vf", "Vr", "Vl", "Vb")]
    Y = [vr[n] for n in ("pitch", "roll", "yaw", "pitch_true", "yaw_true")]
    a.setReal(V, [1.0, -1.5, 0.3, 4.9])
    for k in range(10):
        a.doStep(k * 0.1, 0.1)
    blob = a.serializeFMUstate(a.getFMUstate())
    first = []
    for k in range(10, 30):
        a.doStep(k * 0.1, 0.1)
        first.append(a.getReal(Y))
    b, _ = open_plant("plant_b")  # seed left at its default: the state carries the generator
    b.setFMUstate(b.deSerializeFMUstate(blob))
    b.exitInitializationMode()
    b.setReal(V, [1.0, -1.5, 0.3, 4.9])
    second = []
    for k in range(10, 30):
        b.doStep(k * 0.1, 0.1)
        second.append(b.getReal(Y))
    assert first == second
    for f in (a, b):
        f.terminate()
        f.freeInstance()
