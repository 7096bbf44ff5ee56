"""Lagged regressors and model plumbing shared by the ARX and RBF-ARX models (numpy only)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from ._detlin import logdet_spd
from .data import INPUT_NAMES, OUTPUT_NAMES, IdData


class SteadyStateError(ValueError):
    """The model has no steady input for the requested steady output."""


_NY = len(OUTPUT_NAMES)
_NU = len(INPUT_NAMES)
_M = TypeVar("_M", bound="LaggedModel")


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


def as_yu(y: np.ndarray | IdData, u: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """``(y, u)`` arrays from an IdData or from the two arrays."""
    if isinstance(y, IdData):
        return y.y, y.u
    if u is None:
        raise TypeError("give an IdData or both y and u")
    return np.asarray(y, dtype=float), np.asarray(u, dtype=float)


def history_buffers(u: np.ndarray, n: int, y_past: np.ndarray | None,
                    u_past: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Output and input buffers ``(n + N, 3)``, ``(n + N, 4)`` of a free-run simulation.

    Rows ``0..n-1`` hold the past (``y_past``, ``u_past``, oldest first; default
    zeros), the input rows ``n..`` hold ``u`` (N, 4); the output rows are to be filled.
    """
    u = np.asarray(u, dtype=float)
    N = u.shape[0]
    y = np.zeros((n + N, _NY))
    uu = np.zeros((n + N, _NU))
    if y_past is not None:
        y[:n] = np.asarray(y_past, dtype=float).reshape(n, _NY)
    if u_past is not None:
        uu[:n] = np.asarray(u_past, dtype=float).reshape(n, _NU)
    uu[n:] = u
    return y, uu


def aic(Sigma: np.ndarray, N: int, n_params: int) -> float:
    """``N log det(Sigma) + 2 n_params``; ``-inf`` when Sigma is not positive definite.

    The log-determinant is :func:`sysid._detlin.logdet_spd` (no LAPACK): the
    same bits whatever the BLAS kernel.
    """
    logdet = logdet_spd(Sigma)
    if logdet == float("-inf"):
        return logdet
    return float(N * logdet + 2 * n_params)


class LaggedModel:
    """What the ARX and RBF-ARX model classes share (orders ``ny, nu, nk``,
    ``predict``, ``to_dict`` / ``from_dict`` are theirs)."""

    ny: int
    nu: int
    nk: int

    @property
    def n(self) -> int:
        """State dimension per output, ``max(ny, nu + nk - 1)`` (eq. 19)."""
        return max(self.ny, self.nu + self.nk - 1)

    @property
    def t0(self) -> int:
        """First sample with a complete regressor."""
        return first_sample(self.ny, self.nu, self.nk)

    def predict(self, y: np.ndarray | IdData, u: np.ndarray | None = None) -> np.ndarray:
        raise NotImplementedError

    def residuals(self, y: np.ndarray | IdData, u: np.ndarray | None = None) -> np.ndarray:
        """One-step-ahead residuals ``Y - Yhat`` (N, 3), NaN in the first ``t0`` rows."""
        y, u = as_yu(y, u)
        return y - self.predict(y, u)

    def to_dict(self) -> dict[str, Any]:
        raise NotImplementedError

    def save(self, path: str | Path) -> Path:
        """Write JSON (floats written with full precision by ``repr``)."""
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=1))
        return path

    @classmethod
    def load(cls: type[_M], path: str | Path) -> _M:
        return cls.from_dict(json.loads(Path(path).read_text()))  # type: ignore[attr-defined]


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
    ref = np.zeros(Bsum.shape[1]) if Us_ref is None else np.asarray(Us_ref, dtype=float)
    d, *_ = np.linalg.lstsq(Bsum, rhs - Bsum @ ref, rcond=None)
    Us = ref + d
    err = Bsum @ Us - rhs
    if np.max(np.abs(err)) > atol * max(1.0, float(np.max(np.abs(rhs)))):
        raise SteadyStateError(
            f"steady state unreachable: sum of B has rank {np.linalg.matrix_rank(Bsum)}, "
            f"equation residual {err}")
    return Us
