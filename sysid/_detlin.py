"""Linear algebra whose result does not depend on the BLAS library, its kernel or its thread count.

``A @ B``, ``np.dot``, ``np.linalg.solve``/``lstsq``/``slogdet`` go through
OpenBLAS and LAPACK, and OpenBLAS picks its kernels by CPU (or by
``OPENBLAS_CORETYPE``) and splits the work by thread count: the order of the
additions, and fused multiply-adds, change the last bits of the result. In
the identification those bits are enough to send the nonlinear optimisation
of SNPOM to another local minimum (issue 19). The functions here use only
numpy's own loops - elementwise products, ``np.add.reduce`` and the
``np.einsum`` C loops (``optimize=False``: no BLAS) - whose order of
operations is fixed by the numpy build, so the same inputs give the same bits
whatever BLAS kernel or thread count is in use.

:func:`exp` is the exponential by range reduction and a polynomial in
elementwise numpy operations: numpy's own ``np.exp`` has CPU-specific
SIMD code (AVX-512), so its last bit may differ between two x86-64 machines;
this one does not.

They are for the small dense problems of :mod:`sysid` (tens of columns):
a Cholesky factorisation and its solves, a Householder least squares, a
matrix product, a Gram matrix and a log-determinant. numpy only: these run
inside the controller FMUs too.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["cho_solve", "cholesky", "exp", "gram", "inv_lower", "logdet_spd", "lstsq_qr", "matmul", "tmatmul"]


def matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` of 2-D arrays without BLAS."""
    return np.einsum("ij,jk->ik", A, B)


def tmatmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A.T @ B`` of 2-D arrays without BLAS."""
    return np.einsum("mi,mk->ik", A, B)


def gram(A: np.ndarray) -> np.ndarray:
    """``A.T @ A`` without BLAS (exactly symmetric)."""
    G = np.einsum("mi,mj->ij", A, A)
    return np.triu(G) + np.triu(G, 1).T


def cholesky(G: np.ndarray) -> np.ndarray:
    """Lower-triangular ``L`` with ``L L' = G`` (G symmetric positive definite).

    Raises
    ------
    numpy.linalg.LinAlgError
        When a pivot is not positive (G not positive definite to working precision).
    """
    G = np.asarray(G, dtype=float)
    n = G.shape[0]
    L = np.zeros_like(G)
    for j in range(n):
        d = G[j, j] - np.add.reduce(L[j, :j] * L[j, :j])
        if not d > 0.0:
            raise np.linalg.LinAlgError(f"matrix not positive definite (pivot {j} is {d!r})")
        L[j, j] = math.sqrt(d)
        if j + 1 < n:
            L[j + 1:, j] = (G[j + 1:, j] - np.add.reduce(L[j + 1:, :j] * L[j, :j], axis=1)) / L[j, j]
    return L


def cho_solve(L: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``X`` with ``L L' X = B`` for the factor of :func:`cholesky`; B (n,) or (n, k)."""
    B = np.asarray(B, dtype=float)
    vec = B.ndim == 1
    Y = B.reshape(B.shape[0], -1).copy()
    n = L.shape[0]
    for i in range(n):  # L Y = B
        if i:
            Y[i] -= np.add.reduce(L[i, :i, None] * Y[:i], axis=0)
        Y[i] /= L[i, i]
    for i in range(n - 1, -1, -1):  # L' X = Y
        if i + 1 < n:
            Y[i] -= np.add.reduce(L[i + 1:, i, None] * Y[i + 1:], axis=0)
        Y[i] /= L[i, i]
    return Y[:, 0] if vec else Y


