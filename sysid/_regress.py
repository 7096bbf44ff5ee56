"""Lagged regressors shared by the ARX and RBF-ARX estimators (numpy only)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .data import IdData


@dataclass(frozen=True)
class Lagged:
    """Regression rows for samples ``t = t0 .. N-1`` of one or more experiments.

    Attributes
    ----------
    Yt : (M, 3)   outputs Y(t)
    Ylags : (M, 3 ny)  ``[Y(t-1), ..., Y(t-ny)]``
    Ulags : (M, 4 nu)  ``[U(t-nk), ..., U(t-nk-nu+1)]``
    """

    Yt: np.ndarray
    Ylags: np.ndarray
    Ulags: np.ndarray


def first_sample(ny: int, nu: int, nk: int) -> int:
    """First sample index whose regressor exists: ``max(ny, nk + nu - 1)``."""
    return max(ny, nk + nu - 1)


def as_list(data: IdData | Sequence[IdData]) -> list[IdData]:
    return [data] if isinstance(data, IdData) else list(data)


def lag_rows(y: np.ndarray, u: np.ndarray, ny: int, nu: int, nk: int,
             t0: int | None = None) -> Lagged:
    """Regression rows of one record (``t0`` defaults to :func:`first_sample`)."""
    if ny < 0 or nu < 0 or nk < 0:
        raise ValueError(f"orders must be non-negative, got ny={ny}, nu={nu}, nk={nk}")
    if t0 is None:
        t0 = first_sample(ny, nu, nk)
    if t0 < first_sample(ny, nu, nk):
        raise ValueError(f"t0={t0} is before the first usable sample {first_sample(ny, nu, nk)}")
    N = y.shape[0]
    Yt = y[t0:N]
    Ylags = np.hstack([y[t0 - k:N - k] for k in range(1, ny + 1)]) if ny else np.empty((N - t0, 0))
    Ulags = (np.hstack([u[t0 - nk - i:N - nk - i] for i in range(nu)]) if nu
             else np.empty((N - t0, 0)))
    return Lagged(Yt, Ylags, Ulags)


def lag_rows_multi(data: IdData | Sequence[IdData], ny: int, nu: int, nk: int,
                   t0: int | None = None) -> Lagged:
    """Stack :func:`lag_rows` of several experiments (each lagged on its own)."""
    parts = [lag_rows(d.y, d.u, ny, nu, nk, t0) for d in as_list(data)]
    return Lagged(np.vstack([p.Yt for p in parts]), np.vstack([p.Ylags for p in parts]),
                  np.vstack([p.Ulags for p in parts]))


def solve_steady_input(Bsum: np.ndarray, rhs: np.ndarray, Us_ref: np.ndarray | None,
                       atol: float) -> np.ndarray:
    """Us with ``Bsum @ Us = rhs`` nearest to ``Us_ref`` (minimum-norm deviation).

    Three equations, four inputs: among all solutions take the one closest to
    ``Us_ref`` (default zero: the minimum-norm steady input). Raises
    :class:`SteadyStateError` when no exact solution exists.
    """
    from .arx import SteadyStateError

    ref = np.zeros(Bsum.shape[1]) if Us_ref is None else np.asarray(Us_ref, dtype=float)
    d, *_ = np.linalg.lstsq(Bsum, rhs - Bsum @ ref, rcond=None)
    Us = ref + d
    err = Bsum @ Us - rhs
    if np.max(np.abs(err)) > atol * max(1.0, float(np.max(np.abs(rhs)))):
        raise SteadyStateError(
            f"steady state unreachable: sum of B has rank {np.linalg.matrix_rank(Bsum)}, "
            f"equation residual {err}")
    return Us
