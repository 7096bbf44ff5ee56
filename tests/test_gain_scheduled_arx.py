"""ARX model-set gain-scheduled LQR: core (relay, gains, region steps) and GainScheduledARX.fmu.

The helpers at the bottom (FMU closed loop, corrupt-resource copies) are
shared with tests/test_rbfarx_lqr.py.
"""
from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from conftest import LOG_SINKS, fmi_callbacks
from controller_fmu.gain_scheduled_arx import (GainScheduledARXController, GainScheduledDesign,
                                               ModelResourceError, design_gain_scheduled, region_of, weights)
from experiments.inprocess import run_loop
from plant_model.params import TestbedParams
from plant_model.testbed import TestbedPlant, trim
from signals.schedule import PulseSchedule, SetpointSchedule
from experiments.identification import HOME, format_region_steps, identify, run_region_steps

U_HOME = trim(TestbedParams(), HOME[0], HOME[1])[0]
SCHEDULE = "0 22 20 0; 2 33 28 5; 9 7 9 -5; 16 22 20 0"  # crosses several regions


@pytest.fixture(scope="module")
def design():
    return design_gain_scheduled(identify().arx)


# ---------------------------------------------------------------------- core
def test_gains_stabilise_every_region_model(design):
    for i, (m, K) in enumerate(zip(design.models, design.K), start=1):
        ss = m.state_space()
        rho = np.abs(np.linalg.eigvals(ss.A - ss.B @ K)).max()
        assert rho < 0.999, f"region {i}: closed-loop spectral radius {rho}"
        Q, R = weights(ss.n, design.q_y, design.q_i, design.r)
        assert Q.shape == ss.A.shape and R.shape == (4, 4)


def test_steady_input_solves_the_region_model(design):
    c = GainScheduledARXController(design)
    ref = np.array([27.0, 16.0, 0.0])
    us = c.steady_input(10, ref)
    m = design.models[9]
    assert np.allclose((np.eye(3) + m.A.sum(0)) @ ref, m.Y0 + m.B.sum(0) @ us, atol=1e-9)
    assert np.allclose(us, trim(TestbedParams(), 27.0, 16.0)[0], atol=1.0)  # near the true trim


def test_relay_with_hysteresis_does_not_chatter_at_a_border(design):
    c = GainScheduledARXController(design, threshold=1.0)
    assert c.schedule(21.5, 16.0) == 6
    for p in (22.3, 21.7, 22.9, 21.2, 22.8):  # within 1 deg of the 6/10 border
        assert c.schedule(p, 16.0) == 6
    assert c.n_switches == 0
    assert c.schedule(23.1, 16.0) == 10 and c.n_switches == 1
    for p in (21.5, 22.4, 21.1):
        assert c.schedule(p, 16.0) == 10
    assert c.schedule(20.9, 16.0) == 6 and c.n_switches == 2
    c0 = GainScheduledARXController(design, threshold=0.0)
    c0.schedule(21.9, 16.0)
    assert c0.schedule(22.05, 16.0) == region_of(22.05, 16.0) == 10
    with pytest.raises(ValueError, match="threshold"):
        GainScheduledARXController(design, threshold=-1.0)


def test_switch_is_bumpless_and_state_round_trips(design):
    c = GainScheduledARXController(design, threshold=0.5, u_start=U_HOME)
    plant = TestbedPlant(TestbedParams(), seed=3, initial_deg=HOME)
    d = run_loop(plant, c, SetpointSchedule.parse(SCHEDULE), PulseSchedule(), 20.0)
    assert c.n_switches >= 3
    U = np.column_stack([d["controller." + n] for n in ("Vf", "Vr", "Vl", "Vb")])
    assert np.abs(np.diff(U, axis=0)).max() < 12.0  # no jumps at switches beyond the setpoint steps
    # get/set state replays exactly
    c2 = GainScheduledARXController(design, threshold=0.5)
    c2.set_state(json.loads(json.dumps(c.get_state())))
    for k in range(30):
        y, ref = [20.0 + 0.1 * k, 17.0, 0.5], [25.0, 18.0, 0.0]
        assert c.step(y, ref) == c2.step(y, ref)


def test_steps_into_and_out_of_every_region_settle(design):
    c = GainScheduledARXController(design, u_start=U_HOME)
    res, d = run_region_steps(c)
    bad = [r for r in res if not r.settled]
    assert not bad, "did not settle:\n" + format_region_steps(bad)
    assert len(res) == 32
    assert not np.any(d["plant.pitch"] > 43.0) and not np.any(d["plant.pitch"] < 1.0)
    assert max(max(r.overshoot[:2]) for r in res) < 2.5


def test_design_json_round_trip_and_validation(design):
    again = GainScheduledDesign.from_json(design.to_json())
    assert np.array_equal(again.K[5], design.K[5]) and again.models[3].ny == design.models[3].ny
    d = json.loads(design.to_json())
    d["K"][2] = [[1.0, 2.0]]
    with pytest.raises(ModelResourceError, match="region 3: gain shape"):
        GainScheduledDesign.from_json(json.dumps(d))
    with pytest.raises(ModelResourceError, match="not valid JSON"):
        GainScheduledDesign.from_json("{oops")


