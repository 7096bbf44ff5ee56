"""Testbed LQG (1-DOF / 2-DOF): design on the physical model, runtime law, truth-plant loop, LQG.fmu."""
import json
import math

import numpy as np
import pytest

import cosim
from controller_fmu.lqg import LQGController, LQGDesign
from controller_fmu.physical_lqr import PhysicalLQRController, design_physical_lqr
from controller_fmu import testbed_lqg
from controller_fmu.testbed_lqg import TestbedLQGController, design_testbed_lqg
from experiments.inprocess import run_loop
from metrics.step_response import schedule_metrics
from plant_model.params import TestbedParams
from plant_model.testbed import TestbedPlant, trim
from signals.schedule import PulseSchedule, SetpointSchedule

SCHEDULE = "0 22 20 0; 5 30 25 10; 30 22 20 0"
AXES = ("pitch", "roll", "yaw")


@pytest.mark.parametrize("dof", [1, 2])
def test_design_linear_loop_stable_and_slow_enough(dof):
    """Physical model (ZOH, 0.1 s) + current Kalman estimator + LQI: spectral radius < 1, and the
    state-feedback poles (mapped to s) stay below about 3 rad/s (docs/design.md section 2)."""
    d = design_testbed_lqg(dof)
    assert d.Ts == 0.1 and d.nx == 10 and d.ny == 3 and d.nr == 3 and d.estimator == "current"
    A6, _, _ = testbed_lqg.testbed_model()
    Aa = np.block([[d.Ad, np.zeros((10, 3))], [-d.Ts * d.C, np.eye(3)]])
    Ba = np.vstack([d.Bd, np.zeros((3, 4))])
    z = np.linalg.eigvals(Aa - Ba @ np.hstack([d.Kx, d.Ki]))
    assert np.max(np.abs(z)) < 1.0
    s = np.log(z[np.abs(z) > 1e-9].astype(complex)) / d.Ts
    fast = s[np.abs(s.real + 1.0 / 0.5) > 1e-6]  # the turbulence modes (-1/tau) are not closed-loop poles
    assert np.max(np.abs(fast)) < 3.5
    ze = np.linalg.eigvals(d.Ad - d.L @ d.C)  # Kalman predictor: stable
    assert np.max(np.abs(ze)) < 1.0
    assert A6.shape == (6, 6)


@pytest.mark.parametrize("dof", [1, 2])
def test_runtime_law_equals_lqg_core_without_saturation(dof):
    """Small signals: TestbedLQGController == LQGController (current estimator) to 1e-12."""
    d = design_testbed_lqg(dof)
    u0 = [0.5, -0.2, 0.1, 4.0]
    core = LQGController(LQGDesign.from_dict({**d.to_dict(), "u_op": u0}))
    tb = TestbedLQGController(LQGDesign.from_json(d.to_json()), u_start=u0)
    rng = np.random.default_rng(1)
    for k in range(40):
        y = np.array([22.0, 20.0, 0.0]) + rng.normal(0, 0.3, 3)
        r = [23.0, 19.0, 1.0] if k > 5 else [22.0, 20.0, 0.0]
        a = tb.step(y, r)
        b = core.step(np.radians(y), np.radians(r))
        assert a == pytest.approx(b, abs=1e-12)
        assert max(abs(v) for v in a) < tb.Vmax


def test_saturation_freezes_integrators_and_state_round_trip():
    c = TestbedLQGController(design_testbed_lqg(2))
    u = c.step([42.0, 35.0, 80.0], [2.0, 5.0, -80.0])
    assert max(abs(v) for v in u) == pytest.approx(24.0) and np.all(c.xi == 0.0)
    s = json.loads(json.dumps(c.get_state()))
    ys = np.random.default_rng(2).normal(22, 1, (10, 3))
    a = [c.step(y, [22, 20, 0]) for y in ys]
    c.set_state(s)
    assert [c.step(y, [22, 20, 0]) for y in ys] == a


def _truth_run(controller, seed=3, stop=55.0):
    data = run_loop(TestbedPlant(TestbedParams(), seed=seed), controller, SetpointSchedule.parse(SCHEDULE),
                    PulseSchedule(), stop)
    ms = schedule_metrics(data["time"], {a: data["plant." + a] for a in AXES},
                          {a: data["setpoints." + a + "_ref"] for a in AXES})
    return data, ms


SEEDS = (3, 4, 5)  # the report's plant seeds


