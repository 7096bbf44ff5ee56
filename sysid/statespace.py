"""Incremental ARX -> state space with integral states.

numpy only (this module runs inside the controller FMUs).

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

The discrete LQR on this model (eq. 21-23) is :func:`controller_fmu.lqr.dlqr`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "StateSpace",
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
