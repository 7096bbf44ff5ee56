"""MIMO RBF-ARX model (Wu et al. 2013, eq. 24-28) and its SNPOM estimator.

Model (eq. 24), model index ``w = w(t-1) = [pitch(t-1), roll(t-1)]``::

    Y(t) = C(w) + sum_{k=1..ny} A_k(w) Y(t-k)
                + sum_{i=0..nu-1} B_i(w) U(t-nk-i) + e(t)

Every entry of ``C``, ``A_k`` (centres ``Z_Y``) and of ``B_i`` (centres
``Z_U``) is an RBF network::

    c0 + sum_{m=1..h} c_m exp(-||w - Z_m||^2_{lambda_m}),
    ||v||^2_lambda = sum_d lambda_d v_d^2       (lambda_{m,d} > 0)

The centres and scalings are shared by all entries of one group (Y group:
C and A; U group: B), the weights ``c0..c_h`` are per entry. Note the sign:
eq. (24) has ``+A_k`` on the right, eq. (16) has ``+A_k`` on the left.

Evaluation (``local``, ``predict``, ``steady_state``) and estimation
(:func:`fit_rbfarx`) need numpy only.

SNPOM
-----
The model is linear in the weights once the centres and scalings are fixed.
The estimator therefore runs Levenberg-Marquardt over the nonlinear
parameters only, with the weights eliminated by linear least squares at every
residual evaluation (variable projection, Golub-Pereyra Jacobian). The
nonlinear parameters are optimised in normalised coordinates: ``w`` mapped to
[-1, 1] over the data range, ``lambda`` as ``log`` of the normalised scaling,
in a box. Several seeded random starts; the lowest final cost wins (ties: the
lowest start index). The procedure gives the same model whatever the BLAS
kernel, thread count or x86-64 CPU (issue 19): see :func:`fit_rbfarx` and
docs/reproducibility.md.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from ._detlin import cho_solve, cholesky, gram, inv_lower, matmul, tmatmul
from ._detlin import exp as det_exp
from ._regress import (LaggedModel, aic, as_list, as_yu, first_sample, history_buffers, lag_rows, lag_rows_multi,
                       solve_steady_input)
from .data import INPUT_NAMES, OUTPUT_NAMES, TS, IdData, IdDataError

__all__ = [
    "LocalArx",
    "RbfArxFit",
    "RbfArxModel",
    "StartResult",
    "fit_rbfarx",
    "rbf_basis",
]

P_OUT = len(OUTPUT_NAMES)
M_IN = len(INPUT_NAMES)
#: the box of the normalised nonlinear parameters: |Z| <= _Z_BOX (w mapped to [-1, 1] over the
#: data), lam in _LAM_BOX. Beyond it a wide Gaussian far away is nearly linear in w and trades
#: off against c0 with huge, cancelling weights (a degenerate direction).
_Z_BOX = 2.0
_LAM_BOX = (0.02, 200.0)


def _ridge_factor(Phi: np.ndarray, ridge: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Column-normalised regressor ``Ps = Phi / s`` and the Cholesky factor of ``Ps'Ps + ridge I``.

    ``ridge`` is added to the diagonal of the normalised Gram matrix (whose
    diagonal is 1): it caps the condition number at about ``1/ridge`` and is
    far below the noise for well-posed problems. Normal equations on a
    (p x p) Gram matrix cost a fraction of an SVD/QR of the (M x p) regressor,
    which matters because SNPOM solves this at every residual evaluation.
    Computed by :mod:`sysid._detlin` (no BLAS), so the bits do not depend on
    the BLAS kernel or thread count.
    """
    s = np.sqrt(np.add.reduce(Phi * Phi, axis=0))
    s[s == 0.0] = 1.0
    Ps = Phi / s
    G = gram(Ps)
    G.flat[::G.shape[0] + 1] += ridge
    return Ps, s, cholesky(G)


def _ridge_lstsq(Phi: np.ndarray, Y: np.ndarray, ridge: float) -> np.ndarray:
    """Least squares by the normal equations of the column-normalised regressor (:func:`_ridge_factor`)."""
    Ps, s, L = _ridge_factor(Phi, ridge)
    return cho_solve(L, tmatmul(Ps, Y)) / s[:, None]


