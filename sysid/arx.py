"""MIMO ARX with offset (Wu et al. 2013, eq. 16), least squares and AIC orders.

Model (eq. 16), Y = [pitch, roll, yaw] (3), U = [Vf, Vr, Vl, Vb] (4)::

    Y(t) + A1 Y(t-1) + ... + A_ny Y(t-ny)
        = Y0 + B1 U(t-nk) + ... + B_nu U(t-nk-nu+1) + e(t)

Estimation is ordinary least squares on all three outputs at once, by a
Householder QR in numpy's own loops (:func:`sysid._detlin.lstsq_qr`, no
BLAS: the same bits whatever the BLAS kernel or thread count; a
rank-deficient regressor falls back to ``numpy.linalg.lstsq``). ``Sigma`` is
the maximum-likelihood residual covariance ``E'E / N``;
``AIC = N log det(Sigma) + 2 n_params`` with ``n_params = 3 + 9 ny + 12 nu``
(Y0, A_k, B_k entries).

Runtime parts (prediction, steady state, state space) use numpy only.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._detlin import gram, logdet_spd, lstsq_qr, matmul
from ._regress import (LaggedModel, SteadyStateError, aic, as_list, as_yu, first_sample, history_buffers, lag_rows,
                       lag_rows_multi, solve_steady_input)
from .data import INPUT_NAMES, OUTPUT_NAMES, TS, IdData, IdDataError, min_samples

__all__ = [
    "ArxModel",
    "OrderSearchResult",
    "SteadyStateError",
    "fit_arx",
    "order_search",
]

NY_OUT = len(OUTPUT_NAMES)
NU_IN = len(INPUT_NAMES)


@dataclass
class ArxModel(LaggedModel):
    """An identified MIMO ARX model (eq. 16).

    Attributes
    ----------
    ny, nu, nk : int
        Orders: output lags, number of input lags, input delay.
    A : ndarray, shape (ny, 3, 3)
        ``A[k-1]`` is A_k (left-hand side of eq. 16, so ``Y(t) = -sum A_k Y(t-k) + ...``).
    B : ndarray, shape (nu, 3, 4)
        ``B[i]`` multiplies ``U(t - nk - i)``.
    Y0 : ndarray, shape (3,)
        Offset.
    Sigma : ndarray, shape (3, 3)
        Residual covariance ``E'E / N`` of the fit.
    N : int
        Number of residuals used in the fit.
    Ts : float
        Sample period [s].
    metadata : dict
        Free description (region, data set, ...).
    """

    ny: int
    nu: int
    nk: int
    A: np.ndarray
    B: np.ndarray
    Y0: np.ndarray
    Sigma: np.ndarray
    N: int
    Ts: float = TS
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.A = np.asarray(self.A, dtype=float).reshape(self.ny, NY_OUT, NY_OUT)
        self.B = np.asarray(self.B, dtype=float).reshape(self.nu, NY_OUT, NU_IN)
        self.Y0 = np.asarray(self.Y0, dtype=float).reshape(NY_OUT)
        self.Sigma = np.asarray(self.Sigma, dtype=float).reshape(NY_OUT, NY_OUT)

    # --------------------------------------------------------------- structure
    # n, t0 (and residuals, save, load): sysid._regress.LaggedModel
    @property
    def n_params(self) -> int:
        """Estimated parameters: ``3 + 9 ny + 12 nu``."""
        return NY_OUT * (1 + NY_OUT * self.ny + NU_IN * self.nu)

    def theta(self) -> np.ndarray:
        """Least-squares parameter matrix (1 + 3ny + 4nu, 3): rows [Y0, -A_k', B_i']."""
        rows = [self.Y0[None, :]]
        rows += [-self.A[k].T for k in range(self.ny)]
        rows += [self.B[i].T for i in range(self.nu)]
        return np.vstack(rows)

    # -------------------------------------------------------------- prediction
    def predict(self, y: np.ndarray | IdData, u: np.ndarray | None = None) -> np.ndarray:
        """One-step-ahead prediction of Y(t) from measured past outputs and inputs.

        Returns an (N, 3) array; the first ``t0`` rows (no regressor) are NaN.
        """
        y, u = as_yu(y, u)
        lag = lag_rows(y, u, self.ny, self.nu, self.nk, self.t0)
        out = np.full(y.shape, np.nan)
        X = np.hstack([np.ones((lag.Yt.shape[0], 1)), lag.Ylags, lag.Ulags])
        out[self.t0:] = matmul(X, self.theta())
        return out

    def simulate(self, u: np.ndarray, y_past: np.ndarray | None = None,
                 u_past: np.ndarray | None = None, e: np.ndarray | None = None) -> np.ndarray:
        """Free-run simulation of eq. (16) driven by ``u`` (N, 4), from t = 0.

        Parameters
        ----------
        u : (N, 4) inputs U(0..N-1).
        y_past, u_past : (n, 3), (n, 4), optional
            Values at t = -n .. -1 (oldest first), ``n = max(ny, nu + nk - 1)``;
            default zeros (the system at rest with zero offset history).
        e : (N, 3), optional
            Noise added as e(t).

        Returns
        -------
        ndarray (N, 3)
            Y(0..N-1).
        """
        p = self.n
        y, uu = history_buffers(u, p, y_past, u_past)
        for t in range(p, y.shape[0]):
            acc = self.Y0.copy()
            for k in range(1, self.ny + 1):
                acc -= self.A[k - 1] @ y[t - k]
            for i in range(self.nu):
                acc += self.B[i] @ uu[t - self.nk - i]
            if e is not None:
                acc += e[t - p]
            y[t] = acc
        return y[p:]

    # ------------------------------------------------------------ steady state
    def steady_state(self, Ys: np.ndarray, Us_ref: np.ndarray | None = None,
                     atol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
        """Steady input Us for a desired steady output Ys.

        Solves ``(I + sum A_k) Ys = Y0 + (sum B_i) Us`` for Us. Three equations
        and four inputs: the solution nearest to ``Us_ref`` (default 0, i.e.
        the minimum-norm Us) is returned.

        Returns
        -------
        Us : ndarray (4,)
        Ys : ndarray (3,)
            The requested Ys, as float array.
        """
        Ys = np.asarray(Ys, dtype=float).reshape(NY_OUT)
        rhs = (np.eye(NY_OUT) + self.A.sum(axis=0)) @ Ys - self.Y0
        Us = solve_steady_input(self.B.sum(axis=0), rhs, Us_ref, atol)
        return Us, Ys

    def state_space(self):
        """Incremental state space with integral states (eq. 19-20), see
        :func:`sysid.statespace.incremental_state_space`."""
        from .statespace import incremental_state_space

        return incremental_state_space(-self.A, self.B, self.nk)

    # ---------------------------------------------------------------- criteria
    def aic(self) -> float:
        """``N log det(Sigma) + 2 n_params``."""
        return aic(self.Sigma, self.N, self.n_params)

    # ----------------------------------------------------------------- storage
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (lists of floats)."""
        return {"kind": "ArxModel", "ny": self.ny, "nu": self.nu, "nk": self.nk,
                "A": self.A.tolist(), "B": self.B.tolist(), "Y0": self.Y0.tolist(),
                "Sigma": self.Sigma.tolist(), "N": int(self.N), "Ts": self.Ts,
                "metadata": self.metadata}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "ArxModel":
        if d.get("kind", "ArxModel") != "ArxModel":
            raise ValueError(f"not an ArxModel dictionary (kind={d.get('kind')!r})")
        return cls(ny=int(d["ny"]), nu=int(d["nu"]), nk=int(d["nk"]), A=d["A"], B=d["B"],
                   Y0=d["Y0"], Sigma=d["Sigma"], N=int(d["N"]), Ts=float(d.get("Ts", TS)),
                   metadata=dict(d.get("metadata", {})))


