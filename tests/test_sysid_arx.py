"""ARX (eq. 16): exact recovery, prediction, steady state, AIC order search."""

import numpy as np
import pytest

from sysid.arx import ArxModel, SteadyStateError, fit_arx, order_search
from sysid.data import IdData


def true_model(seed=0, ny=3, nu=1, nk=2):
    rng = np.random.default_rng(seed)
    # per output: poles 0.8 e^{+-0.3i}, then 0.3; eq. (16) sign: A_k = -a_k
    poles = [0.8 * np.exp(0.3j), 0.8 * np.exp(-0.3j), 0.3, -0.2][:ny] if ny > 1 else [0.8]
    a = -np.poly(poles).real[1:]
    A = np.stack([-a[k] * np.eye(3) + 0.01 * rng.standard_normal((3, 3)) for k in range(ny)])
    B = 0.1 * rng.standard_normal((nu, 3, 4))
    B[0] += 0.1 * np.array([[1, -.5, -.5, 0], [0, 1, -1, 0], [0, 0, 0, 1.0]])
    return ArxModel(ny, nu, nk, A, B, Y0=np.array([0.05, -0.02, 0.01]),
                    Sigma=np.eye(3), N=0)


def make_data(model, N=600, noise=0.0, seed=1):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((N, 4))
    y = model.simulate(u, e=noise * rng.standard_normal((N, 3)))
    return IdData(u, y, 0.1, {"seed": seed})


def test_noise_free_fit_is_exact():
    m = true_model()
    est = fit_arx(make_data(m), 3, 1, 2)
    np.testing.assert_allclose(est.A, m.A, atol=1e-10)
    np.testing.assert_allclose(est.B, m.B, atol=1e-10)
    np.testing.assert_allclose(est.Y0, m.Y0, atol=1e-10)
    assert est.n_params == 3 + 27 + 12 and est.n == 3


def test_residual_std_matches_noise():
    m = true_model()
    d = make_data(m, N=2000, noise=0.05)
    est = fit_arx(d, 3, 1, 2)
    r = est.residuals(d)
    assert np.all(np.isnan(r[:est.t0]))
    np.testing.assert_allclose(np.nanstd(r, axis=0), 0.05, rtol=0.06)
    np.testing.assert_allclose(np.sqrt(np.diag(est.Sigma)), 0.05, rtol=0.06)
    # one-step prediction equals the regression fit
    np.testing.assert_allclose(est.predict(d)[est.t0:], d.y[est.t0:] - r[est.t0:])


def test_steady_state_is_a_fixed_point_and_minimum_norm():
    m = true_model()
    Ys = np.array([22.0, 20.0, 5.0])
    Us, Ys_ = m.steady_state(Ys)
    y = m.simulate(np.tile(Us, (50, 1)), y_past=np.tile(Ys, (m.n, 1)),
                   u_past=np.tile(Us, (m.n, 1)))
    np.testing.assert_allclose(y, np.tile(Ys, (50, 1)), atol=1e-10)
    # minimum norm: Us is orthogonal to the null space of sum B
    null = np.linalg.svd(m.B.sum(0))[2][-1]
    assert abs(null @ Us) < 1e-10
    # a reference input moves Us along the null space only
    Us2, _ = m.steady_state(Ys, Us_ref=[1, 1, 1, 1])
    np.testing.assert_allclose(m.B.sum(0) @ Us2, m.B.sum(0) @ Us, atol=1e-10)


def test_steady_state_unreachable_raises():
    m = true_model()
    m.B[0][:, :] = 0.0
    m.B[0][0, 0] = 1.0          # rank 1: only pitch can be held
    with pytest.raises(SteadyStateError, match="rank 1"):
        m.steady_state([1.0, 2.0, 3.0])


def test_aic_definition_and_order_search_finds_true_orders():
    m = true_model(ny=2, nu=1, nk=2)
    d = make_data(m, N=800, noise=0.02, seed=3)
    res = order_search(d, range(1, 5), range(1, 4), range(1, 4))
    assert len(res.table) == 36
    assert len(set(res.table["N"])) == 1          # common samples for all orders
    best = res.best
    assert (best.ny, best.nu, best.nk) == (2, 1, 2)
    sign, logdet = np.linalg.slogdet(best.Sigma)
    assert best.aic() == pytest.approx(best.N * logdet + 2 * best.n_params)
    text = str(res)
    assert text.splitlines()[0].split()[:3] == ["ny", "nu", "nk"]
    assert len(text.splitlines()) == 38


def test_json_round_trip(tmp_path):
    m = true_model()
    m2 = ArxModel.load(m.save(tmp_path / "arx.json"))
    for f in ("A", "B", "Y0", "Sigma"):
        np.testing.assert_array_equal(getattr(m2, f), getattr(m, f))
    assert (m2.ny, m2.nu, m2.nk) == (3, 1, 2)


def test_fit_rejects_bad_data():
    d = make_data(true_model(), N=600)
    d.u[:, 1] = 0.0
    with pytest.raises(ValueError, match=r"\(Vr\) is constant"):
        fit_arx(d, 3, 1, 2)
