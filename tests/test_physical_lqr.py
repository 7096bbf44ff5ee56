"""Physical model (eq. 5-10) and the physical-model LQR: design, sampled law, closed loop on the truth."""
import math

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from controller_fmu.physical_lqr import (DEFAULT_Q, DEFAULT_R, PhysicalLQRController,
                                         PhysicalLQRDesign, design_physical_lqr)
from controller_fmu.physical_model import eq5_accelerations, physical_model
from experiments.inprocess import run_loop
from metrics.step_response import schedule_metrics
from plant_model.params import TestbedParams
from plant_model.testbed import TestbedPlant, trim
from signals.schedule import PulseSchedule, SetpointSchedule

DEG = math.pi / 180


def test_physical_model_matches_eq5():
    A, B, C = physical_model()
    rng = np.random.default_rng(0)
    for _ in range(10):
        V = rng.uniform(-10, 10, 4)
        acc = B @ V
        assert acc[[1, 4, 7]] == pytest.approx(eq5_accelerations(V), rel=1e-14)
    # double integrators with an integral state per axis
    x = np.arange(9.0)
    dx = A @ x
    assert dx[[0, 3, 6]] == pytest.approx(x[[1, 4, 7]])
    assert dx[[2, 5, 8]] == pytest.approx(x[[0, 3, 6]])
    assert np.count_nonzero(C) == 3


def test_lqr_gain_equals_riccati_solution_and_poles_stay_slow():
    d = design_physical_lqr()
    A, B, _ = physical_model()
    P = solve_continuous_are(A, B, np.diag(DEFAULT_Q), np.diag(DEFAULT_R))
    K = np.linalg.solve(np.diag(DEFAULT_R), B.T @ P)
    assert np.asarray(d.K) == pytest.approx(K, rel=1e-8, abs=1e-10)
    poles = np.array([complex(*p) for p in d.closed_loop_poles])
    assert np.all(poles.real < 0)
    assert np.abs(poles).max() <= 3.0  # docs/design.md section 2: faster designs limit-cycle on the truth plant
    ev = np.linalg.eigvals(A - B @ K)
    key = lambda z: (round(z.real, 6), round(z.imag, 6))  # noqa: E731
    assert sorted(poles, key=key) == pytest.approx(sorted(ev, key=key), abs=1e-6)


def test_design_json_round_trip():
    d = design_physical_lqr()
    assert PhysicalLQRDesign.from_json(d.to_json()) == d


def test_sampled_law_is_minus_K_x_with_finite_difference_rates():
    d = design_physical_lqr()
    c = PhysicalLQRController(d)
    ref = [22.0, 20.0, 0.0]
    y0 = [23.0, 19.0, 1.0]
    u0 = c.step(y0, ref)  # first sample: rate 0, integral 0
    e0 = (np.array(y0) - ref) * DEG
    x0 = np.array([e0[0], 0, 0, e0[1], 0, 0, e0[2], 0, 0])
    assert u0 == pytest.approx(-(np.asarray(d.K) @ x0), rel=1e-12)
    y1 = [23.5, 18.8, 1.2]
    u1 = c.step(y1, ref)
    e1 = (np.array(y1) - ref) * DEG
    rate = (np.array(y1) - y0) * DEG / 0.1
    z = 0.1 * e0
    x1 = np.array([e1[0], rate[0], z[0], e1[1], rate[1], z[1], e1[2], rate[2], z[2]])
    assert u1 == pytest.approx(-(np.asarray(d.K) @ x1), rel=1e-12)


def test_saturation_and_conditional_integration():
    d = design_physical_lqr()
    c = PhysicalLQRController(d)
    u = c.step([42.0, 35.0, 80.0], [2.0, 5.0, -80.0])
    assert max(abs(v) for v in u) == pytest.approx(d.Vmax)
    assert c.z == [0.0, 0.0, 0.0]  # saturated: integrators frozen


def test_bumpless_start_reproduces_trim_voltages():
    p = TestbedParams()
    Vt, _ = trim(p, 22, 20)
    c = PhysicalLQRController(design_physical_lqr(), u_start=Vt)
    # 3 integrators cannot produce any 4-vector: the start is the least-squares match
    assert np.linalg.norm(np.subtract(c.u, Vt)) < 0.5 * np.linalg.norm(Vt)
    assert c.u[3] == pytest.approx(Vt[3], abs=0.05)  # yaw trim is matched


def test_state_round_trip_continues_identically():
    c = PhysicalLQRController(design_physical_lqr())
    ys = np.random.default_rng(3).normal(22, 1, (20, 3))
    for y in ys[:10]:
        c.step(y, [22, 20, 0])
    s = c.get_state()
    a = [c.step(y, [22, 20, 0]) for y in ys[10:]]
    c.set_state(s)
    b = [c.step(y, [22, 20, 0]) for y in ys[10:]]
    assert a == b


SCHEDULE = "0 22 20 0; 5 30 25 10; 30 22 20 0"


@pytest.fixture(scope="module")
def truth_run():
    p = TestbedParams()
    Vt, _ = trim(p, 22, 20)
    plant = TestbedPlant(p, seed=3)
    data = run_loop(plant, PhysicalLQRController(design_physical_lqr(), u_start=Vt),
                    SetpointSchedule.parse(SCHEDULE), PulseSchedule(), 55.0)
    return data, plant


def test_closed_loop_on_truth_is_stable_settles_and_never_touches_a_stop(truth_run):
    data, plant = truth_run
    p = TestbedParams()
    t = data["time"]
    ms = schedule_metrics(t, {a: data["plant." + a] for a in ("pitch", "roll", "yaw")},
                          {a: data["setpoints." + a + "_ref"] for a in ("pitch", "roll", "yaw")})
    for m in ms:
        print(f"{m.axis:5s} t={m.t_switch:4.1f} {m.y0:5.1f}->{m.y1:5.1f}: overshoot {m.overshoot:.2f} deg, "
              f"transient {m.transient_time:.1f} s, ss std {m.ss_std:.3f} deg, band {m.band:.2f}")
        assert math.isfinite(m.transient_time), f"{m.axis} never settled after t={m.t_switch}"
        assert m.transient_time < 15.0
        assert abs(m.ss_mean_error) < max(m.band, 0.1)
    lo = (p.pitch_stops_deg[0], p.roll_stops_deg[0])
    hi = (p.pitch_stops_deg[1], p.roll_stops_deg[1])
    # true angles never reached a stop (outputs are within 3 deg of noise of the truth)
    for i, a in enumerate(("pitch", "roll")):
        assert lo[i] + 1.0 < data["plant." + a].min() and data["plant." + a].max() < hi[i] - 1.0
    assert not plant.stop_contact()


def test_physical_lqr_is_visibly_imperfect(truth_run):
    """The paper's point: the physical model ignores trim, gravity, lag and coupling."""
    data, _ = truth_run
    t = data["time"]
    ms = schedule_metrics(t, {a: data["plant." + a] for a in ("pitch", "roll", "yaw")},
                          {a: data["setpoints." + a + "_ref"] for a in ("pitch", "roll", "yaw")})
    yaw = [m for m in ms if m.axis == "yaw" and m.y0 != m.y1]
    assert max(m.overshoot for m in yaw) > 1.0  # yaw overshoots by more than 10 % of its step
    # steady-state error std well above the encoder noise floor (about 0.035 deg)
    assert min(m.ss_std for m in ms) > 0.2