def inv_lower(L: np.ndarray) -> np.ndarray:
    """Inverse of a lower-triangular matrix (forward substitution on the identity).

    With it every later solve with the same factor is a product:
    ``G^-1 B = Li' (Li B)`` for ``G = L L'``, ``Li = inv_lower(L)``.
    """
    n = L.shape[0]
    Li = np.zeros_like(L)
    for i in range(n):
        row = -np.add.reduce(L[i, :i, None] * Li[:i], axis=0) if i else np.zeros(n)
        row[i] += 1.0
        Li[i] = row / L[i, i]
    return Li


_LN2_HI = 6.93147180369123816490e-01  # ln 2 in two parts (fdlibm): k * _LN2_HI is exact for |k| < 2**11
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e+00
#: 1/j! for j = 13 .. 0 (Horner order): the Taylor polynomial of exp on |r| <= ln2/2, truncation < 1e-17
_EXP_COEF = tuple(1.0 / math.factorial(j) for j in range(13, -1, -1))


def exp(x: np.ndarray) -> np.ndarray:
    """``exp(x)`` to about one ulp, the same bits on every machine (elementwise IEEE operations only).

    ``x = k ln2 + r`` with ``|r| <= ln2/2`` (Cody-Waite), ``exp(r)`` by its
    Taylor polynomial in Horner form (separate multiplications and additions:
    numpy never fuses them), then ``ldexp(exp(r), k)``. Underflows to 0 below
    -745, overflows to inf above 709.78.
    """
    x = np.asarray(x, dtype=float)
    xc = np.clip(np.where(np.isnan(x), 0.0, x), -746.0, 710.0)
    k = np.rint(xc * _INV_LN2)
    r = (xc - k * _LN2_HI) - k * _LN2_LO
    p = np.full_like(r, _EXP_COEF[0])
    for c in _EXP_COEF[1:]:
        p = p * r + c
    with np.errstate(over="ignore", under="ignore"):
        out = np.ldexp(p, k.astype(np.int64))
    return np.where(np.isnan(x), x, out)


def logdet_spd(S: np.ndarray) -> float:
    """``log det S`` of a symmetric positive definite matrix; ``-inf`` if it is not."""
    try:
        L = cholesky(S)
    except np.linalg.LinAlgError:
        return float("-inf")
    return float(2.0 * np.add.reduce(np.log(np.diag(L))))


def lstsq_qr(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Least-squares solution of ``X theta = Y`` by Householder QR (X of full column rank).

    Same solution as ``np.linalg.lstsq`` to the rounding of a backward-stable
    method (about ``cond(X) * eps`` relative), without BLAS.

    Raises
    ------
    numpy.linalg.LinAlgError
        When a column is (numerically) dependent on the ones before it.
    """
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    vec = Y.ndim == 1
    m, n = X.shape
    if m < n:
        raise np.linalg.LinAlgError(f"{m} rows for {n} unknowns")
    A = np.hstack([X, Y.reshape(m, -1)])  # [X | Y], reflected together
    scale = np.sqrt(np.add.reduce(X * X, axis=0))
    for j in range(n):
        x = A[j:, j]
        nx = math.sqrt(float(np.add.reduce(x * x)))
        if not nx > 1e-13 * max(scale[j], np.finfo(float).tiny):
            raise np.linalg.LinAlgError(f"column {j} is numerically dependent on the columns before it")
        alpha = -nx if x[0] >= 0.0 else nx
        v = x.copy()
        v[0] -= alpha
        vv = 2.0 * nx * (nx + abs(float(x[0])))  # v'v
        # reflect the remaining columns and the right-hand sides: A -= v (2 v'A / v'v)
        A[j:, j + 1:] -= v[:, None] * ((2.0 / vv) * np.add.reduce(v[:, None] * A[j:, j + 1:], axis=0))
        A[j, j] = alpha
    T = A[:n, n:].copy()
    for i in range(n - 1, -1, -1):  # R theta = Q'Y
        if i + 1 < n:
            T[i] -= np.add.reduce(A[i, i + 1:n, None] * T[i + 1:], axis=0)
        T[i] /= A[i, i]
    return T[:, 0] if vec else T
