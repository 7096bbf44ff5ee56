"""Tests of the 6-DOF quadrotor plant core (Islam et al. eq. (1)-(13))."""

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from plant_model import quadrotor6dof as qp

P = qp.QuadrotorParams()


def test_hover_is_equilibrium():
    for psi in (0.0, 0.7, -2.0):
        xs = qp.hover_state(0.3, -0.2, 1.5, psi)
        assert np.max(np.abs(qp.f(0.0, xs, P.u_hover, P))) < 1e-12


@pytest.mark.parametrize("psi_ss", [0.0, 0.7, -2.5])
def test_linearisation_matches_finite_difference(psi_ss):
    """Analytic A, B equal a central-difference Jacobian of f to 1e-6 (h = 1e-6)."""
    A, B = qp.linearize_hover(P, psi_ss)
    x0, u0, h = qp.hover_state(0.5, -1.0, 2.0, psi_ss), P.u_hover, 1e-6
    Afd = np.column_stack([(qp.f(0, x0 + h * e, u0, P) - qp.f(0, x0 - h * e, u0, P)) / (2 * h)
                           for e in np.eye(12)])
    Bfd = np.column_stack([(qp.f(0, x0, u0 + h * e, P) - qp.f(0, x0, u0 - h * e, P)) / (2 * h)
                           for e in np.eye(4)])
    assert np.max(np.abs(Afd - A)) < 1e-6
    assert np.max(np.abs(Bfd - B)) < 1e-6


def test_rotor_speeds_reproduce_inputs():
    """Inverting eq. (1)-(4) and applying them again gives the inputs back (1e-9 relative)."""
    u = np.array([7.0, 0.05, -0.03, 0.004])
    w2 = qp.rotor_speeds(u, P) ** 2
    u_back = np.array([P.kf * w2.sum(), P.l * P.kf * (w2[3] - w2[1]), P.l * P.kf * (w2[0] - w2[2]),
                       P.kM * (w2[0] - w2[1] + w2[2] - w2[3])])
    np.testing.assert_allclose(u_back, u, rtol=1e-9, atol=1e-12)
    hover = qp.rotor_speeds(P.u_hover, P)
    np.testing.assert_allclose(hover, math.sqrt(P.m * P.g / (4 * P.kf)), rtol=1e-12)


def test_gyroscopic_term_uses_rotor_speed_imbalance():
    """With a yaw input the rotor imbalance Omega_r couples roll rate into pitch acceleration."""
    u = np.array([P.m * P.g, 0.0, 0.0, 0.01])
    w = qp.rotor_speeds(u, P)
    omega_r = w[0] - w[1] + w[2] - w[3]
    assert omega_r > 1.0
    x = qp.hover_state()
    x[qp.IP] = 0.5
    qdot = qp.f(0.0, x, u, P)[qp.IQ]
    assert qdot == pytest.approx(P.Jr * 0.5 * omega_r / P.Jy, rel=1e-12)


def test_drag_and_disturbance():
    x = qp.hover_state()
    x[qp.IXD], x[qp.IR] = 1.0, 2.0
    dx = qp.f(0.0, x, P.u_hover, P, d=np.array([0.65, 0.0, 0.0, 0.0]))
    assert dx[qp.IXD] == pytest.approx(-P.ktx / P.m, rel=1e-12)
    assert dx[qp.IZD] == pytest.approx(0.65 / P.m, rel=1e-12)
    assert dx[qp.IR] == pytest.approx(-P.krz * 2.0 / P.Jz, rel=1e-12)


def _manoeuvre():
    rng = np.random.default_rng(1)
    x0 = qp.hover_state(0.0, 0.0, 5.0)
    x0[[qp.IPHI, qp.ITHETA, qp.IP, qp.IQ, qp.IR]] = [0.3, -0.2, 1.0, -2.0, 0.5]
    us = P.u_hover + np.array([1.0, 0.02, 0.02, 0.01]) * rng.uniform(-1, 1, (100, 4))
    return x0, us


