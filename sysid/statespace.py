"""Incremental ARX -> state space with integral states, and discrete LQR.

numpy/scipy only (this module runs inside the controller FMUs).

State space (Wu et al. 2013, eq. 19-20 for ARX, eq. 26-27 for RBF-ARX)
----------------------------------------------------------------------
Write the local incremental model in predictor form (deviations
``dY = Y - Ys``, ``dU = U - Us``)::

    dY(t) = sum_{k=1..n} F_k dY(t-k) + sum_{k=1..n} G_k dU(t-k)

with ``n = max(ny, nu + nk - 1)``, ``F_k = -A_k`` of eq. (16) (``+A_k`` of
eq. 24) for ``k <= ny`` and 0 beyond, and ``G_k = B_{k-nk+1}`` for
``nk <= k <= nk + nu - 1`` and 0 otherwise. The observer canonical form keeps
one 3-vector ``x_k`` per lag::

    x_1(t)   = dY(t)
    x_k(t+1) = F_k x_1(t) + x_{k+1}(t) + G_k dU(t)     (k < n)
    x_n(t+1) = F_n x_1(t)              + G_n dU(t)

so that ``x_k(t) = sum_{i>=0} F_{k+i} dY(t-1-i) + G_{k+i} dU(t-1-i)``, which
is eq. (19)'s ``x^l_{k,t}`` row by row. The integral state of output l is

    s^l(t+1) = s^l(t) + x^l_1(t),   i.e.  s^l(t) = sum_{i=0}^{t-1} x^l_{1,i}

which matches the paper's input matrix (``beta_ij = [b_ij,1 .. b_ij,n, 0]'``:
no direct input into the integral row). The paper writes the sum up to ``i =
t``; with that choice the integral row would also carry ``G_1 dU(t)``, and
beta's last entry would not be zero. We follow beta.

States are ordered per output as in the paper,
``X = [x^1_1..x^1_n, s^1, x^2_1..x^2_n, s^2, x^3_1..x^3_n, s^3]``, so A is
``3(n+1) x 3(n+1)``, B is ``3(n+1) x 4``, and C picks ``x^l_1``.

Discrete LQR (eq. 21-23)
------------------------
``P = Q + A'PA - A'PB (R + B'PB)^-1 B'PA`` (eq. 22 in Joseph-free form),
``K = (R + B'PB)^-1 B'PA`` and ``dU = -K X`` (eq. 23; the paper's
``R^-1 B' A'^-1 (P - Q)`` is the same matrix when A is invertible).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

__all__ = [
    "DareSolver",
    "StateSpace",
    "dare_residual",
    "dlqr",
    "incremental_state_space",
    "observer_state",
]


@dataclass
class StateSpace:
    """``X(t+1) = A X(t) + B dU(t)``, ``dY(t) = C X(t)``.

    Attributes
    ----------
    A : (3(n+1), 3(n+1)), B : (3(n+1), 4), C : (3, 3(n+1))
    n : int
        Lag states per output (``max(ny, nu + nk - 1)``).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    n: int

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def index_x1(self, l: int) -> int:
        """State index of ``x^l_1`` (output l = 0, 1, 2)."""
        return l * (self.n + 1)

    def index_integral(self, l: int) -> int:
        """State index of the integral state of output l."""
        return l * (self.n + 1) + self.n

    def simulate(self, dU: np.ndarray, x0: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Simulate from ``x0`` (default zero).

        Returns
        -------
        dY : (N, 3) outputs ``C X(t)`` for t = 0..N-1
        X : (N + 1, n_states) states X(0..N)
        """
        dU = np.asarray(dU, dtype=float)
        N = dU.shape[0]
        X = np.zeros((N + 1, self.n_states))
        if x0 is not None:
            X[0] = x0
        for t in range(N):
            X[t + 1] = self.A @ X[t] + self.B @ dU[t]
        return X[:-1] @ self.C.T, X


def incremental_state_space(A_pred: np.ndarray, B: np.ndarray, nk: int) -> StateSpace:
    """State space with integral states of an incremental MIMO ARX model.

    Parameters
    ----------
    A_pred : (ny, p, p)
        Predictor-form AR matrices ``F_k`` in ``dY(t) = sum F_k dY(t-k) + ...``.
        For eq. (16) pass ``-A``; for the RBF-ARX local model (eq. 24) pass
        ``A(w)`` itself.
    B : (nu, p, m)
        ``B[i]`` multiplies ``dU(t - nk - i)``.
    nk : int
        Input delay, ``>= 1``.

    Returns
    -------
    StateSpace
    """
    A_pred = np.asarray(A_pred, dtype=float)
    B = np.asarray(B, dtype=float)
    if nk < 1:
        raise ValueError(f"nk must be >= 1 (strictly proper model), got {nk}")
    ny, p, _ = A_pred.shape
    nu, _, m = B.shape
    n = max(ny, nu + nk - 1)
    F = np.zeros((n, p, p))
    F[:ny] = A_pred
    G = np.zeros((n, p, m))
    G[nk - 1:nk - 1 + nu] = B
    nb = n + 1                      # block size per output
    N = p * nb
    Ass = np.zeros((N, N))
    Bss = np.zeros((N, m))
    Css = np.zeros((p, N))
    rows = np.arange(p) * nb        # x^l_1 indices
    for k in range(n):
        # x^l_{k+1}(t+1) = sum_j F_{k+1}[l, j] x^j_1(t) + x^l_{k+2}(t) + G_{k+1}[l] dU(t)
        Ass[np.ix_(rows + k, rows)] = F[k]
        Bss[rows + k] = G[k]
        if k + 1 < n:
            Ass[rows + k, rows + k + 1] = 1.0
    Ass[rows + n, rows] = 1.0       # s^l(t+1) = s^l(t) + x^l_1(t)
    Ass[rows + n, rows + n] = 1.0
    Css[np.arange(p), rows] = 1.0
    return StateSpace(Ass, Bss, Css, n)


def observer_state(A_pred: np.ndarray, B: np.ndarray, nk: int, dY: np.ndarray,
                   dU_past: np.ndarray, integral: np.ndarray) -> np.ndarray:
    """State X(t) of :func:`incremental_state_space` rebuilt from measured data.

    ``x_1(t) = dY(t)`` and, for k >= 2,
    ``x_k(t) = sum_{i=0}^{n-k} F_{k+i} dY(t-1-i) + G_{k+i} dU(t-1-i)``
    (eq. 19), so a controller needs no observer: only the last n outputs and
    n - 1 inputs.

    Parameters
    ----------
    A_pred, B, nk
        As for :func:`incremental_state_space`.
    dY : (n, 3)
        ``dY(t), dY(t-1), ..., dY(t-n+1)`` (newest first).
    dU_past : (n - 1, 4)
        ``dU(t-1), ..., dU(t-n+1)`` (newest first).
    integral : (3,)
        The integral states ``s^l(t) = sum_{i<t} dY_l(i)``.

    Returns
    -------
    X : (3 (n + 1),)
    """
    A_pred = np.asarray(A_pred, dtype=float)
    B = np.asarray(B, dtype=float)
    ny, p, _ = A_pred.shape
    nu, _, m = B.shape
    n = max(ny, nu + nk - 1)
    F = np.zeros((n, p, p))
    F[:ny] = A_pred
    G = np.zeros((n, p, m))
    G[nk - 1:nk - 1 + nu] = B
    dY = np.asarray(dY, dtype=float).reshape(n, p)
    dU_past = np.asarray(dU_past, dtype=float).reshape(n - 1, m)
    X = np.zeros(p * (n + 1))
    rows = np.arange(p) * (n + 1)
    X[rows] = dY[0]
    for k in range(2, n + 1):
        acc = np.zeros(p)
        for i in range(n - k + 1):
            acc += F[k - 1 + i] @ dY[1 + i] + G[k - 1 + i] @ dU_past[i]
        X[rows + k - 1] = acc
    X[rows + n] = integral
    return X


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


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
         P0: np.ndarray | None = None, max_newton: int = 4, tol: float = 1e-10
         ) -> tuple[np.ndarray, np.ndarray]:
    """Infinite-horizon discrete LQR, ``dU = -K X``.

    Parameters
    ----------
    A, B, Q, R : ndarray
        System and weights of eq. (21).
    P0 : ndarray, optional
        Warm start (e.g. the previous sample's P). When given, Newton-Kleinman
        (Hewer) iterations start from the gain of P0 on the new (A, B); each
        solves a Stein equation by doubling. If the start gain does not
        stabilise, or ``max_newton`` iterations do not reach ``tol``
        (relative change of P), or the DARE residual exceeds ``1e3 tol``, the
        result comes from ``scipy.linalg.solve_discrete_are``.

    Returns
    -------
    K : (m, n) ndarray
    P : (n, n) ndarray
        Stabilising solution of eq. (22).
    """
    if P0 is not None:
        out = _newton_from(A, B, Q, R, P0, max_newton, tol)
        if out is not None:
            return out
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    P = 0.5 * (P + P.T)
    return _gain(A, B, R, P), P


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