def rbf_basis(w: np.ndarray, Z: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """``[1, exp(-||w - Z_1||^2_lam_1), ..., exp(-||w - Z_h||^2_lam_h)]``.

    Parameters
    ----------
    w : (..., d)
    Z, lam : (h, d)

    Returns
    -------
    (..., 1 + h)
    """
    w = np.asarray(w, dtype=float)
    d2 = ((w[..., None, :] - Z) ** 2 * lam).sum(axis=-1)
    g = np.empty(d2.shape[:-1] + (Z.shape[0] + 1,))
    g[..., 0] = 1.0
    np.exp(-d2, out=g[..., 1:])
    return g


def _design(gY: np.ndarray, gU: np.ndarray, Ylags: np.ndarray, Ulags: np.ndarray
            ) -> np.ndarray:
    """Regressor ``[gY | gY (x) Ylags | gU (x) Ulags]`` (M, (1+h)(1 + 3ny + 4nu)).

    Column layout: C block ``m``; A block ``m*3ny + (k-1)*3 + j``; B block
    ``m*4nu + i*4 + j`` (m = RBF index 0..h, 0 the constant).
    """
    M = gY.shape[0]
    return np.hstack([gY, (gY[:, :, None] * Ylags[:, None, :]).reshape(M, -1),
                      (gU[:, :, None] * Ulags[:, None, :]).reshape(M, -1)])


@dataclass
class LocalArx:
    """The RBF-ARX model frozen at one model index w (eq. 24 signs).

    ``Y(t) = C + sum A[k-1] Y(t-k) + sum B[i] U(t-nk-i)``.
    """

    C: np.ndarray        # (3,)
    A: np.ndarray        # (ny, 3, 3)
    B: np.ndarray        # (nu, 3, 4)
    nk: int
    w: np.ndarray        # (d,)

    def steady_state(self, Ys: np.ndarray, Us_ref: np.ndarray | None = None,
                     atol: float = 1e-9) -> np.ndarray:
        """Us with ``Ys = C + (sum A_k) Ys + (sum B_i) Us`` nearest to Us_ref."""
        Ys = np.asarray(Ys, dtype=float).reshape(P_OUT)
        rhs = (np.eye(P_OUT) - self.A.sum(axis=0)) @ Ys - self.C
        return solve_steady_input(self.B.sum(axis=0), rhs, Us_ref, atol)

    def state_space(self):
        """Incremental state space with integral states (eq. 26-27)."""
        from .statespace import incremental_state_space

        return incremental_state_space(self.A, self.B, self.nk)


@dataclass
class RbfArxModel(LaggedModel):
    """A MIMO RBF-ARX model (eq. 24).

    Attributes
    ----------
    ny, nu, nk, h : int
        Orders and number of RBF centres per group.
    Z_Y, lam_Y : (h, d)
        Centres and scalings of the C and A coefficients.
    Z_U, lam_U : (h, d)
        Centres and scalings of the B coefficients.
    Cw : (1 + h, 3)
        ``C(w) = sum_m g_m(w) Cw[m]`` with ``g = [1, phi_1, .., phi_h]``.
    Aw : (1 + h, ny, 3, 3)
        ``A_k(w) = sum_m g_m(w) Aw[m, k-1]``.
    Bw : (1 + h, nu, 3, 4)
        ``B_i(w) = sum_m g_m(w) Bw[m, i]``, multiplying ``U(t - nk - i)``.
    Sigma : (3, 3)
        Residual covariance ``E'E/N`` on the identification data.
    N : int
        Number of residuals in the fit.
    w_index : tuple of int
        Which outputs at t-1 form w (default (0, 1): pitch, roll).
    """

    ny: int
    nu: int
    nk: int
    h: int
    Z_Y: np.ndarray
    lam_Y: np.ndarray
    Z_U: np.ndarray
    lam_U: np.ndarray
    Cw: np.ndarray
    Aw: np.ndarray
    Bw: np.ndarray
    Sigma: np.ndarray = field(default_factory=lambda: np.full((P_OUT, P_OUT), np.nan))
    N: int = 0
    w_index: tuple[int, ...] = (0, 1)
    Ts: float = TS
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        d = len(self.w_index)
        self.w_index = tuple(int(i) for i in self.w_index)
        self.Z_Y = np.asarray(self.Z_Y, dtype=float).reshape(self.h, d)
        self.lam_Y = np.asarray(self.lam_Y, dtype=float).reshape(self.h, d)
        self.Z_U = np.asarray(self.Z_U, dtype=float).reshape(self.h, d)
        self.lam_U = np.asarray(self.lam_U, dtype=float).reshape(self.h, d)
        self.Cw = np.asarray(self.Cw, dtype=float).reshape(1 + self.h, P_OUT)
        self.Aw = np.asarray(self.Aw, dtype=float).reshape(1 + self.h, self.ny, P_OUT, P_OUT)
        self.Bw = np.asarray(self.Bw, dtype=float).reshape(1 + self.h, self.nu, P_OUT, M_IN)
        self.Sigma = np.asarray(self.Sigma, dtype=float).reshape(P_OUT, P_OUT)
        if np.any(self.lam_Y <= 0) or np.any(self.lam_U <= 0):
            raise ValueError("scaling factors lambda must be positive")

    # --------------------------------------------------------------- structure
    @property
    def dim_w(self) -> int:
        return len(self.w_index)

    # n, t0 (and residuals, save, load): sysid._regress.LaggedModel
    @property
    def n_linear(self) -> int:
        """Linear weights: ``(1 + h)(3 + 9 ny + 12 nu)``."""
        return (1 + self.h) * (P_OUT + P_OUT * P_OUT * self.ny + P_OUT * M_IN * self.nu)

    def n_params(self, formula: Literal["count", "paper"] = "count") -> int:
        """Number of parameters for the AIC.

        ``"count"`` (what this model has): linear weights + centres ``Z_Y,
        Z_U`` (``2 h dim(w)``) + scalings ``lam_Y, lam_U`` (``2 h dim(w)``).
        ``"paper"`` is eq. (28) as printed: ``(1 + h)(3 + 9 ny + 12 nu) +
        2 h dim(w) + ny``.
        """
        if formula == "count":
            return self.n_linear + 4 * self.h * self.dim_w
        if formula == "paper":
            return self.n_linear + 2 * self.h * self.dim_w + self.ny
        raise ValueError(f"formula must be 'count' or 'paper', got {formula!r}")

    def weights(self) -> np.ndarray:
        """Weights in the regressor layout of :func:`_design`, shape (p, 3)."""
        hp = 1 + self.h
        WA = self.Aw.transpose(0, 1, 3, 2).reshape(hp * P_OUT * self.ny, P_OUT)
        WB = self.Bw.transpose(0, 1, 3, 2).reshape(hp * M_IN * self.nu, P_OUT)
        return np.vstack([self.Cw, WA, WB])

    @staticmethod
    def _split_weights(W: np.ndarray, ny: int, nu: int, h: int):
        hp = 1 + h
        Cw = W[:hp]
        nA = hp * P_OUT * ny
        Aw = W[hp:hp + nA].reshape(hp, ny, P_OUT, P_OUT).transpose(0, 1, 3, 2)
        Bw = W[hp + nA:].reshape(hp, nu, M_IN, P_OUT).transpose(0, 1, 3, 2)
        return Cw.copy(), Aw.copy(), Bw.copy()

    # -------------------------------------------------------------- evaluation
    def local(self, w: np.ndarray) -> LocalArx:
        """Local ARX coefficients ``C(w), A_k(w), B_i(w)`` at one model index w."""
        w = np.asarray(w, dtype=float).reshape(self.dim_w)
        gY = rbf_basis(w, self.Z_Y, self.lam_Y)
        gU = rbf_basis(w, self.Z_U, self.lam_U)
        C = gY @ self.Cw
        A = np.tensordot(gY, self.Aw, axes=1)
        B = np.tensordot(gU, self.Bw, axes=1)
        return LocalArx(C, A, B, self.nk, w)

    def predict(self, y: np.ndarray | IdData, u: np.ndarray | None = None) -> np.ndarray:
        """One-step-ahead prediction (N, 3); the first ``t0`` rows are NaN."""
        y, u = as_yu(y, u)
        lag = lag_rows(y, u, self.ny, self.nu, self.nk, self.t0)
        out = np.full(y.shape, np.nan)
        out[self.t0:] = matmul(self._design_from_lag(lag), self.weights())
        return out

    def _design_from_lag(self, lag) -> np.ndarray:
        w = lag.Ylags[:, list(self.w_index)]
        return _design(rbf_basis(w, self.Z_Y, self.lam_Y), rbf_basis(w, self.Z_U, self.lam_U),
                       lag.Ylags, lag.Ulags)

    def simulate(self, u: np.ndarray, y_past: np.ndarray | None = None,
                 u_past: np.ndarray | None = None, e: np.ndarray | None = None) -> np.ndarray:
        """Free-run simulation from t = 0 (past values default to zero).

        ``y_past``/``u_past`` are the ``n`` samples before t = 0, oldest
        first; ``e`` (N, 3) is added as e(t). Returns Y(0..N-1).
        """
        p = self.n
        y, uu = history_buffers(u, p, y_past, u_past)
        wi = list(self.w_index)
        for t in range(p, y.shape[0]):
            loc = self.local(y[t - 1, wi])
            acc = loc.C.copy()
            for k in range(self.ny):
                acc += loc.A[k] @ y[t - 1 - k]
            for i in range(self.nu):
                acc += loc.B[i] @ uu[t - self.nk - i]
            if e is not None:
                acc += e[t - p]
            y[t] = acc
        return y[p:]

    def steady_state(self, Ys: np.ndarray, Us_ref: np.ndarray | None = None,
                     atol: float = 1e-9) -> tuple[np.ndarray, np.ndarray, LocalArx]:
        """Steady state of eq. (25) at ``w_s = Ys[w_index]`` (= [ps, rs]).

        Solves ``Ys = C(w_s) + sum A_k(w_s) Ys + sum B_i(w_s) Us`` for Us, the
        solution nearest to ``Us_ref`` (default 0: minimum norm).

        Returns
        -------
        Us : (4,), Ys : (3,), local : LocalArx at w_s
        """
        Ys = np.asarray(Ys, dtype=float).reshape(P_OUT)
        loc = self.local(Ys[list(self.w_index)])
        return loc.steady_state(Ys, Us_ref, atol), Ys, loc

    # ---------------------------------------------------------------- criteria
    def aic(self, formula: Literal["count", "paper"] = "count") -> float:
        """``N log det(Sigma) + 2 n_params(formula)`` (eq. 28)."""
        return aic(self.Sigma, self.N, self.n_params(formula))

    # ----------------------------------------------------------------- storage
    def to_dict(self) -> dict[str, Any]:
        return {"kind": "RbfArxModel", "ny": self.ny, "nu": self.nu, "nk": self.nk,
                "h": self.h, "w_index": list(self.w_index),
                "Z_Y": self.Z_Y.tolist(), "lam_Y": self.lam_Y.tolist(),
                "Z_U": self.Z_U.tolist(), "lam_U": self.lam_U.tolist(),
                "Cw": self.Cw.tolist(), "Aw": self.Aw.tolist(), "Bw": self.Bw.tolist(),
                "Sigma": self.Sigma.tolist(), "N": int(self.N), "Ts": self.Ts,
                "metadata": self.metadata}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "RbfArxModel":
        if d.get("kind") != "RbfArxModel":
            raise ValueError(f"not an RbfArxModel dictionary (kind={d.get('kind')!r})")
        keys = ("Z_Y", "lam_Y", "Z_U", "lam_U", "Cw", "Aw", "Bw", "Sigma")
        return cls(ny=int(d["ny"]), nu=int(d["nu"]), nk=int(d["nk"]), h=int(d["h"]),
                   w_index=tuple(d["w_index"]), N=int(d["N"]), Ts=float(d.get("Ts", TS)),
                   metadata=dict(d.get("metadata", {})), **{k: d[k] for k in keys})


# ---------------------------------------------------------------------- SNPOM
#: Quantum of the normalised nonlinear parameters (2**-40, about 9.1e-13): every
#: point SNPOM evaluates lies on this grid (see :func:`fit_rbfarx`).
THETA_GRID = 2.0 ** -40
#: Starts whose final costs agree to this relative tolerance count as tied
#: (the same minimum): the lowest start index wins.
TIE_RTOL = 1e-9

_STATUS = {0: "iteration limit reached (not converged)",
           1: "the LM step rounded to the parameter grid is zero",
           2: "relative step below xtol",
           3: "gradient of the free parameters below gtol"}


def _quantise(theta: np.ndarray) -> np.ndarray:
    """Round to the grid :data:`THETA_GRID` (exact: a power-of-two scaling, round half to even)."""
    return np.round(np.asarray(theta, dtype=float) / THETA_GRID) * THETA_GRID


@dataclass
class StartResult:
    """One SNPOM start.

    Attributes
    ----------
    theta0, theta : ndarray
        Normalised nonlinear parameters at start and end
        (``[Z_Y, log lam_Y, Z_U, log lam_U]`` in normalised w units), both on
        the grid :data:`THETA_GRID`.
    cost : float
        Final ``0.5 * sum(r**2)``.
    history : ndarray
        Cost at every residual evaluation (accepted and rejected LM trial
        points), in call order.
    nfev : int
        Residual evaluations (``history.size``).
    status : int
        Why the start stopped (``message`` in words): 1 the LM step rounded
        to the grid is zero, 2 relative step below ``xtol``, 3 gradient below
        ``gtol``, 0 iteration limit (not converged).
    nit : int
        LM iterations (steps tried, accepted or not).
    """

    theta0: np.ndarray
    theta: np.ndarray
    cost: float
    history: np.ndarray
    nfev: int
    status: int
    message: str
    nit: int = 0

    @property
    def converged(self) -> bool:
        return self.status != 0

    @property
    def best_so_far(self) -> np.ndarray:
        """Running minimum of :attr:`history` (the convergence curve)."""
        return np.minimum.accumulate(self.history)


@dataclass
class RbfArxFit:
    """Result of :func:`fit_rbfarx`: the best model and every start."""

    model: RbfArxModel
    starts: list[StartResult]
    best: int
    elapsed: float

    def summary(self) -> str:
        lines = [f"SNPOM: {len(self.starts)} starts, {self.elapsed:.2f} s, best start {self.best}"]
        for i, s in enumerate(self.starts):
            lines.append(f"  start {i}: cost {s.cost:.10g}, {s.nit} iterations, nfev {s.nfev}, "
                         f"status {s.status} ({s.message})")
        return "\n".join(lines)


def best_start(costs: Sequence[float], rtol: float = TIE_RTOL) -> int:
    """Index of the lowest cost; costs within ``rtol`` (relative) of it are tied and the lowest index wins.

    A minimum reached from two starts has the same cost to far better than
    ``rtol`` on every machine, so the choice does not depend on the last bits.
    """
    c = np.asarray(costs, dtype=float)
    lo = float(np.min(c))
    return int(np.flatnonzero(c <= lo + rtol * abs(lo))[0])


class _Problem:
    """Variable-projection residual and Jacobian for SNPOM (normalised coordinates).

    ``theta = [Z_Y, log lam_Y, Z_U, log lam_U]`` with w mapped to [-1, 1] over
    the data. Every product and solve is :mod:`sysid._detlin` and the basis
    uses its ``exp``: for one ``theta`` the residual, cost and Jacobian are the
    same bits whatever the BLAS kernel, thread count or x86-64 CPU.
    """

    def __init__(self, lag, ny, nu, h, w_index, weights, ridge):
        self.ridge = ridge
        self.Yt = lag.Yt
        self.Ylags, self.Ulags = lag.Ylags, lag.Ulags
        self.ny, self.nu = ny, nu
        self.h, self.d = h, len(w_index)
        w = lag.Ylags[:, list(w_index)]
        lo, hi = w.min(axis=0), w.max(axis=0)
        self.center = 0.5 * (lo + hi)
        self.scale = np.where(hi > lo, 0.5 * (hi - lo), 1.0)
        self.wn = (w - self.center) / self.scale
        self.weights = np.ones(P_OUT) if weights is None else np.asarray(weights, float)
        self.Yw = self.Yt * self.weights
        self.baseY = np.hstack([np.ones((self.Yt.shape[0], 1)), self.Ylags])
        self.history: list[float] = []
        self._last: tuple = (None,)
        # the box of theta, on the grid: centres within twice the data range, scalings in [0.02, 200]
        k = h * self.d
        zb, lb = _quantise(np.array([_Z_BOX])), _quantise(np.log(np.array(_LAM_BOX)))
        one = np.ones(k)
        self.lo = np.concatenate([-zb * one, lb[0] * one, -zb * one, lb[0] * one])
        self.hi = np.concatenate([zb * one, lb[1] * one, zb * one, lb[1] * one])

    @property
    def n_theta(self) -> int:
        return 4 * self.h * self.d

    def unpack(self, theta):
        h, d = self.h, self.d
        k = h * d
        Z_Y = theta[:k].reshape(h, d)
        lam_Y = det_exp(theta[k:2 * k]).reshape(h, d)
        Z_U = theta[2 * k:3 * k].reshape(h, d)
        lam_U = det_exp(theta[3 * k:]).reshape(h, d)
        return Z_Y, lam_Y, Z_U, lam_U

    def basis(self, Z, lam):
        d2 = np.add.reduce((self.wn[:, None, :] - Z) ** 2 * lam, axis=-1)
        return np.hstack([np.ones((self.wn.shape[0], 1)), det_exp(-d2)])

    def design(self, theta):
        Z_Y, lam_Y, Z_U, lam_U = self.unpack(theta)
        return _design(self.basis(Z_Y, lam_Y), self.basis(Z_U, lam_U), self.Ylags, self.Ulags)

    def linear(self, theta, Y=None):
        Phi = self.design(theta)
        return Phi, _ridge_lstsq(Phi, self.Yt if Y is None else Y, self.ridge)

    def evaluate(self, theta):
        """Residual ``r`` (weighted outputs) and its cost ``0.5 r'r``; the factorisation is kept
        for :meth:`jacobian` at the same point.

        The output weights scale whole columns of Y, so the weighted problem has
        the same regressor and per-output least-squares weights.
        """
        Z_Y, lam_Y, Z_U, lam_U = self.unpack(theta)
        gY, gU = self.basis(Z_Y, lam_Y), self.basis(Z_U, lam_U)
        Phi = _design(gY, gU, self.Ylags, self.Ulags)
        try:
            Ps, s, L = _ridge_factor(Phi, self.ridge)
            Li = inv_lower(L)
            W = matmul(Li.T, matmul(Li, tmatmul(Ps, self.Yw))) / s[:, None]
            E = self.Yw - matmul(Phi, W)
            ok = bool(np.all(np.isfinite(E)))
        except np.linalg.LinAlgError:
            ok = False
        if ok:
            r = E.ravel()
            self._last = (theta.copy(), gY, gU, Ps, s, Li, W, E)
        else:  # a degenerate regressor: a huge cost that LM steps away from
            r = np.full(self.Yw.size, 1e6)
            self._last = (theta.copy(), None)
        cost = 0.5 * float(np.add.reduce(r * r))
        self.history.append(cost)
        return r, cost

    def jacobian(self, theta):
        """The variable-projection Jacobian ``dr/dtheta`` (Golub and Pereyra) at the point of the
        last :meth:`evaluate` (which must be ``theta``)::

            dr/dtheta_k = -P_perp (dPhi/dtheta_k) W - (Phi^+)' (dPhi/dtheta_k)' r

        with ``Phi^+ = S^-1 G^-1 Ps'`` the ridge solution of :func:`_ridge_factor`.
        ``dPhi/dtheta_k`` is nonzero only in the columns of the basis function
        ``m`` the parameter belongs to: there it is ``dg_m/dtheta_k`` times the
        lagged signals that ``g_m`` multiplies.
        """
        last = self._last
        if last[0] is None or not np.array_equal(last[0], theta):
            raise ValueError("jacobian() needs evaluate() at the same theta first")
        if last[1] is None:
            return np.zeros((self.Yw.size, self.n_theta))
        _, gY, gU, Ps, s, Li, W, E = last
        M = E.shape[0]
        Z_Y, lam_Y, Z_U, lam_U = self.unpack(theta)
        h, d, ny, nu = self.h, self.d, self.ny, self.nu
        hp = 1 + h
        nA = hp * P_OUT * ny
        nth = self.n_theta
        X = np.empty((M, nth, P_OUT))              # (dPhi/dtheta_k) W
        T = np.zeros((Ps.shape[1], nth, P_OUT))    # (dPhi/dtheta_k)' E
        for group, (Z, lam, g) in enumerate(((Z_Y, lam_Y, gY), (Z_U, lam_U, gU))):
            for m in range(1, hp):
                if group == 0:
                    cols = np.r_[m, hp + m * P_OUT * ny + np.arange(P_OUT * ny)]
                    base = self.baseY
                else:
                    cols = hp + nA + m * M_IN * nu + np.arange(M_IN * nu)
                    base = self.Ulags
                q = matmul(base, W[cols])
                diff = self.wn - Z[m - 1]
                gm = g[:, m]
                dZ = 2.0 * lam[m - 1] * diff * gm[:, None]          # dg_m/dZ_{m,.}
                dl = -(lam[m - 1] * diff * diff) * gm[:, None]     # dg_m/dlog(lam_{m,.})
                for j in range(d):
                    for k, dg in ((group * 2 * h * d + (m - 1) * d + j, dZ[:, j]),
                                  (group * 2 * h * d + h * d + (m - 1) * d + j, dl[:, j])):
                        X[:, k] = dg[:, None] * q
                        T[cols, k] = tmatmul(base, dg[:, None] * E)
        X2 = X.reshape(M, nth * P_OUT)
        T2 = T.reshape(-1, nth * P_OUT) / s[:, None]
        C = matmul(Li.T, matmul(Li, tmatmul(Ps, X2) - T2))
        PX = X2 - matmul(Ps, C)
        return -PX.reshape(M, nth, P_OUT).transpose(0, 2, 1).reshape(M * P_OUT, nth)

    def residual(self, theta):
        return self.evaluate(np.asarray(theta, dtype=float))[0]

    def to_physical(self, theta):
        """Centres and scalings in the units of w."""
        Z_Y, lam_Y, Z_U, lam_U = self.unpack(theta)
        s2 = self.scale ** 2
        return (Z_Y * self.scale + self.center, lam_Y / s2,
                Z_U * self.scale + self.center, lam_U / s2)

    def random_start(self, rng: np.random.Generator) -> np.ndarray:
        """Centres at random data points, normalised scalings log-uniform in [0.5, 5]."""
        h, d = self.h, self.d
        idx = rng.integers(0, self.wn.shape[0], size=2 * h)
        Z_Y, Z_U = self.wn[idx[:h]], self.wn[idx[h:]]
        ll = rng.uniform(math.log(0.5), math.log(5.0), size=(2, h, d))
        return np.concatenate([Z_Y.ravel(), ll[0].ravel(), Z_U.ravel(), ll[1].ravel()])


def _levenberg_marquardt(prob: _Problem, theta0: np.ndarray, xtol: float, gtol: float,
                         max_iter: int) -> StartResult:
    """Levenberg-Marquardt in the box ``prob.lo <= theta <= prob.hi``, every point on the grid.

    Damping as Madsen, Nielsen and Tingleff (2004), algorithm 3.16:
    ``(J'J + mu I) step = -J'r`` over the free parameters, ``mu`` from the
    gain ratio. A parameter on a bound whose gradient pushes outwards is held
    there (active set); a trial point is the current point plus the step,
    clipped to the box and rounded to :data:`THETA_GRID`; it is accepted when
    it lowers the cost. Stops (status in :class:`StartResult`) when the
    rounded step is zero, when ``max|step| <= xtol (max|theta| + xtol)``, when
    the free gradient ``max|J'r| <= gtol * cost``, or after ``max_iter``
    iterations (status 0).
    """
    prob.history = []
    th0 = _quantise(np.clip(theta0, prob.lo, prob.hi))
    theta = th0
    r, cost = prob.evaluate(theta)
    J = prob.jacobian(theta)
    A, g = gram(J), tmatmul(J, r[:, None])[:, 0]
    mu = 1e-3 * max(float(np.max(np.diag(A))), 1e-300)
    nu = 2.0
    status, nit = 0, 0
    for nit in range(1, max_iter + 1):
        held = ((theta <= prob.lo) & (g > 0.0)) | ((theta >= prob.hi) & (g < 0.0))
        free = ~held
        if not free.any() or float(np.max(np.abs(g[free]))) <= gtol * cost:
            status = 3
            break
        Af = A[np.ix_(free, free)]
        try:
            Li = inv_lower(cholesky(Af + mu * np.eye(Af.shape[0])))
        except np.linalg.LinAlgError:
            mu, nu = mu * nu, nu * 2.0
            continue
        step = np.zeros_like(theta)
        step[free] = -matmul(Li.T, matmul(Li, g[free][:, None]))[:, 0]
        trial = _quantise(np.clip(theta + step, prob.lo, prob.hi))
        dth = trial - theta
        if not dth.any():
            status = 1
            break
        small = float(np.max(np.abs(dth))) <= xtol * (float(np.max(np.abs(theta))) + xtol)
        r_new, cost_new = prob.evaluate(trial)
        if cost_new < cost:
            # gain ratio: actual over predicted decrease of the Gauss-Newton model
            predicted = -float(np.add.reduce(g * dth)) - 0.5 * float(np.add.reduce(dth * matmul(A, dth[:, None])[:, 0]))
            rho = (cost - cost_new) / predicted if predicted > 0.0 else 0.0
            theta, r, cost = trial, r_new, cost_new
            J = prob.jacobian(theta)
            A, g = gram(J), tmatmul(J, r[:, None])[:, 0]
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3) if rho > 0.0 else 1.0
            nu = 2.0
        else:
            mu, nu = mu * nu, nu * 2.0
        if small:
            status = 2
            break
    return StartResult(th0, theta, cost, np.array(prob.history), len(prob.history), status, _STATUS[status], nit)


