"""State space with integral states (eq. 19-20) and its DARE (eq. 22-23, controller_fmu.lqr)."""

import numpy as np
import pytest
import scipy.linalg

from controller_fmu.lqr import DareSolver, dare_residual, dlqr
from sysid.arx import ArxModel
from sysid.statespace import incremental_state_space, observer_state


def random_arx(ny, nu, nk, seed):
    rng = np.random.default_rng(seed)
    A = 0.3 * rng.standard_normal((ny, 3, 3)) / ny
    B = rng.standard_normal((nu, 3, 4))
    return ArxModel(ny, nu, nk, A, B, Y0=np.zeros(3), Sigma=np.eye(3), N=0)


@pytest.mark.parametrize("ny,nu,nk", [(3, 1, 2), (1, 1, 1), (2, 3, 1), (1, 2, 3), (4, 3, 3),
                                      (3, 2, 2)])
def test_state_space_reproduces_difference_equation(ny, nu, nk):
    m = random_arx(ny, nu, nk, seed=ny * 100 + nu * 10 + nk)
    u = np.random.default_rng(7).standard_normal((120, 4))
    y = m.simulate(u)                       # from rest, Y0 = 0
    ss = m.state_space()
    n = max(ny, nu + nk - 1)
    assert ss.n == n and ss.A.shape == (3 * (n + 1), 3 * (n + 1)) and ss.B.shape == (3 * (n + 1), 4)
    dy, X = ss.simulate(u)
    np.testing.assert_allclose(dy, y, atol=1e-12 * max(1.0, np.abs(y).max()))
    # integral state s^l(t) = sum_{i<t} x^l_1(i)
    for l in range(3):
        s = X[:-1, ss.index_integral(l)]
        np.testing.assert_allclose(s[1:], np.cumsum(y[:-1, l]), atol=1e-9)
    # paper's beta: no direct input into the integral rows
    assert np.all(ss.B[[ss.index_integral(l) for l in range(3)]] == 0)


def test_deviation_model_around_steady_state():
    m = random_arx(3, 1, 2, seed=5)
    m.Y0 = np.array([0.3, -0.2, 0.1])
    Ys = np.array([22.0, 20.0, 0.0])
    Us, _ = m.steady_state(Ys)
    dU = np.random.default_rng(2).standard_normal((80, 4))
    y = m.simulate(Us + dU, y_past=np.tile(Ys, (m.n, 1)), u_past=np.tile(Us, (m.n, 1)))
    dy, _ = m.state_space().simulate(dU)
    np.testing.assert_allclose(y - Ys, dy, atol=1e-11)


def test_scalar_dlqr_analytic():
    # x+ = a x + b u: P solves b^2 P^2 + (r(1-a^2) - q b^2) P - q r = 0
    a, b, q, r = 1.2, 0.5, 2.0, 0.3
    K, P = dlqr(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))
    c1 = r * (1 - a * a) - q * b * b
    Pa = (-c1 + np.sqrt(c1 * c1 + 4 * b * b * q * r)) / (2 * b * b)
    assert P[0, 0] == pytest.approx(Pa, rel=1e-12)
    assert K[0, 0] == pytest.approx(b * Pa * a / (r + b * b * Pa), rel=1e-12)


def test_dlqr_matches_scipy_and_stabilises_integral_model():
    ss = random_arx(3, 1, 2, seed=11).state_space()
    Q, R = np.eye(ss.n_states), 0.5 * np.eye(4)
    K, P = dlqr(ss.A, ss.B, Q, R)
    P_ref = scipy.linalg.solve_discrete_are(ss.A, ss.B, Q, R)
    np.testing.assert_allclose(P, P_ref, rtol=1e-9, atol=1e-9)
    assert np.abs(np.linalg.eigvals(ss.A - ss.B @ K)).max() < 1
    assert dare_residual(ss.A, ss.B, Q, R, P) < 1e-9
    # the paper's form of eq. (23): K = R^-1 B' A'^-1 (P - Q)
    K_paper = np.linalg.solve(R, ss.B.T @ np.linalg.solve(ss.A.T, P - Q))
    np.testing.assert_allclose(K, K_paper, rtol=1e-7, atol=1e-8)


def test_warm_start_agrees_with_cold_on_slow_drift():
    m = random_arx(3, 1, 2, seed=3)
    Q, R = np.eye(12), np.eye(4)
    solver = DareSolver(Q, R)
    for i in range(30):
        A = m.A * (1 + 0.01 * np.sin(0.3 * i))
        ss = incremental_state_space(-A, m.B * (1 + 0.02 * np.cos(0.2 * i)), m.nk)
        K, P = solver.solve(ss.A, ss.B)
        K0, P0 = dlqr(ss.A, ss.B, Q, R)
        np.testing.assert_allclose(P, P0, rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(K, K0, rtol=1e-8, atol=1e-8)
    assert solver.n_calls == 30 and solver.n_fallback == 1   # only the first call


def test_warm_start_falls_back_when_start_does_not_stabilise():
    m = random_arx(3, 1, 2, seed=3)
    ss = m.state_space()
    Q, R = np.eye(12), np.eye(4)
    K, P = dlqr(ss.A, ss.B, Q, R, P0=np.zeros((12, 12)))   # K0 = 0: A has integrators
    np.testing.assert_allclose(P, scipy.linalg.solve_discrete_are(ss.A, ss.B, Q, R),
                               rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("ny,nu,nk", [(3, 1, 2), (2, 3, 1), (1, 2, 3)])
def test_observer_state_rebuilds_simulated_state(ny, nu, nk):
    m = random_arx(ny, nu, nk, seed=1)
    u = np.random.default_rng(3).standard_normal((40, 4))
    y = m.simulate(u)
    ss = m.state_space()
    _, X = ss.simulate(u)
    n = ss.n
    for t in range(n, 40):
        integ = y[:t].sum(axis=0)
        Xt = observer_state(-m.A, m.B, nk, y[t - n + 1:t + 1][::-1],
                            u[t - n + 1:t][::-1], integ)
        np.testing.assert_allclose(Xt, X[t], atol=1e-12)