def fit_arx(data: IdData | Sequence[IdData], ny: int = 3, nu: int = 1, nk: int = 2,
            t0: int | None = None, validate: bool = True) -> ArxModel:
    """Least-squares estimate of eq. (16).

    Parameters
    ----------
    data : IdData or sequence of IdData
        One or several experiments (each lagged separately, rows stacked).
    ny, nu, nk : int
        Orders (paper: 3, 1, 2). ``nk >= 1``.
    t0 : int, optional
        First sample used as a target in every record. Default
        ``max(ny, nk + nu - 1)``; the order search passes a common ``t0`` so
        that all candidate orders are scored on the same samples.
    validate : bool
        Check the data first (raises :class:`sysid.data.IdDataError`).

    Returns
    -------
    ArxModel
    """
    if ny < 1 or nu < 1 or nk < 1:
        raise ValueError(f"need ny, nu, nk >= 1, got ny={ny}, nu={nu}, nk={nk}")
    datas = as_list(data)
    if validate:
        for d in datas:
            start = first_sample(ny, nu, nk) if t0 is None else t0
            d.validate(ny, nu, nk, n_min=max(min_samples(ny, nu, nk),
                                              start + 2 + NY_OUT * ny + NU_IN * nu))
    lag = lag_rows_multi(datas, ny, nu, nk, t0)
    M = lag.Yt.shape[0]
    X = np.hstack([np.ones((M, 1)), lag.Ylags, lag.Ulags])
    if M <= X.shape[1]:
        raise IdDataError([f"{M} regression rows for {X.shape[1]} unknowns per output"])
    try:
        theta = lstsq_qr(X, lag.Yt)
    except np.linalg.LinAlgError:  # rank deficient: the minimum-norm solution (BLAS-dependent bits)
        theta, *_ = np.linalg.lstsq(X, lag.Yt, rcond=None)
    E = lag.Yt - matmul(X, theta)
    Sigma = gram(E) / M
    Y0 = theta[0]
    A = np.stack([-theta[1 + 3 * k:1 + 3 * (k + 1)].T for k in range(ny)])
    off = 1 + 3 * ny
    B = np.stack([theta[off + 4 * i:off + 4 * (i + 1)].T for i in range(nu)])
    meta = {"data": [d.metadata for d in datas]}
    return ArxModel(ny, nu, nk, A, B, Y0, Sigma, M, datas[0].Ts, meta)


