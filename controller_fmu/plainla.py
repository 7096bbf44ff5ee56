"""Small dense linear algebra in plain Python floats, in a fixed order of operations.

The runtime cores of PhysicalLQR, LQG and GainScheduledARX use these in place of
numpy's ``@`` and ``lstsq`` so that their C twins (``native/common/mat.c``, the
line-by-line mirror of this module) give the same bits: numpy's matrix products go
through BLAS kernels (blocked sums, FMA), which plain C cannot reproduce. Sizes are
small (at most a few tens); matrices are lists of rows (or numpy arrays, read by
``float()`` element by element). No numpy here.
"""
from __future__ import annotations

import math
from typing import Sequence

Matrix = Sequence[Sequence[float]]


def matvec(A: Matrix, x: Sequence[float]) -> list[float]:
    """``A x``; each entry summed left to right from 0.0 (as ``qf_matvec``)."""
    out = []
    for row in A:
        s = 0.0
        for a, b in zip(row, x):
            s += a * b
        out.append(s)
    return out


def rows(A) -> list[list[float]]:
    """A matrix (numpy array or nested sequence) as a list of lists of Python floats."""
    return [[float(v) for v in row] for row in A]


class RankError(ValueError):
    """The matrix of a least-squares problem is rank deficient."""


def _householder(R: list[list[float]], c: list[float] | None) -> tuple[list[list[float]], list[float]]:
    """In-place Householder QR of ``R`` (rows >= cols), reflecting ``c`` along (as ``householder``)."""
    rows_, cols = len(R), len(R[0])
    V: list[list[float]] = []
    vvs: list[float] = []
    diag = []
    for k in range(cols):
        s = 0.0
        for i in range(k, rows_):
            s += R[i][k] * R[i][k]
        nrm = math.sqrt(s)
        if nrm == 0.0:
            raise RankError("least squares: rank deficient matrix (a zero column)")
        alpha = -nrm if R[k][k] > 0.0 else nrm
        v = [0.0] * rows_
        for i in range(k, rows_):
            v[i] = R[i][k]
        v[k] = v[k] - alpha
        vv = 0.0
        for i in range(k, rows_):
            vv += v[i] * v[i]
        for j in range(k + 1, cols):
            d = 0.0
            for i in range(k, rows_):
                d += v[i] * R[i][j]
            f = 2.0 * d / vv
            for i in range(k, rows_):
                R[i][j] = R[i][j] - f * v[i]
        if c is not None:
            d = 0.0
            for i in range(k, rows_):
                d += v[i] * c[i]
            f = 2.0 * d / vv
            for i in range(k, rows_):
                c[i] = c[i] - f * v[i]
        R[k][k] = alpha
        diag.append(alpha)
        V.append(v)
        vvs.append(vv)
    dmax = max(abs(d) for d in diag)
    if any(abs(d) <= 1e-12 * dmax for d in diag):
        raise RankError("least squares: rank deficient matrix")
    return V, vvs


def lstsq(A: Matrix, b: Sequence[float]) -> list[float]:
    """Least-squares (rows >= cols) or minimum-norm (rows < cols) solution of ``A x = b``.

    Householder QR (of ``A``, or of ``A'`` for the minimum-norm case); the same
    solution as ``numpy.linalg.lstsq`` for a full-rank ``A`` up to rounding, in the
    order of ``qf_lstsq``. Raises :class:`RankError` for a rank-deficient ``A``.
    """
    m, n = len(A), len(A[0])
    if m >= n:
        R = [[float(v) for v in row] for row in A]
        c = [float(v) for v in b]
        _householder(R, c)
        x = [0.0] * n
        for k in range(n - 1, -1, -1):
            s = c[k]
            for j in range(k + 1, n):
                s = s - R[k][j] * x[j]
            x[k] = s / R[k][k]
        return x
    R = [[float(A[j][i]) for j in range(m)] for i in range(n)]
    V, vvs = _householder(R, None)
    x = [0.0] * n
    for k in range(m):
        s = float(b[k])
        for j in range(k):
            s = s - R[j][k] * x[j]
        x[k] = s / R[k][k]
    for k in range(m - 1, -1, -1):
        v = V[k]
        d = 0.0
        for i in range(k, n):
            d += v[i] * x[i]
        f = 2.0 * d / vvs[k]
        for i in range(k, n):
            x[i] = x[i] - f * v[i]
    return x
