"""RBF-ARX (eq. 24-28) and SNPOM on a synthetic system with known coefficients."""


import numpy as np
import pytest

from sysid.arx import fit_arx
from sysid.rbfarx import TIE_RTOL, RbfArxModel, best_start, fit_rbfarx, rbf_basis
from experiments.identification.synthetic import example_data, example_model, max_spectral_radius


@pytest.fixture(scope="module")
def case():
    true = example_model(ny=2, nu=1, nk=1, h=1, seed=0)
    data, e = example_data(true, N=800, seed=1, noise_std=0.01)
    fit = fit_rbfarx(data, 2, 1, 1, 1, n_starts=3, seed=0)
    return true, data, e, fit


def test_example_is_stable_and_exciting():
    true = example_model(2, 1, 1, 1)
    assert max_spectral_radius(true) < 0.9
    data, _ = example_data(true, 800)
    # w sweeps well past the centres
    assert np.all(data.y[:, :2].min(0) < true.Z_Y.min(0) - 1)
    assert np.all(data.y[:, :2].max(0) > true.Z_Y.max(0) + 1)


def test_basis_definition():
    Z = np.array([[1.0, 2.0]])
    lam = np.array([[0.5, 2.0]])
    g = rbf_basis(np.array([2.0, 1.0]), Z, lam)
    np.testing.assert_allclose(g, [1.0, np.exp(-(0.5 * 1 + 2.0 * 1))])


def test_true_model_residual_is_the_noise(case):
    true, data, e, _ = case
    np.testing.assert_allclose(true.residuals(data)[true.t0:], e[true.t0:], atol=1e-12)


def test_snpom_recovers_coefficients(case):
    """Tolerances (noise 0.01, N = 800): local coefficients over the visited w:
    C within 0.02, A within 0.1, B within 0.015; centres within 0.1 (w spans
    about 6 units), scalings within 30 %."""
    true, data, _, fit = case
    est = fit.model
    W = data.y[:-1:4, :2]
    for w in W:
        a, b = true.local(w), est.local(w)
        assert np.abs(a.C - b.C).max() < 0.02
        assert np.abs(a.A - b.A).max() < 0.1
        assert np.abs(a.B - b.B).max() < 0.015
    np.testing.assert_allclose(est.Z_Y, true.Z_Y, atol=0.1)
    np.testing.assert_allclose(est.Z_U, true.Z_U, atol=0.1)
    np.testing.assert_allclose(est.lam_Y, true.lam_Y, rtol=0.3)
    np.testing.assert_allclose(est.lam_U, true.lam_U, rtol=0.3)


def test_snpom_residual_std_is_noise_std_and_beats_arx(case):
    true, data, _, fit = case
    r = fit.model.residuals(data)[fit.model.t0:]
    np.testing.assert_allclose(r.std(0), 0.01, rtol=0.05)
    arx = fit_arx(data, 2, 1, 1)
    assert np.nanvar(arx.residuals(data), axis=0).sum() > 2 * r.var(0).sum()
    # independent test data: still at the noise level
    test, _ = example_data(true, 600, seed=9, noise_std=0.01)
    rt = fit.model.residuals(test)[fit.model.t0:]
    np.testing.assert_allclose(rt.std(0), 0.01, rtol=0.1)


def test_history_and_starts(case):
    _, _, _, fit = case
    assert len(fit.starts) == 3
    costs = [s.cost for s in fit.starts]
    assert fit.best == best_start(costs)
    # the lowest cost wins; a cost within TIE_RTOL of it is the same minimum, the lowest index wins
    assert costs[fit.best] <= min(costs) * (1 + TIE_RTOL)
    assert all(c > min(costs) * (1 + TIE_RTOL) for c in costs[:fit.best])
    for s in fit.starts:
        assert s.history.size == s.nfev      # every trial point of LM, accepted or not
        assert s.converged and s.status in (1, 2, 3), s.message
        assert s.best_so_far[-1] <= s.history[0]
        assert s.best_so_far[-1] == s.cost


def test_noise_free_recovery_is_tight():
    true = example_model(2, 1, 1, 1)
    data, _ = example_data(true, 500, seed=4, noise_std=1e-6)
    est = fit_rbfarx(data, 2, 1, 1, 1, n_starts=3, seed=0).model
    np.testing.assert_allclose(est.Z_Y, true.Z_Y, atol=1e-3)
    np.testing.assert_allclose(est.lam_U, true.lam_U, rtol=1e-3)
    for w in data.y[:-1:25, :2]:
        np.testing.assert_allclose(est.local(w).A, true.local(w).A, atol=1e-3)


def test_paper_orders_fit(case):
    true = example_model(3, 1, 2, 1, seed=0)
    data, _ = example_data(true, 800, seed=2)
    fit = fit_rbfarx(data, 3, 1, 2, 1, n_starts=2, seed=0)
    r = fit.model.residuals(data)[fit.model.t0:]
    np.testing.assert_allclose(r.std(0), 0.01, rtol=0.05)
    assert fit.model.n == 3