@dataclass
class OrderSearchResult:
    """Table of an AIC order search.

    Attributes
    ----------
    table : structured ndarray
        Fields ``ny, nu, nk, n, n_params, N, logdet, aic``, one row per order,
        in grid order.
    models : list of ArxModel
        The fitted models, same order as ``table``.
    """

    table: np.ndarray
    models: list[ArxModel]

    @property
    def best(self) -> ArxModel:
        """Model with the smallest AIC."""
        return self.models[int(np.argmin(self.table["aic"]))]

    def sorted(self) -> np.ndarray:
        """Table rows sorted by AIC (ascending)."""
        return np.sort(self.table, order="aic")

    def format(self, sort: bool = True) -> str:
        """The table as aligned text."""
        rows = self.sorted() if sort else self.table
        head = f"{'ny':>3} {'nu':>3} {'nk':>3} {'n':>3} {'params':>6} {'N':>6} " \
               f"{'log det S':>12} {'AIC':>12}"
        lines = [head, "-" * len(head)]
        for r in rows:
            lines.append(f"{r['ny']:>3d} {r['nu']:>3d} {r['nk']:>3d} {r['n']:>3d} "
                         f"{r['n_params']:>6d} {r['N']:>6d} {r['logdet']:>12.4f} "
                         f"{r['aic']:>12.2f}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.format()


ORDER_DTYPE = np.dtype([("ny", "i4"), ("nu", "i4"), ("nk", "i4"), ("n", "i4"),
                        ("n_params", "i4"), ("N", "i4"), ("logdet", "f8"), ("aic", "f8")])


def order_search(data: IdData | Sequence[IdData], ny_range: Iterable[int] = range(1, 5),
                 nu_range: Iterable[int] = range(1, 4), nk_range: Iterable[int] = range(1, 4),
                 common_start: bool = True) -> OrderSearchResult:
    """Fit every (ny, nu, nk) of the grid and score it by AIC.

    Parameters
    ----------
    common_start : bool
        Score every order on the same target samples ``t >= max t0 of the
        grid`` (a fair AIC comparison needs equal N). With False each order
        uses all its samples.
    """
    grid = [(a, b, c) for a in ny_range for b in nu_range for c in nk_range]
    t0 = max(first_sample(*g) for g in grid) if common_start else None
    rows, models = [], []
    for ny, nu, nk in grid:
        m = fit_arx(data, ny, nu, nk, t0=t0)
        rows.append((ny, nu, nk, m.n, m.n_params, m.N, logdet_spd(m.Sigma), m.aic()))
        models.append(m)
    return OrderSearchResult(np.array(rows, dtype=ORDER_DTYPE), models)
