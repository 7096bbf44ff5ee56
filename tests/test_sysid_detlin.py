"""sysid._detlin: BLAS-free linear algebra and exp, checked against numpy/LAPACK with stated tolerances."""
import math

import numpy as np
import pytest

from sysid._detlin import cho_solve, cholesky, exp, gram, inv_lower, logdet_spd, lstsq_qr, matmul, tmatmul

RNG = np.random.default_rng(19)


def test_products_equal_numpy_to_rounding():
    A, B, C = RNG.standard_normal((300, 20)), RNG.standard_normal((20, 7)), RNG.standard_normal((300, 7))
    np.testing.assert_allclose(matmul(A, B), A @ B, rtol=0, atol=1e-13)
    np.testing.assert_allclose(tmatmul(A, C), A.T @ C, rtol=0, atol=1e-12)
    G = gram(A)
    np.testing.assert_allclose(G, A.T @ A, rtol=0, atol=1e-12)
    assert np.array_equal(G, G.T)


def test_cholesky_solves_and_inverse():
    X = RNG.standard_normal((200, 30))
    G = gram(X) + 0.1 * np.eye(30)
    L = cholesky(G)
    assert np.array_equal(L, np.tril(L))
    np.testing.assert_allclose(L, np.linalg.cholesky(G), rtol=0, atol=1e-12)
    B = RNG.standard_normal((30, 4))
    np.testing.assert_allclose(cho_solve(L, B), np.linalg.solve(G, B), rtol=0, atol=1e-13)
    np.testing.assert_allclose(cho_solve(L, B[:, 0]), np.linalg.solve(G, B[:, 0]), rtol=0, atol=1e-13)
    np.testing.assert_allclose(inv_lower(L) @ L, np.eye(30), rtol=0, atol=1e-13)
    assert logdet_spd(G) == pytest.approx(np.linalg.slogdet(G)[1], rel=1e-13)
    with pytest.raises(np.linalg.LinAlgError, match="positive definite"):
        cholesky(np.array([[1.0, 2.0], [2.0, 1.0]]))
    assert logdet_spd(np.array([[1.0, 2.0], [2.0, 1.0]])) == -math.inf


def test_householder_least_squares_is_the_lstsq_solution():
    X = np.hstack([np.ones((500, 1)), np.cumsum(RNG.standard_normal((500, 12)), axis=0)])  # lagged-signal-like
    theta = RNG.standard_normal((13, 3))
    Y = X @ theta + 0.01 * RNG.standard_normal((500, 3))
    ref, *_ = np.linalg.lstsq(X, Y, rcond=None)
    cond = np.linalg.cond(X)
    np.testing.assert_allclose(lstsq_qr(X, Y), ref, rtol=0, atol=cond * 1e-15 * np.abs(ref).max())
    np.testing.assert_allclose(lstsq_qr(X, Y[:, 1]), ref[:, 1], rtol=0, atol=cond * 1e-15 * np.abs(ref).max())
    with pytest.raises(np.linalg.LinAlgError, match="column 2"):
        lstsq_qr(np.column_stack([X[:, :2], X[:, 1]]), Y)


def test_exp_is_within_one_ulp_and_handles_the_ends():
    x = np.concatenate([RNG.uniform(-40.0, 30.0, 100_000), RNG.uniform(-700.0, 700.0, 10_000), [0.0, -0.0]])
    e, ref = exp(x), np.exp(x)
    assert np.max(np.abs(e - ref) / ref) <= 1.2 * np.finfo(float).eps
    assert exp(np.array([0.0]))[0] == 1.0
    out = exp(np.array([-800.0, 800.0, np.inf, -np.inf, np.nan]))
    assert out[0] == 0.0 and out[1] == np.inf and out[2] == np.inf and out[3] == 0.0 and np.isnan(out[4])
