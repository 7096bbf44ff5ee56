"""Tests of the discrete LQG servo core (MATLAB lqg/lqi/kalman/lqgtrack semantics)."""

import json
import math

import numpy as np
import pytest

from controller_fmu import lqg


@pytest.mark.parametrize("a,b,Q,R", [(0.0, 1.0, 4.0, 0.25), (-1.0, 2.0, 3.0, 0.5), (0.7, 1.0, 1.0, 2.0)])
def test_scalar_continuous_lqr_closed_form(a, b, Q, R):
    """CARE 2aS - b^2 S^2 / R + Q = 0  ->  S = R (a + sqrt(a^2 + b^2 Q/R)) / b^2, K = b S / R."""
    K, S = lqg.lqr([[a]], [[b]], [[Q]], [[R]])
    S_ref = R * (a + math.sqrt(a * a + b * b * Q / R)) / (b * b)
    assert S[0, 0] == pytest.approx(S_ref, rel=1e-12)
    assert K[0, 0] == pytest.approx(b * S_ref / R, rel=1e-12)
    if a == 0.0 and b == 1.0:
        assert S[0, 0] == pytest.approx(math.sqrt(Q * R), rel=1e-12)


@pytest.mark.parametrize("Q,R", [(1.0, 1.0), (10.0, 0.1), (0.01, 5.0)])
def test_scalar_discrete_lqr_closed_form(Q, R):
    """a = b = 1: DARE S = Q + S - S^2/(R + S)  ->  S = (Q + sqrt(Q^2 + 4QR))/2, K = S/(R + S)."""
    K, S = lqg.dlqr([[1.0]], [[1.0]], [[Q]], [[R]])
    S_ref = 0.5 * (Q + math.sqrt(Q * Q + 4 * Q * R))
    assert S[0, 0] == pytest.approx(S_ref, rel=1e-12)
    assert K[0, 0] == pytest.approx(S_ref / (R + S_ref), rel=1e-12)


@pytest.mark.parametrize("Qn,Rn", [(1.0, 1.0), (5.0, 1.0), (0.01, 2.0)])
def test_scalar_kalman_closed_forms(Qn, Rn):
    """Random walk observed in noise.

    Discrete: P = P - P^2/(P + Rn) + Qn -> P = (Qn + sqrt(Qn^2 + 4 Qn Rn))/2, M = P/(P + Rn), L = M.
    Continuous: 0 = Qn - P^2/Rn -> P = sqrt(Qn Rn), L = sqrt(Qn/Rn).
    """
    L, M, P = lqg.dlqe([[1.0]], [[1.0]], [[Qn]], [[Rn]])
    P_ref = 0.5 * (Qn + math.sqrt(Qn * Qn + 4 * Qn * Rn))
    assert P[0, 0] == pytest.approx(P_ref, rel=1e-12)
    assert M[0, 0] == pytest.approx(P_ref / (P_ref + Rn), rel=1e-12)
    assert L[0, 0] == pytest.approx(M[0, 0], rel=1e-12)
    Lc, Pc = lqg.lqe([[0.0]], [[1.0]], [[Qn]], [[Rn]])
    assert Pc[0, 0] == pytest.approx(math.sqrt(Qn * Rn), rel=1e-12)
    assert Lc[0, 0] == pytest.approx(math.sqrt(Qn / Rn), rel=1e-12)