def test_steady_state_eq25_is_a_fixed_point():
    true = example_model(3, 1, 2, 1)
    Ys = np.array([0.4, -0.3, 0.2])
    Us, Ys_, loc = true.steady_state(Ys)
    np.testing.assert_allclose(loc.w, Ys[:2])
    y = true.simulate(np.tile(Us, (100, 1)), y_past=np.tile(Ys, (true.n, 1)),
                      u_past=np.tile(Us, (true.n, 1)))
    np.testing.assert_allclose(y, np.tile(Ys, (100, 1)), atol=1e-12)


def test_local_state_space_matches_frozen_model():
    true = example_model(3, 1, 2, 1)
    loc = true.local([0.2, 0.1])
    ss = loc.state_space()
    dU = np.random.default_rng(0).standard_normal((50, 4))
    # frozen-w incremental model simulated directly
    y = np.zeros((50 + 3, 3))
    uu = np.vstack([np.zeros((3, 4)), dU])
    for t in range(3, 53):
        y[t] = sum(loc.A[k] @ y[t - 1 - k] for k in range(3)) + loc.B[0] @ uu[t - 2]
    np.testing.assert_allclose(ss.simulate(dU)[0], y[3:], atol=1e-12)


def test_aic_formulas(case):
    _, _, _, fit = case
    m = fit.model
    lin = (1 + 1) * (3 + 9 * 2 + 12 * 1)
    assert m.n_linear == lin
    assert m.n_params("paper") == lin + 2 * 1 * 2 + 2
    assert m.n_params("count") == lin + 4 * 1 * 2
    logdet = np.linalg.slogdet(m.Sigma)[1]
    assert m.aic() == pytest.approx(m.N * logdet + 2 * m.n_params("count"))
    with pytest.raises(ValueError, match="formula"):
        m.n_params("other")


def test_json_round_trip_and_local(case, tmp_path):
    _, data, _, fit = case
    m = fit.model
    m2 = RbfArxModel.load(m.save(tmp_path / "rbfarx.json"))
    np.testing.assert_array_equal(m2.predict(data), m.predict(data))
    for w in data.y[:200:37, :2]:  # the loaded model's local ARX equals the fitted one's
        a, b = m2.local(w), m.local(w)
        for x, y in ((a.C, b.C), (a.A, b.A), (a.B, b.B)):
            np.testing.assert_array_equal(x, y)


def test_lambda_must_be_positive():
    m = example_model(2, 1, 1, 1)
    d = m.to_dict()
    d["lam_Y"] = [[-1.0, 1.0]]
    with pytest.raises(ValueError, match="positive"):
        RbfArxModel.from_dict(d)


@pytest.mark.parametrize("orders", [(2, 1, 1, 1), (3, 1, 2, 2)])
def test_variable_projection_jacobian_equals_central_differences(orders):
    """The Golub-Pereyra Jacobian of SNPOM against central differences (step 1e-6: error ~1e-10 of
    the largest entry, plus the rounding ~1e-10 / 1e-6)."""
    from sysid._regress import lag_rows_multi
    from sysid.rbfarx import _Problem

    ny, nu, nk, h = orders
    true = example_model(ny, nu, nk, h, seed=0)
    data, _ = example_data(true, 400, seed=1, noise_std=0.01)
    prob = _Problem(lag_rows_multi([data], ny, nu, nk), ny, nu, h, (0, 1), None, 1e-10)
    th = prob.random_start(np.random.default_rng(3))
    prob.evaluate(th)
    J = prob.jacobian(th)
    eps = 1e-6
    Jfd = np.column_stack([(prob.residual(th + eps * e) - prob.residual(th - eps * e)) / (2 * eps)
                           for e in np.eye(th.size)])
    assert np.max(np.abs(J - Jfd)) <= 2e-4 * np.max(np.abs(Jfd))


def test_snpom_converges_to_its_tolerance_on_the_grid(case):
    """Every start stops on a convergence test, not the iteration cap; its end point lies on the grid
    and a start from it moves no more than the tolerance."""
    from sysid.rbfarx import THETA_GRID

    _, data, _, fit = case
    for s in fit.starts:
        assert s.status in (1, 2, 3) and s.nit < 2000
        assert np.array_equal(np.round(s.theta / THETA_GRID) * THETA_GRID, s.theta)
    again = fit_rbfarx(data, 2, 1, 1, 1, theta0=[fit.starts[fit.best].theta])
    assert again.starts[0].cost <= fit.starts[fit.best].cost
    assert np.max(np.abs(again.starts[0].theta - fit.starts[fit.best].theta)) <= 1e-6
    assert again.starts[0].cost == pytest.approx(fit.starts[fit.best].cost, rel=1e-12)


def test_ties_go_to_the_lowest_start_index():
    assert best_start([2.0, 1.0, 1.0 + 1e-12, 3.0]) == 1
    assert best_start([1.0 + 1e-12, 1.0, 1.5]) == 0     # within TIE_RTOL of the lowest: the same minimum
    assert best_start([1.0 + 1e-6, 1.0]) == 1
