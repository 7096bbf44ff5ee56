"""ARX model-set gain-scheduled LQR: core (relay, gains, region steps) and GainScheduledARX.fmu.

The FMU checks (closed loop, state replay, corrupt resources) are tests/helpers/controller_fmus.py's,
shared with tests/test_rbfarx_lqr.py.
"""
from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from controller_fmu.gain_scheduled_arx import (GainScheduledARXController, GainScheduledDesign,
                                               ModelResourceError, design_gain_scheduled, region_of, weights)
from experiments.inprocess import run_loop
from plant_model.params import TestbedParams
from plant_model.testbed import TestbedPlant, trim
from signals.schedule import PulseSchedule, SetpointSchedule
from experiments.identification import HOME, format_region_steps, identify, run_region_steps
from helpers.controller_fmus import (SCHEDULE, U_HOME, assert_bad_resource_fails, assert_fmu_equals_core,
                                     assert_fmu_state_replays)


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