# long: 50 of its lines are the docstring (the determinism contract of issue 19); the body is 30
def fit_rbfarx(data: IdData | Sequence[IdData], ny: int = 3, nu: int = 1, nk: int = 2,
               h: int = 1, *, n_starts: int = 3, seed: int = 0,
               w_index: tuple[int, ...] = (0, 1), output_weights: np.ndarray | None = None,
               max_iter: int = 2000, xtol: float = 1e-10, gtol: float = 1e-14,
               theta0: Sequence[np.ndarray] | None = None, ridge: float = 1e-10) -> RbfArxFit:
    """Estimate a MIMO RBF-ARX model by SNPOM.

    Variable projection: Levenberg-Marquardt over the nonlinear parameters
    (centres and log-scalings in normalised coordinates), the linear weights
    by ridge least squares at every evaluation, the Jacobian by Kaufman's
    approximation. The procedure is deterministic and its result does not
    depend on the BLAS library (issue 19):

    * every product and solve is :mod:`sysid._detlin` (numpy's own loops, no
      BLAS), so on one machine the bits are the same whatever the BLAS kernel
      or thread count;
    * every point evaluated is rounded to the grid :data:`THETA_GRID`
      (2**-40): a perturbation of the last bits of a step (another CPU's
      ``exp``) is absorbed by the rounding instead of growing along the path;
    * each start runs to convergence (a relative step of ``xtol`` = 1e-10, or
      a step below the grid), not to an iteration cap;
    * several seeded starts; the lowest final cost wins, costs within
      :data:`TIE_RTOL` are the same minimum and the lowest start index wins
      (:func:`best_start`).

    Parameters
    ----------
    data : IdData or sequence of IdData
    ny, nu, nk, h : int
        Orders (paper: 3, 1, 2, 1).
    n_starts : int
        Random starts (seeded by ``seed``).
    w_index : tuple of int
        Outputs at t-1 that form w (pitch, roll).
    output_weights : (3,), optional
        Per-output weights of the residual (default 1: all in degrees).
    max_iter : int
        LM iterations per start at most (a start that reaches it has status 0).
    xtol, gtol : float
        Convergence: relative step, and gradient relative to the cost.
    theta0 : sequence of arrays, optional
        Explicit normalised starts (replace the random ones).
    ridge : float
        Relative Tikhonov term of the linear least squares (see
        :func:`_ridge_factor`).

    Returns
    -------
    RbfArxFit
        ``.model`` with weights fitted by unweighted least squares at the
        best centres (identical to the LM optimum when ``output_weights`` is
        None), ``Sigma`` and ``N`` of the identification data.
    """
    if min(ny, nu, nk, h) < 1:
        raise ValueError(f"need ny, nu, nk, h >= 1, got {ny}, {nu}, {nk}, {h}")
    datas = as_list(data)
    n_lin_out = (1 + h) * (1 + P_OUT * ny + M_IN * nu)
    for d in datas:
        d.validate(ny, nu, nk, n_min=first_sample(ny, nu, nk) + n_lin_out + 1)

    t_start = time.perf_counter()
    lag = lag_rows_multi(datas, ny, nu, nk)
    if lag.Yt.shape[0] <= n_lin_out + 4 * h * len(w_index):
        raise IdDataError([f"{lag.Yt.shape[0]} rows for {n_lin_out} weights per output"])
    prob = _Problem(lag, ny, nu, h, w_index, output_weights, ridge)
    rng = np.random.default_rng(seed)
    starts0 = ([np.asarray(t, dtype=float) for t in theta0] if theta0 is not None
               else [prob.random_start(rng) for _ in range(n_starts)])
    results = [_levenberg_marquardt(prob, th0, xtol, gtol, max_iter) for th0 in starts0]
    best = best_start([r.cost for r in results])
    theta = results[best].theta
    Phi, W = prob.linear(theta)
    E = lag.Yt - matmul(Phi, W)
    Z_Y, lam_Y, Z_U, lam_U = prob.to_physical(theta)
    Cw, Aw, Bw = RbfArxModel._split_weights(W, ny, nu, h)
    model = RbfArxModel(ny, nu, nk, h, Z_Y, lam_Y, Z_U, lam_U, Cw, Aw, Bw,
                        Sigma=gram(E) / E.shape[0], N=E.shape[0], w_index=tuple(w_index),
                        Ts=datas[0].Ts,
                        metadata={"estimator": "SNPOM", "seed": seed, "n_starts": len(starts0),
                                  "data": [d.metadata for d in datas]})
    return RbfArxFit(model, results, best, time.perf_counter() - t_start)