def test_rk4_substeps_against_solve_ivp():
    """Default substeps meet solve_ivp (rtol 1e-10) to 1e-7 over 1 s of random inputs at dt = 0.01 s.

    One substep misses by about 1e-8..1e-7 here; DEFAULT_SUBSTEPS = 2 leaves margin for
    rougher inputs and dt up to 0.02 s.
    """
    dt = 0.01
    x0, us = _manoeuvre()
    x_rk, x_ref = x0.copy(), x0.copy()
    err1 = 0.0
    x_1 = x0.copy()
    for k, u in enumerate(us):
        x_rk = qp.step(x_rk, u, dt, P, t=k * dt)
        x_1 = qp.step(x_1, u, dt, P, t=k * dt, substeps=1)
        sol = solve_ivp(lambda t, x: qp.f(t, x, u, P), (0.0, dt), x_ref, rtol=1e-10, atol=1e-12,
                        method="DOP853")
        x_ref = sol.y[:, -1]
        err1 = max(err1, np.max(np.abs(x_1 - x_ref)))
    err = np.max(np.abs(x_rk - x_ref))
    assert err < 1e-7
    assert err < err1  # more substeps are closer


def test_crash_below_floor_names_state_and_time():
    x = qp.hover_state(z=0.05)
    with pytest.raises(qp.QuadrotorCrash, match=r"t = 0\.1\d* s: below the floor .*\(z = ") as ei:
        t = 0.0
        for _ in range(1000):
            x = qp.step(x, np.zeros(4), 0.01, P, t=t)
            t += 0.01
    assert ei.value.state == "z" and ei.value.time > 0.09
    assert isinstance(ei.value, ArithmeticError)


def test_crash_on_tilt_and_non_finite():
    x = qp.hover_state(z=5.0)
    with pytest.raises(qp.QuadrotorCrash, match=r"tilt beyond max_tilt = 80 deg \(phi = "):
        for k in range(200):
            x = qp.step(x, P.u_hover + np.array([0, 0.5, 0, 0]), 0.01, P, t=0.01 * k)
    bad = qp.hover_state()
    bad[qp.IQ] = np.nan
    with pytest.raises(qp.QuadrotorCrash, match=r"non-finite state \(q = nan\)"):
        qp.step(bad, P.u_hover, 0.01, P, t=2.0)


def test_sensor_is_seeded_and_restorable():
    s1 = qp.QuadSensor(np.full(12, 0.1), seed=7)
    s2 = qp.QuadSensor(np.full(12, 0.1), seed=7)
    x = qp.hover_state()
    np.testing.assert_array_equal(s1.measure(x), s2.measure(x))
    state = json.loads(json.dumps(s1.get_state()))
    a = s1.measure(x)
    s3 = qp.QuadSensor()
    s3.set_state(state)
    np.testing.assert_array_equal(s3.measure(x), a)
    clean = qp.QuadSensor()
    np.testing.assert_array_equal(clean.measure(x), x)


def test_params_round_trip():
    d = json.loads(json.dumps(P.to_dict()))
    assert qp.QuadrotorParams.from_dict(d) == P


def test_sensor_draws_the_portable_stream():
    """The noise is prng.Stream(seed, SENSOR_NOISE_PURPOSE): 12 normals per measurement in
    state order, drawn also where the std is zero (the native plant draws the same)."""
    import prng

    std = np.array([0.1, 0.0] * 6)
    s = qp.QuadSensor(std, seed=-3)
    ref = prng.Stream(-3, qp.SENSOR_NOISE_PURPOSE)
    x = qp.hover_state(1.0, 2.0, 3.0)
    for _ in range(3):
        n = np.array(ref.normals(12))
        np.testing.assert_array_equal(s.measure(x), x + std * n)
    state = json.loads(json.dumps(s.get_state()))
    assert len(state["rng"]) == 4
    again = qp.QuadSensor()
    again.set_state(state)
    np.testing.assert_array_equal(again.measure(x), s.measure(x))


def test_params_that_divide_must_be_positive():
    with pytest.raises(ValueError, match=r"QuadrotorParams: kf must be > 0 \(it divides in the model\), "
                                         r"got 0\.0; m must be > 0"):
        qp.QuadrotorParams(kf=0.0, m=-1.0)


def test_blow_up_inside_the_step_is_a_non_finite_state_crash():
    """h = 50 s is far beyond RK4's stability: an angle becomes infinite inside the step
    (math.cos would raise ValueError); the step reports a non-finite state instead."""
    x = qp.hover_state()
    with pytest.raises(qp.QuadrotorCrash, match=r"non-finite state \(x = nan\)"):
        for k in range(100):
            x = qp.step(x, P.u_hover + np.array([0.0, 0.0, 0.0, 1.0]), 50.0, P, t=50.0 * k)