# ---------------------------------------------------------------------- FMU
def test_fmu_validates_and_declares_threshold(fmu_dir):
    path = fmu_dir / "GainScheduledARX.fmu"
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    names = {v.name: v for v in md.modelVariables}
    assert names["threshold"].causality == "parameter" and names["threshold"].unit == "deg"
    for n in ("pitch", "roll", "yaw", "pitch_ref", "roll_ref", "yaw_ref", "Vf", "Vr", "Vl", "Vb"):
        assert n in names
    assert md.coSimulation.canGetAndSetFMUstate
    with zipfile.ZipFile(path) as z:
        assert "resources/gain_scheduled_arx_design.json" in z.namelist()


def test_fmu_closed_loop_equals_the_core(fmu_dir, design):
    core = GainScheduledARXController(design, threshold=0.7, u_start=U_HOME)
    assert_fmu_equals_core(fmu_dir, "GainScheduledARX", core, {"threshold": 0.7})


def test_fmu_state_replays(fmu_dir):
    assert_fmu_state_replays(fmu_dir, "GainScheduledARX")


@pytest.mark.parametrize("damage, match", [
    ("missing", "not found"), ("garbage", "not valid JSON"), ("wrong", "not a GainScheduledDesign")])
def test_missing_or_corrupt_model_resource_fails_initialization(fmu_dir, tmp_path, damage, match):
    assert_bad_resource_fails(fmu_dir, tmp_path, "GainScheduledARX", "gain_scheduled_arx_design.json",
                              damage, match)


# ---------------------------------------------------------------------- shared helpers
def _system(fmu_dir: Path, controller: str, params: dict, seed: int = 5):
    import cosim

    comps = [cosim.Component("setpoints", fmu_dir / "Setpoints.fmu", {"schedule": SCHEDULE}),
             cosim.Component("disturbance", fmu_dir / "Disturbance.fmu", {}),
             cosim.Component("plant", fmu_dir / "QuadrotorTestbed.fmu", {"seed": seed}),
             cosim.Component("controller", fmu_dir / f"{controller}.fmu",
                             {**params, **{f"u_start_{n}": float(v) for n, v in zip(("Vf", "Vr", "Vl", "Vb"),
                                                                                   U_HOME)}})]
    return cosim.System(f"test_{controller}", comps, step_size=0.1).with_connections_by_name()


def assert_fmu_equals_core(fmu_dir: Path, name: str, core, params: dict, stop: float = 20.0) -> None:
    """The FMU in closed loop with the plant FMU (cosim master) equals the in-process core to 1e-9."""
    import cosim

    res = cosim.simulate(_system(fmu_dir, name, params), stop_time=stop, step=0.1)
    ref = run_loop(TestbedPlant(TestbedParams(), seed=5), core, SetpointSchedule.parse(SCHEDULE),
                   PulseSchedule(), stop)
    for n in ("plant.pitch", "plant.roll", "plant.yaw", "controller.Vf", "controller.Vb"):
        assert np.max(np.abs(res[n] - ref[n])) <= 1e-9, n


def _open(path: Path, inst: str):
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=inst)
    fmu.instantiate(callbacks=fmi_callbacks(inst), loggingOn=True)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}, LOG_SINKS[inst]


def assert_fmu_state_replays(fmu_dir: Path, name: str) -> None:
    """get/set and serialized FMU state replay the identical outputs (driven by a fixed input path)."""
    fmu, vr, _ = _open(fmu_dir / f"{name}.fmu", f"{name.lower()}_state")
    ins = [vr[n] for n in ("pitch", "roll", "yaw", "pitch_ref", "roll_ref", "yaw_ref")]
    outs = [vr[n] for n in ("Vf", "Vr", "Vl", "Vb")]
    try:
        fmu.exitInitializationMode()

        def run(k0, n):
            got = []
            for k in range(k0, k0 + n):
                fmu.setReal(ins, [22.0 + 8 * math.sin(0.05 * k), 20.0 + 5 * math.cos(0.04 * k),
                                  0.3 * math.sin(0.1 * k), 30.0, 25.0, 0.0])
                fmu.doStep(k * 0.1, 0.1)
                got.append(fmu.getReal(outs))
            return got

        run(0, 30)
        st = fmu.getFMUstate()
        blob = fmu.serializeFMUstate(st)
        first = run(30, 40)
        fmu.setFMUstate(st)
        second = run(30, 40)
        fmu.setFMUstate(fmu.deSerializeFMUstate(blob))
        third = run(30, 40)
        assert first == second == third
        fmu.freeFMUstate(st)
    finally:
        fmu.terminate()
        fmu.freeInstance()


def assert_bad_resource_fails(fmu_dir: Path, tmp_path: Path, name: str, resource: str, damage: str,
                              match: str) -> None:
    """A copy of the FMU with its model resource missing/garbage/wrong fails exitInitializationMode
    with fmi2Error and a message naming the file and why."""
    src = fmu_dir / f"{name}.fmu"
    dst = tmp_path / f"{name}.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == f"resources/{resource}":
                if damage == "missing":
                    continue
                data = b"\x00{not json" if damage == "garbage" else json.dumps({"kind": "Other"}).encode()
            zout.writestr(item, data)
    fmu, _, log = _open(dst, f"{name.lower()}_{damage}")
    try:
        with pytest.raises(FMICallException) as exc:
            fmu.exitInitializationMode()
        assert exc.value.status == 3  # fmi2Error
        text = "\n".join(m for _, m in log)
        assert resource in text and match in text, text
    finally:
        fmu.freeInstance()