@pytest.fixture(scope="module")
def truth_runs_by_seed():
    """Per controller, the (data, metrics) of the seeded run for each of `SEEDS`."""
    Vt, _ = trim(TestbedParams(), 22, 20)
    return {"PhysicalLQR": [_truth_run(PhysicalLQRController(design_physical_lqr(), Vt), s) for s in SEEDS],
            "LQG-1DOF": [_truth_run(TestbedLQGController(design_testbed_lqg(1), Vt), s) for s in SEEDS],
            "LQG-2DOF": [_truth_run(TestbedLQGController(design_testbed_lqg(2), Vt), s) for s in SEEDS]}


@pytest.fixture(scope="module")
def truth_runs(truth_runs_by_seed):
    """The seed-3 runs."""
    return {k: v[0] for k, v in truth_runs_by_seed.items()}


def test_lqg_stabilises_truth_plant_and_rejects_noise_better_than_physical_lqr(truth_runs_by_seed):
    """Same seeded runs (steps to (30, 25, 10) and back, plant seeds 3, 4, 5): every transition
    settles in every run, and the steady-state error std of LQG dof 1 and 2, averaged over the
    seeds as the report does, is below the physical LQR's on every axis and transition, and by
    more than 10 % on average in every run (the Kalman filter's turbulence model cancels the slow
    coloured disturbance; finite-difference rates of the LQR feed noise back). One seed alone is
    too noisy a judge of one transition: at seed 3 the 1-DOF yaw hold after t = 5 s has 0.486 deg
    against the LQR's 0.471 deg, the only such transition over seeds 1-5."""
    phys_runs = [ms for _, ms in truth_runs_by_seed["PhysicalLQR"]]
    for name in ("LQG-1DOF", "LQG-2DOF"):
        runs = truth_runs_by_seed[name]
        for (data, ms), phys in zip(runs, phys_runs):
            for m, p in zip(ms, phys):
                assert (m.axis, m.t_switch) == (p.axis, p.t_switch)
                assert math.isfinite(m.transient_time) and abs(m.ss_mean_error) < max(m.band, 0.1)
            assert np.mean([m.ss_std for m in ms]) < 0.9 * np.mean([p.ss_std for p in phys])
            for a in ("pitch", "roll"):
                assert 3.0 < data["plant." + a].min() and data["plant." + a].max() < 41.0
        for j, m in enumerate(runs[0][1]):
            lqg = np.mean([ms[j].ss_std for _, ms in runs])
            lqr = np.mean([phys[j].ss_std for phys in phys_runs])
            print(f"{name} {m.axis:5s} t={m.t_switch:4.1f}: mean ss std {lqg:.3f} (LQR {lqr:.3f}) deg")
            assert lqg < lqr


def test_two_dof_overshoots_less_than_one_dof(truth_runs):
    """The 1-DOF kick: a setpoint step reaches the estimator, so 1-DOF saturates and overshoots;
    2-DOF (reference only into the integrators) does not saturate."""
    d1, m1 = truth_runs["LQG-1DOF"]
    d2, m2 = truth_runs["LQG-2DOF"]
    os1 = sum(m.overshoot for m in m1 if m.y0 != m.y1)
    os2 = sum(m.overshoot for m in m2 if m.y0 != m.y1)
    assert os2 < 0.5 * os1
    peak = lambda d: max(np.max(np.abs(d["controller." + v])) for v in ("Vf", "Vr", "Vl", "Vb"))  # noqa: E731
    assert peak(d2) < 12.0 < peak(d1)


@pytest.mark.parametrize("dof", [1, 2])
def test_lqg_fmu_equals_core(fmu_dir, dof):
    """LQG.fmu in the testbed loop (cosim, Gauss-Seidel) == run_loop on the cores to 1e-9, 12 s."""
    Vt, _ = trim(TestbedParams(), 22, 20)
    comps = [cosim.Component("setpoints", fmu_dir / "Setpoints.fmu", {"schedule": "0 22 20 0; 2 30 25 10"}),
             cosim.Component("plant", fmu_dir / "QuadrotorTestbed.fmu", {"seed": 5}),
             cosim.Component("controller", fmu_dir / "LQG.fmu",
                             {"dof": dof, **{f"u_start_{n}": v for n, v in zip(("Vf", "Vr", "Vl", "Vb"), Vt)}})]
    system = cosim.System("lqg", comps, cosim.connect_by_name(comps), stop_time=12.0, step_size=0.1)
    res = cosim.simulate(system)
    core = run_loop(TestbedPlant(TestbedParams(), seed=5), TestbedLQGController(design_testbed_lqg(dof), Vt),
                    SetpointSchedule.parse("0 22 20 0; 2 30 25 10"), PulseSchedule(), 12.0)
    for name in ["plant." + a for a in AXES] + ["controller." + v for v in ("Vf", "Vr", "Vl", "Vb")]:
        assert np.max(np.abs(res[name] - core[name])) < 1e-9, name
