"""LQR design: the one home of the Riccati solutions of every controller.

Continuous LQR (:func:`lqr`, the physical-model LQR and the 6-DOF LQR in
continuous time), discrete LQR (:func:`dlqr`: the 6-DOF LQR, the LQG
regulators with a cross term, the gain-scheduled ARX and RBF-ARX LQR of Wu et
al. 2013, eq. 21-23) and the warm-started DARE of the RBF-ARX global LQR
(:class:`DareSolver`, run every sample inside the RBFARXLQR FMU).

Discrete LQR (eq. 21-23)
------------------------
``P = Q + A'PA - (A'PB + N) (R + B'PB)^-1 (B'PA + N')`` (eq. 22 in
Joseph-free form, ``N = 0`` in the paper), ``K = (R + B'PB)^-1 (B'PA + N')``
and ``dU = -K X`` (eq. 23; the paper's ``R^-1 B' A'^-1 (P - Q)`` is the same
matrix when A is invertible).

numpy and scipy only (the gains run inside the controller FMUs; scipy is imported when a
Riccati equation is solved from scratch).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["DareSolver", "LQRDesignError", "as2d", "dare_residual", "dlqr", "lq_args", "lqr"]


class LQRDesignError(ValueError):
    """Inconsistent dimensions or weights, or a Riccati equation without a stabilising solution."""


def as2d(a: Any, name: str) -> np.ndarray:
    """``a`` as a float matrix (a scalar or vector becomes one row)."""
    arr = np.atleast_2d(np.asarray(a, dtype=float))
    if arr.ndim != 2:
        raise LQRDesignError(f"{name} must be a matrix, got shape {arr.shape}")
    return arr


def lq_args(A, B, Q, R, N) -> tuple[np.ndarray, ...]:
    """``A, B, Q, R, N`` of an LQ problem as matrices (``N`` default zero)."""
    A, B, Q, R = (as2d(v, k) for v, k in ((A, "A"), (B, "B"), (Q, "Q"), (R, "R")))
    N = np.zeros((A.shape[0], B.shape[1])) if N is None else as2d(N, "N")
    return A, B, Q, R, N


def lqr(A, B, Q, R, N=None) -> tuple[np.ndarray, np.ndarray]:
    """Continuous LQR: ``K = R^-1 (B' S + N')``, ``S`` from the CARE.  Returns ``(K, S)``.

    The same numbers as python-control's ``lqr`` (scipy path) for ``N = 0``.
    """
    import scipy.linalg  # design time: the runtime controllers need numpy only

    A, B, Q, R, N = lq_args(A, B, Q, R, N)
    try:
        S = scipy.linalg.solve_continuous_are(A, B, Q, R, s=N)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise LQRDesignError(f"continuous LQR Riccati equation failed: {exc}") from exc
    K = np.linalg.solve(R, B.T @ S + N.T)
    return K, S


def dlqr(A, B, Q, R, N=None, P0: np.ndarray | None = None, max_newton: int = 4, tol: float = 1e-10
         ) -> tuple[np.ndarray, np.ndarray]:
    """Infinite-horizon discrete LQR, ``u = -K x``.  Returns ``(K, P)``.

    Parameters
    ----------
    A, B, Q, R : array_like
        System and weights (eq. 21).
    N : array_like, optional
        Cross weight ``2 x' N u`` of the cost (LQG with ``QXU`` off-diagonal).
    P0 : ndarray, optional
        Warm start (e.g. the previous sample's P; ``N`` must be None). When
        given, Newton-Kleinman (Hewer) iterations start from the gain of P0
        on the new (A, B); each solves a Stein equation by doubling. If the
        start gain does not stabilise, or ``max_newton`` iterations do not
        reach ``tol`` (relative change of P), or the DARE residual exceeds
        ``1e3 tol``, the result comes from ``scipy.linalg.solve_discrete_are``.

    Returns
    -------
    K : (m, n) ndarray
    P : (n, n) ndarray
        Stabilising solution of eq. (22).
    """
    import scipy.linalg

    A, B, Q, R = (as2d(v, k) for v, k in ((A, "A"), (B, "B"), (Q, "Q"), (R, "R")))
    if N is not None:
        N = as2d(N, "N")
    elif P0 is not None:
        out = _newton_from(A, B, Q, R, P0, max_newton, tol)
        if out is not None:
            return out
    try:
        P = scipy.linalg.solve_discrete_are(A, B, Q, R, s=N)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise LQRDesignError(f"discrete LQR Riccati equation failed: {exc}") from exc
    P = 0.5 * (P + P.T)
    if N is None:
        return _gain(A, B, R, P), P
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A + N.T), P


def dare_residual(A, B, Q, R, P) -> float:
    """Relative residual ``||Q + A'PA - A'PB(R+B'PB)^-1 B'PA - P|| / max(1, ||P||)``."""
    BtPA = B.T @ P @ A
    res = Q + A.T @ P @ A - BtPA.T @ np.linalg.solve(R + B.T @ P @ B, BtPA) - P
    return float(np.linalg.norm(res) / max(1.0, np.linalg.norm(P)))


def _gain(A, B, R, P):
    # K = (R + B'PB)^-1 B'PA
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def _stein_doubling(Acl: np.ndarray, M: np.ndarray, max_doublings: int = 40,
                    tol: float = 1e-15) -> np.ndarray | None:
    """Solve ``X = Acl' X Acl + M`` by doubling (Smith): ``X = sum Acl'^k M Acl^k``.

    Each step squares Acl and doubles the number of summed terms, so
    ``log2(log(tol)/log(rho))`` steps suffice; returns None if it has not
    converged (spectral radius too close to 1).
    """
    X = M.copy()
    Ak = Acl.copy()
    for _ in range(max_doublings):
        X = X + Ak.T @ X @ Ak
        Ak = Ak @ Ak
        if np.abs(Ak).max() < tol:
            return 0.5 * (X + X.T)
    return None


def _newton_from(A, B, Q, R, P0, max_newton, tol):
    K = _gain(A, B, R, P0)
    P_prev = P0
    for _ in range(max_newton):
        Acl = A - B @ K
        # P = Acl' P Acl + Q + K'RK   (Lyapunov/Stein step of Newton-Kleinman)
        P = _stein_doubling(Acl, Q + K.T @ R @ K)
        if P is None or not np.all(np.isfinite(P)):
            return None
        K = _gain(A, B, R, P)
        if np.linalg.norm(P - P_prev) <= tol * max(1.0, np.linalg.norm(P)):
            if dare_residual(A, B, Q, R, P) <= 1e3 * tol:
                return K, P
            return None
        P_prev = P
    return None


@dataclass
class DareSolver:
    """Repeated DARE solutions for slowly varying (A, B), warm-started.

    ``solver.solve(A, B)`` returns ``(K, P)`` like :func:`dlqr` with the
    previous P as warm start; counts how often it fell back to
    ``solve_discrete_are``.

    Measured on this 2-core machine (12 states, 4 inputs): warm path about
    0.3 ms per sample; ``solve_discrete_are`` about 1 ms with single-threaded
    BLAS but about 9 ms when a multi-threaded BLAS competes with other
    processes (set ``OPENBLAS_NUM_THREADS=1`` in the controller process).
    """

    Q: np.ndarray
    R: np.ndarray
    max_newton: int = 4
    tol: float = 1e-10
    P: np.ndarray | None = None
    n_calls: int = 0
    n_fallback: int = 0

    def solve(self, A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.n_calls += 1
        out = None
        if self.P is not None:
            out = _newton_from(A, B, self.Q, self.R, self.P, self.max_newton, self.tol)
        if out is None:
            self.n_fallback += 1
            out = dlqr(A, B, self.Q, self.R)
        self.P = out[1]
        return out

    def reset(self) -> None:
        self.P = None
