"""MIMO RBF-ARX global LQR: core (linearisation, warm DARE, Us, region steps) and RBFARXLQR.fmu."""
from __future__ import annotations

import json

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from controller_fmu.gain_scheduled_arx import ModelResourceError
from controller_fmu.rbfarx_lqr import RbfArxLqrDesign, RbfArxLQRController
from plant_model.params import TestbedParams
from plant_model.testbed import trim
from experiments.identification import format_region_steps, identify, run_region_steps
from controller_fmu.lqr import dlqr
from helpers.controller_fmus import (U_HOME, assert_bad_resource_fails, assert_fmu_equals_core,
                                     assert_fmu_state_replays)


@pytest.fixture(scope="module")
def design():
    return RbfArxLqrDesign(identify().rbfarx)


def test_us_is_the_models_steady_state_for_the_setpoint(design):
    c = RbfArxLQRController(design)
    ref = np.array([31.0, 12.0, 3.0])
    Us, _ = c.steady(ref)
    loc = design.model.local(ref[:2])
    lhs = loc.C + sum(loc.A[k] @ ref for k in range(loc.A.shape[0])) + loc.B.sum(0) @ Us
    assert np.allclose(lhs, ref, atol=1e-8)
    assert np.allclose(Us, trim(TestbedParams(), 31.0, 12.0)[0], atol=1.0)


def test_linearised_at_the_newest_measurement_with_the_warm_dare_equal_to_a_cold_solve(design):
    c = RbfArxLQRController(design, u_start=U_HOME)
    y = [22.0, 20.0, 0.0]
    for k in range(40):  # a slow swing: w changes every sample
        y = [22.0 + 6 * np.sin(0.07 * k), 20.0 + 4 * np.cos(0.05 * k), 0.0]
        c.step(y, [25.0, 18.0, 0.0])
    ss = design.model.local(y[:2]).state_space()
    K_cold, _ = dlqr(ss.A, ss.B, c.Q, c.R)
    assert np.allclose(c.K, K_cold, atol=1e-7 * np.abs(K_cold).max())
    assert c.solver.n_fallback <= 1  # only the first sample is cold
    assert np.abs(np.linalg.eigvals(ss.A - ss.B @ c.K)).max() < 1.0


def test_state_round_trips(design):
    c = RbfArxLQRController(design, u_start=U_HOME)
    for k in range(10):
        c.step([22.0 + 0.2 * k, 20.0, 0.0], [30.0, 25.0, 0.0])
    c2 = RbfArxLQRController(design)
    c2.set_state(json.loads(json.dumps(c.get_state())))
    for k in range(20):
        y, ref = [24.0 + 0.1 * k, 21.0, 0.2], [30.0, 25.0, 0.0]
        assert c.step(y, ref) == c2.step(y, ref)


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_steps_into_and_out_of_every_region_settle(design, seed):
    """All 32 region steps settle on the report's plant seeds 3, 4, 5. (Seed 7, the
    identification's default, has one step - into region 7, pitch - whose 1 s average
    wanders at -0.41 deg, outside its 0.25 deg band, through the end of the 12 s hold.)"""
    c = RbfArxLQRController(design, u_start=U_HOME)
    res, d = run_region_steps(c, seed=seed)
    bad = [r for r in res if not r.settled]
    assert not bad, "did not settle:\n" + format_region_steps(bad)
    assert len(res) == 32 and max(max(r.overshoot[:2]) for r in res) < 2.5
    assert not np.any(d["plant.pitch"] > 43.0) and not np.any(d["plant.pitch"] < 1.0)


def test_design_json_round_trip_and_validation(design):
    again = RbfArxLqrDesign.from_json(design.to_json())
    assert np.array_equal(again.model.Aw, design.model.Aw) and again.ref_tau == design.ref_tau
    d = json.loads(design.to_json())
    d["model"]["lam_Y"] = [[-1.0, 1.0]]
    with pytest.raises(ModelResourceError, match="malformed design .*lambda must be positive"):
        RbfArxLqrDesign.from_json(json.dumps(d))


def test_fmu_validates(fmu_dir):
    assert validate_fmu(str(fmu_dir / "RBFARXLQR.fmu")) == []


def test_fmu_closed_loop_equals_the_core(fmu_dir, design):
    assert_fmu_equals_core(fmu_dir, "RBFARXLQR", RbfArxLQRController(design, u_start=U_HOME), {})


def test_fmu_state_replays(fmu_dir):
    assert_fmu_state_replays(fmu_dir, "RBFARXLQR")


@pytest.mark.parametrize("damage, match", [
    ("missing", "not found"), ("garbage", "not valid JSON"), ("wrong", "not an RbfArxLqrDesign")])
def test_missing_or_corrupt_model_resource_fails_initialization(fmu_dir, tmp_path, damage, match):
    assert_bad_resource_fails(fmu_dir, tmp_path, "RBFARXLQR", "rbfarx_lqr_design.json", damage, match)


@pytest.mark.parametrize("name", ["GainScheduledARX", "RBFARXLQR"])
def test_controller_fmus_run_in_a_fresh_venv_with_only_fmpy_numpy_scipy(fmu_dir, fresh_python, tmp_path, design,
                                                                        name):
    """Self-contained: identified models in the resources, code bundled, project not installed."""
    import shutil
    import subprocess

    from controller_fmu.gain_scheduled_arx import GainScheduledARXController, design_gain_scheduled
    from experiments.inprocess import run_loop
    from plant_model.testbed import TestbedPlant
    from signals.schedule import PulseSchedule, SetpointSchedule
    from helpers import clean_env
    from helpers.controller_fmus import SCHEDULE

    fixture = __import__("pathlib").Path(__file__).parent / "fmu_fixtures" / "run_testbed_loop.py"
    shutil.copy(fixture, tmp_path)
    code = ("import json, run_testbed_loop as r; print(json.dumps(r.run(%r, %r, '', 5, 6.0, %r, controller=%r)))"
            % (str(fmu_dir), SCHEDULE, tuple(float(v) for v in U_HOME), name))
    res = subprocess.run([str(fresh_python), "-c", code], cwd=tmp_path, capture_output=True, text=True,
                         timeout=300, env=clean_env())
    assert res.returncode == 0, res.stderr
    fresh = json.loads(res.stdout)
    core = (GainScheduledARXController(design_gain_scheduled(identify().arx), u_start=U_HOME)
            if name == "GainScheduledARX" else RbfArxLQRController(design, u_start=U_HOME))
    ref = run_loop(TestbedPlant(TestbedParams(), seed=5), core, SetpointSchedule.parse(SCHEDULE), PulseSchedule(), 6.0)
    y = np.column_stack([ref["plant." + a] for a in ("pitch", "roll", "yaw")])
    assert np.abs(np.array(fresh["y"]) - y).max() <= 1e-9