def test_matrix_gains_match_python_control():
    """Cross-check dlqr/dlqe on a random 4-state system with python-control (1e-8 relative)."""
    import control  # a dependency of the project (pyproject.toml), not optional

    rng = np.random.default_rng(3)
    A = rng.normal(size=(4, 4)) * 0.4
    B = rng.normal(size=(4, 2))
    C = rng.normal(size=(2, 4))
    Q, R = np.diag([1.0, 2.0, 3.0, 4.0]), np.diag([0.5, 2.0])
    K, S = lqg.dlqr(A, B, Q, R)
    Kc, Sc, _ = control.dlqr(A, B, Q, R)
    np.testing.assert_allclose(K, Kc, rtol=1e-8, atol=1e-10)
    Qn, Rn = np.eye(4) * 0.3, np.eye(2)
    L, M, P = lqg.dlqe(A, C, Qn, Rn)
    Lc, Pc, _ = control.dlqe(A, np.eye(4), C, Qn, Rn)
    # python-control 0.10's dlqe returns the predictor gain A P C' (C P C' + R)^-1 = L.
    np.testing.assert_allclose(L, Lc, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(A @ M, L, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(P, Pc, rtol=1e-8, atol=1e-10)


def _first_order(Ts=0.1):
    """x' = -x + u + d, y = x (d enters like u)."""
    A, B, C, D = [[-1.0]], [[1.0]], [[1.0]], [[0.0]]
    return A, B, C, D


def _sim(design, n, r, d=0.0, noise=None):
    """Exact ZOH simulation of the first-order plant with the controller."""
    Ad, Bd = lqg.c2d_zoh([[-1.0]], [[1.0]], design.Ts)
    ctrl = lqg.LQGController(design)
    x, ys, us = 0.0, [], []
    for k in range(n):
        y = x + (0.0 if noise is None else noise[k])
        u = ctrl.step([y], [r])[0]
        ys.append(x)
        us.append(u)
        x = Ad[0, 0] * x + Bd[0, 0] * (u + d)
    return np.array(ys), np.array(us)


@pytest.mark.parametrize("dof", [1, 2])
@pytest.mark.parametrize("estimator", ["delayed", "current"])
def test_integral_action_removes_constant_disturbance(dof, estimator):
    """A constant input disturbance d = 0.5 leaves no steady error (< 1e-9 after 60 s)."""
    A, B, C, D = _first_order()
    des = lqg.design_lqg(A, B, C, D, np.eye(2), np.diag([1.0, 0.1]), [[1.0]], 0.1, dof=dof,
                         estimator=estimator)
    y, u = _sim(des, 600, r=1.0, d=0.5)
    assert abs(y[-1] - 1.0) < 1e-9
    assert u[-1] == pytest.approx(1.0 - 0.5, abs=1e-9)  # u + d balances y = 1


def test_without_integral_weight_steady_error_remains():
    """Contrast: the LQR part alone (QI ~ 0) leaves the disturbance error for a long time."""
    A, B, C, D = _first_order()
    des = lqg.design_lqg(A, B, C, D, np.eye(2), np.diag([1.0, 0.1]), [[1e-12]], 0.1, dof=2)
    y, _ = _sim(des, 600, r=0.0, d=0.5)
    assert abs(y[-1]) > 0.1


def test_two_dof_has_no_reference_feedthrough_through_estimator():
    """Reference step at n = 0 on a plant at rest (y = 0 for n <= 1 because of the hold).

    2-DOF: r reaches u only through the integrator: u[0] = 0, u[1] = -Ki Ts r exactly.
    1-DOF (delayed): the estimator sees -e = -r at n = 0: xhat[1] = -L r, so
    u[1] = (Kx L - Ki Ts) r: the extra Kx L r is the 1-DOF kick.
    Current estimator: 1-DOF reacts at n = 0 already, u[0] = Kx M r; 2-DOF does not.
    """
    A, B, C, D = _first_order()
    kw = dict(QXU=np.diag([1.0, 0.01]), QWV=np.diag([1.0, 0.01]), QI=[[10.0]], Ts=0.1)
    d2 = lqg.design_lqg(A, B, C, D, dof=2, **kw)
    d1 = lqg.design_lqg(A, B, C, D, dof=1, **kw)
    _, u2 = _sim(d2, 3, r=1.0)
    _, u1 = _sim(d1, 3, r=1.0)
    Kx, Ki, L, Ts = d1.Kx[0, 0], d1.Ki[0, 0], d1.L[0, 0], d1.Ts
    assert u2[0] == 0.0 and u1[0] == 0.0
    assert u2[1] == pytest.approx(-Ki * Ts, rel=1e-12)
    assert u1[1] == pytest.approx(Kx * L - Ki * Ts, rel=1e-12)
    assert abs(u1[1]) > 3 * abs(u2[1])
    c2 = lqg.LQGController(lqg.design_lqg(A, B, C, D, dof=2, estimator="current", **kw))
    c1 = lqg.LQGController(lqg.design_lqg(A, B, C, D, dof=1, estimator="current", **kw))
    assert c2.step([0.0], [1.0])[0] == 0.0
    assert c1.step([0.0], [1.0])[0] == pytest.approx(c1.design.Kx[0, 0] * c1.design.M[0, 0], rel=1e-12)


def test_one_dof_step_has_larger_kick_and_overshoot():
    """Over a whole reference step the 1-DOF form uses a larger peak input and overshoots more."""
    A, B, C, D = _first_order()
    kw = dict(QXU=np.diag([1.0, 0.01]), QWV=np.diag([1.0, 0.01]), QI=[[10.0]], Ts=0.1)
    y1, u1 = _sim(lqg.design_lqg(A, B, C, D, dof=1, **kw), 200, r=1.0)
    y2, u2 = _sim(lqg.design_lqg(A, B, C, D, dof=2, **kw), 200, r=1.0)
    assert np.max(np.abs(u1)) > 1.5 * np.max(np.abs(u2))
    assert np.max(y1) - 1.0 > np.max(y2) - 1.0
    assert abs(y1[-1] - 1.0) < 1e-6 and abs(y2[-1] - 1.0) < 1e-6


def test_tracked_subset_and_full_reference():
    """Two outputs measured, one tracked: r may be the tracked part or a full output reference."""
    A = [[0.0, 1.0], [0.0, -0.5]]
    B = [[0.0], [1.0]]
    C = np.eye(2)
    des = lqg.design_lqg(A, B, C, None, np.eye(3), np.eye(4), [[1.0]], 0.05, dof=1, tracked=[0])
    assert des.Kx.shape == (1, 2) and des.Ki.shape == (1, 1) and des.Cr.tolist() == [[1.0, 0.0]]
    c_a, c_b = lqg.LQGController(des), lqg.LQGController(des)
    ua = c_a.step([0.1, 0.0], [1.0])
    ub = c_b.step([0.1, 0.0], [1.0, 0.0])
    np.testing.assert_array_equal(ua, ub)
    with pytest.raises(ValueError, match="reference has 3 entries, expected nr = 1 or ny = 2"):
        c_a.step([0.0, 0.0], [1.0, 2.0, 3.0])


def test_design_and_state_json_round_trip():
    """Design via JSON gives the same controller; restoring a saved state reproduces the future (exactly)."""
    A, B, C, D = _first_order()
    des = lqg.design_lqg(A, B, C, D, np.eye(2), np.diag([1.0, 0.1]), [[1.0]], 0.1, dof=2,
                         u_op=[0.3], y_op=[0.2])
    des2 = lqg.LQGDesign.from_json(des.to_json())
    c1, c2 = lqg.LQGController(des), lqg.LQGController(des2)
    rng = np.random.default_rng(0)
    ys = rng.normal(size=20)
    for y in ys[:10]:
        assert c1.step([y], [1.0])[0] == c2.step([y], [1.0])[0]
    saved = json.loads(json.dumps(c1.get_state()))
    ref = [c1.step([y], [1.0])[0] for y in ys[10:]]
    c3 = lqg.LQGController(des2)
    c3.set_state(saved)
    assert [c3.step([y], [1.0])[0] for y in ys[10:]] == ref


def test_design_errors_list_all_problems():
    with pytest.raises(lqg.LQGDesignError, match=r"QXU is \(3, 3\), expected \(2, 2\); .*QI is \(2, 2\)"):
        lqg.design_lqg([[-1.0]], [[1.0]], [[1.0]], None, np.eye(3), np.eye(2), np.eye(2), 0.1)
    with pytest.raises(lqg.LQGDesignError, match="dof must be 1 or 2"):
        lqg.design_lqg([[-1.0]], [[1.0]], [[1.0]], None, np.eye(2), np.eye(2), [[1.0]], 0.1, dof=3)
    assert issubclass(lqg.LQGDesignError, ValueError)


def test_continuous_weights_conversion():
    """continuous_weights maps Qn -> Qn Ts, Rn -> Rn / Ts (Kalman gain shrinks); LQR gain unchanged."""
    A, B, C, D = _first_order()
    args = (A, B, C, D, np.eye(2), np.diag([1.0, 1.0]), [[1.0]], 0.1)
    d_disc = lqg.design_lqg(*args)
    d_cont = lqg.design_lqg(*args, continuous_weights=True)
    np.testing.assert_allclose(d_cont.Kx, d_disc.Kx, rtol=1e-10)
    np.testing.assert_allclose(d_cont.Ki, d_disc.Ki, rtol=1e-10)
    L_ref, _, _ = lqg.dlqe(d_disc.Ad, C, [[0.1]], [[10.0]])
    np.testing.assert_allclose(d_cont.L, L_ref, rtol=1e-12)
