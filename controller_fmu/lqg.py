"""Discrete-time LQG servo controller with MATLAB ``lqg(sys, QXU, QWV, QI, dof)`` semantics.

Runtime code (:class:`LQGController`, :class:`LQGDesign`) depends only on numpy;
design functions use scipy (``solve_continuous_are``, ``solve_discrete_are``,
``expm``).

What is implemented (MATLAB ``lqg``/``lqi``/``kalman``/``lqgtrack``, discrete time)
----------------------------------------------------------------------------------
Plant (deviations from an operating point ``u_op``, ``y_op``)::

    x[n+1] = Ad x[n] + Bd u[n] + w[n],     y[n] = C x[n] + D u[n] + v[n]
    E [w; v][w; v]' = QWV = blkdiag(Qn, Rn)          (process noise enters every state)

Cost (``lqi``, forward-Euler integrator ``xi[n+1] = xi[n] + Ts (r[n] - Cr y[n])``)::

    J = sum [x; u]' QXU [x; u] + xi' QI xi

giving ``u[n] = -Kx xhat[n] - Ki xi[n]``.  ``Cr`` selects the ``nr`` tracked outputs from
the ``ny`` measured ones.  (MATLAB requires ``nr == ny``; this is the generalisation
needed when more outputs are measured than inputs exist, e.g. the quadrotor measures
12 states but can track only 4.  With ``Cr = I`` it is MATLAB's case exactly.)

Kalman estimator (``kalman``): ``P`` from the filter DARE, predictor gain
``L = Ad P C' (C P C' + Rn)^-1`` and innovation gain ``M = P C' (C P C' + Rn)^-1``.
``estimator="delayed"`` (MATLAB's default) uses ``xhat[n|n-1]``;
``estimator="current"`` (MATLAB's ``'current'`` option) uses ``xhat[n|n]``.

Degrees of freedom (``lqgtrack``):

* ``dof=2``: inputs ``r`` and ``y`` separately.  The estimator sees only ``u`` and ``y``.
  Where ``r`` enters is the design's ``reference``:

  - ``reference="integrator"`` (default; what MATLAB ``lqg(..., '2dof')`` builds): ``r``
    enters only through the integrator, ``u = -Kx xhat - Ki xi``.  A moving reference is
    then followed only as fast as the integral loop allows.
  - ``reference="state"``: the regulator acts on the estimated state *error*,
    ``u = -Kx (xhat - x_ref) - Ki xi`` with ``x_ref = C^+ r_full`` (least squares; the
    desired state when ``C = I``), plus the same integral action on ``r - Cr y``.  This is
    the state-reference servo of Islam et al.'s eq. (16)-(18) (``x = x_d - x_a``,
    ``u = -K x + u_ss``) with a Kalman estimate in place of the measured state.  The
    estimator is the same as for ``"integrator"``: it still sees only ``u`` and ``y``.
* ``dof=1``: the single input is ``e = r_full - y`` with ``r_full = Cr' r`` (reference
  zero for the untracked outputs).  The estimator is fed ``-e`` in place of ``y``, so it
  estimates the state *error*, and a reference step acts on the control through the
  estimator gain at once (the 1-DOF "kick").
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from controller_fmu.lqr import LQRDesignError, dlqr, lqr
from controller_fmu.lqr import as2d as _as2d

Estimator = Literal["delayed", "current"]
Reference = Literal["integrator", "state"]
REFERENCES = ("integrator", "state")


#: The design errors of :mod:`controller_fmu.lqr` (one class: LQR and LQG designs raise it).
LQGDesignError = LQRDesignError


# --------------------------------------------------------------------------- design time
def c2d_zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation ``Ad = e^{A Ts}``, ``Bd = int_0^Ts e^{A s} ds B``."""
    from scipy.linalg import expm

    A, B = _as2d(A, "A"), _as2d(B, "B")
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * Ts)
    return E[:n, :n], E[:n, n:]


def lqe(A, C, Qn, Rn) -> tuple[np.ndarray, np.ndarray]:
    """Continuous Kalman-Bucy gain ``L = P C' Rn^-1`` (process noise on every state)."""
    K, P = lqr(_as2d(A, "A").T, _as2d(C, "C").T, Qn, Rn)
    return K.T, P


def dlqe(Ad, C, Qn, Rn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete Kalman filter gains (MATLAB ``kalman`` on a discrete model, ``G = I``).

    Returns
    -------
    L : ndarray (nx, ny)
        Predictor gain, ``xhat[n+1|n] = Ad xhat[n|n-1] + Bd u + L (y - C xhat[n|n-1] - D u)``.
    M : ndarray (nx, ny)
        Innovation gain, ``xhat[n|n] = xhat[n|n-1] + M (y - C xhat[n|n-1] - D u)``.
    P : ndarray (nx, nx)
        Steady prediction-error covariance ``P = Ad P Ad' - L (C P C' + Rn) L' + Qn``.
    """
    from scipy.linalg import solve_discrete_are

    Ad, C, Qn, Rn = (_as2d(v, k) for v, k in ((Ad, "Ad"), (C, "C"), (Qn, "Qn"), (Rn, "Rn")))
    try:
        P = solve_discrete_are(Ad.T, C.T, Qn, Rn)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise LQGDesignError(f"Kalman filter Riccati equation failed: {exc}") from exc
    M = np.linalg.solve(C @ P @ C.T + Rn, C @ P).T  # M = P C' (C P C' + Rn)^-1
    return Ad @ M, M, P


@dataclass
class LQGDesign:
    """Gains and model of a discrete LQG servo controller (JSON-able via :meth:`to_dict`).

    Attributes
    ----------
    Ts : float
        Sample time [s].
    Ad, Bd, C, D : ndarray
        Discrete model used by the estimator (deviation coordinates).
    Kx : ndarray (nu, nx)
        State-feedback gain.
    Ki : ndarray (nu, nr)
        Integrator gain.
    L, M : ndarray (nx, ny)
        Kalman predictor and innovation gains (:func:`dlqe`).
    Cr : ndarray (nr, ny)
        Selection of the tracked outputs from the measured ones.
    dof : int
        1 or 2 (see module docstring).
    estimator : str
        ``"delayed"`` or ``"current"``.
    reference : str
        Where the reference enters a 2-DOF controller: ``"integrator"`` (MATLAB) or
        ``"state"`` (see module docstring).  A 1-DOF controller needs ``"integrator"``
        (its estimator already works on the error, so there is no separate path).
    u_op, y_op : ndarray
        Operating point: the controller outputs ``u_op + du`` and works on ``y - y_op``.
    """

    Ts: float
    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Kx: np.ndarray
    Ki: np.ndarray
    L: np.ndarray
    M: np.ndarray
    Cr: np.ndarray
    dof: int = 2
    estimator: str = "delayed"
    u_op: np.ndarray | None = None
    y_op: np.ndarray | None = None
    reference: str = "integrator"

    _ARRAYS = ("Ad", "Bd", "C", "D", "Kx", "Ki", "L", "M", "Cr", "u_op", "y_op")

    def __post_init__(self) -> None:
        for k in self._ARRAYS[:9]:
            setattr(self, k, _as2d(getattr(self, k), k))
        nx, nu = self.Bd.shape
        ny = self.C.shape[0]
        self.u_op = np.zeros(nu) if self.u_op is None else np.asarray(self.u_op, float).reshape(nu)
        self.y_op = np.zeros(ny) if self.y_op is None else np.asarray(self.y_op, float).reshape(ny)
        if self.dof not in (1, 2):
            raise LQGDesignError(f"dof must be 1 or 2, got {self.dof!r}")
        if self.estimator not in ("delayed", "current"):
            raise LQGDesignError(f"estimator must be 'delayed' or 'current', got {self.estimator!r}")
        if self.reference not in REFERENCES:
            raise LQGDesignError(f"reference must be one of {REFERENCES}, got {self.reference!r}")
        if self.reference == "state" and self.dof != 2:
            raise LQGDesignError("reference='state' is a 2-DOF structure (dof=1 feeds the error to the "
                                 "estimator); use reference='integrator' with dof=1")
        if self.estimator == "current" and np.any(self.D != 0.0):
            raise LQGDesignError("estimator='current' needs D = 0 (no algebraic loop)")
        if self.Ts <= 0.0:
            raise LQGDesignError(f"Ts must be positive, got {self.Ts}")

    @property
    def nx(self) -> int:
        return self.Ad.shape[0]

    @property
    def nu(self) -> int:
        return self.Bd.shape[1]

    @property
    def ny(self) -> int:
        return self.C.shape[0]

    @property
    def nr(self) -> int:
        return self.Cr.shape[0]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict (arrays as nested lists)."""
        d: dict[str, Any] = {"Ts": float(self.Ts), "dof": int(self.dof), "estimator": self.estimator,
                             "reference": self.reference}
        for k in self._ARRAYS:
            d[k] = np.asarray(getattr(self, k)).tolist()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "LQGDesign":
        kw = {k: np.asarray(d[k], dtype=float) for k in cls._ARRAYS}
        return cls(Ts=float(d["Ts"]), dof=int(d["dof"]), estimator=str(d["estimator"]),
                   reference=str(d.get("reference", "integrator")), **kw)

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_json(cls, text: str) -> "LQGDesign":
        return cls.from_dict(json.loads(text))


def design_lqg(A, B, C, D, QXU, QWV, QI, Ts: float, *, dof: int = 2,
               tracked: list[int] | None = None, estimator: Estimator = "delayed",
               continuous: bool = True, continuous_weights: bool = False,
               u_op=None, y_op=None, reference: Reference = "integrator") -> LQGDesign:
    """Design a discrete LQG servo controller like MATLAB ``lqg(sysd, QXU, QWV, QI, dof)``.

    Parameters
    ----------
    A, B, C, D : array_like
        Plant model.  If ``continuous`` it is discretised with a zero-order hold at ``Ts``
        first (``sysd = c2d(sys, Ts)``); the weights are then used with MATLAB's
        discrete-time meaning (sums over samples, discrete covariances).
    QXU : array_like (nx+nu, nx+nu)
        ``[[Q, N], [N', R]]`` weight on ``[x; u]``.
    QWV : array_like (nx+ny, nx+ny)
        Covariance of ``[w; v]``; the cross block must be zero.
    QI : array_like (nr, nr)
        Weight on the integrator states.
    Ts : float
        Sample time [s].
    dof : {1, 2}
    tracked : list of int, optional
        Indices of the tracked outputs (default: all, MATLAB's case).
    estimator : {"delayed", "current"}
    continuous_weights : bool
        If True, read ``QXU``, ``QI`` and ``QWV`` as *continuous-time* weights and
        intensities (a continuous ``lqg`` design such as a Simulink model uses) and
        convert them to their sampled equivalents to first order in ``Ts``:
        ``QXU_d = QXU Ts``, ``QI_d = QI Ts``, ``Qn_d = Qn Ts``, ``Rn_d = Rn / Ts``.
        (The common factor on ``QXU``/``QI`` does not change the LQR gains; the noise
        conversion changes the Kalman bandwidth by the factor ``Ts^2`` in ``Qn/Rn``.)
        Default False: MATLAB's discrete semantics, weights used as given.
    u_op, y_op : array_like, optional
        Operating point of the (linearised) plant.
    reference : {"integrator", "state"}
        Where ``r`` enters the 2-DOF controller (module docstring); the gains do not
        depend on it.  ``"integrator"`` is MATLAB's ``lqg``.
    """
    A, B, C = _as2d(A, "A"), _as2d(B, "B"), _as2d(C, "C")
    nx, nu = B.shape
    ny = C.shape[0]
    D = np.zeros((ny, nu)) if D is None else _as2d(D, "D")
    QXU, QWV, QI = _as2d(QXU, "QXU"), _as2d(QWV, "QWV"), _as2d(QI, "QI")
    idx = list(range(ny)) if tracked is None else [int(i) for i in tracked]
    _check_design_inputs(A, C, D, QXU, QWV, QI, nx, nu, idx)

    Ad, Bd = c2d_zoh(A, B, Ts) if continuous else (A, B)
    if continuous_weights:
        QXU, QI = QXU * Ts, QI * Ts
        QWV = QWV.copy()
        QWV[:nx, :nx] *= Ts
        QWV[nx:, nx:] /= Ts
    nr = len(idx)
    Cr = np.zeros((nr, ny))
    Cr[np.arange(nr), idx] = 1.0
    K = _lqi_gain(Ad, Bd, C, D, Cr, QXU, QI, Ts)
    L, M, _ = dlqe(Ad, C, QWV[:nx, :nx], QWV[nx:, nx:])
    return LQGDesign(Ts=Ts, Ad=Ad, Bd=Bd, C=C, D=D, Kx=K[:, :nx], Ki=K[:, nx:], L=L, M=M,
                     Cr=Cr, dof=dof, estimator=estimator, u_op=u_op, y_op=y_op, reference=reference)


def _check_design_inputs(A, C, D, QXU, QWV, QI, nx: int, nu: int, idx: list[int]) -> None:
    """Every shape problem of :func:`design_lqg`'s arguments in one :class:`LQGDesignError`."""
    ny, nr = C.shape[0], len(idx)
    problems = []
    if A.shape != (nx, nx):
        problems.append(f"A is {A.shape}, expected {(nx, nx)}")
    if C.shape[1] != nx:
        problems.append(f"C has {C.shape[1]} columns, expected {nx}")
    if D.shape != (ny, nu):
        problems.append(f"D is {D.shape}, expected {(ny, nu)}")
    if QXU.shape != (nx + nu, nx + nu):
        problems.append(f"QXU is {QXU.shape}, expected {(nx + nu, nx + nu)}")
    if QWV.shape != (nx + ny, nx + ny):
        problems.append(f"QWV is {QWV.shape}, expected {(nx + ny, nx + ny)}")
    if QI.shape != (nr, nr):
        problems.append(f"QI is {QI.shape}, expected {(nr, nr)} for {nr} tracked outputs")
    if any(i < 0 or i >= ny for i in idx):
        problems.append(f"tracked indices {idx} out of range 0..{ny - 1}")
    if problems:
        raise LQGDesignError("; ".join(problems))
    if np.any(QWV[:nx, nx:] != 0.0):
        raise LQGDesignError("QWV cross-covariance Nn must be zero (not implemented)")


def _lqi_gain(Ad, Bd, C, D, Cr, QXU, QI, Ts: float) -> np.ndarray:
    """``[Kx, Ki]``: DLQR on the plant augmented with the integrators of the tracked outputs.

    Augmented plant ``z = [x; xi]``, ``xi[n+1] = xi[n] + Ts (r - Cr (C x + D u))`` with
    ``r = 0``; weights ``blkdiag(Q, QI)`` on ``z``, ``R`` and the cross term ``N`` of ``QXU``.
    """
    nx, nu = Bd.shape
    nr = Cr.shape[0]
    Aa = np.block([[Ad, np.zeros((nx, nr))], [-Ts * Cr @ C, np.eye(nr)]])
    Ba = np.vstack([Bd, -Ts * Cr @ D])
    Qa = np.zeros((nx + nr, nx + nr))
    Qa[:nx, :nx], Qa[nx:, nx:] = QXU[:nx, :nx], QI
    Na = np.vstack([QXU[:nx, nx:], np.zeros((nr, nu))])
    K, _ = dlqr(Aa, Ba, Qa, QXU[nx:, nx:], Na)
    return K


# --------------------------------------------------------------------------- runtime
def matvec(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``M @ v`` summed in a fixed order: ``y[i] = ((M[i,0] v[0] + M[i,1] v[1]) + ...)``.

    ``numpy.matmul`` hands small products to BLAS, whose summation order (and use of
    fused multiply-add) depends on the CPU kernel it picks; the native FMUs
    (``native/common/quad6_util.c``, ``qf6_matvec``) add the products left to right, and
    so does this (an accumulation is sequential by definition), so both flavours give
    the same doubles on every machine.
    """
    return np.add.accumulate(M * v, axis=1)[:, -1]


class LQGController:
    """Discrete LQG servo controller; one :meth:`step` per sample ``Ts``.

    Per sample ``n`` (delayed estimator; ``ym`` is ``y - y_op`` for 2-DOF and
    ``-(Cr' r - (y - y_op))`` for 1-DOF; ``x_ref`` is 0 unless the design's
    ``reference`` is ``"state"``, then ``C^+ (r_full - y_op)``)::

        u  = u_op - Kx (xhat - x_ref) - Ki xi             # u[n] = -K [xhat[n|n-1] - x_ref; xi[n]]
        xhat <- Ad xhat + Bd du + L (ym - C xhat - D du)  # xhat[n+1|n]
        xi   <- xi + Ts (r - Cr (y - y_op))               # forward Euler (MATLAB lqi)

    The current estimator first corrects ``xhat <- xhat + M (ym - C xhat)`` and then uses
    it for ``u`` and the prediction ``xhat <- Ad xhat + Bd du``.
    """

    def __init__(self, design: LQGDesign, xhat0=None, xi0=None):
        self.design = design
        # x_ref = C^+ r (reference='state'): the pseudo-inverse once, not per sample
        self._Cpinv = np.linalg.pinv(design.C) if design.reference == "state" else None
        self.reset(xhat0, xi0)

    def reset(self, xhat0=None, xi0=None) -> None:
        d = self.design
        self.xhat = np.zeros(d.nx) if xhat0 is None else np.asarray(xhat0, float).reshape(d.nx).copy()
        self.xi = np.zeros(d.nr) if xi0 is None else np.asarray(xi0, float).reshape(d.nr).copy()

    def step(self, y, r) -> np.ndarray:
        """Control for this sample.

        Parameters
        ----------
        y : array (ny,)
            Measurement.
        r : array (nr,) or (ny,)
            Reference of the tracked outputs, or a reference for every measured output
            (MATLAB's ``e = r - y`` with ``r`` as long as ``y``; the integrators still act
            on the tracked ones, ``Cr r``).  A length-``nr`` reference is embedded as
            ``Cr' r`` (zero reference for the untracked outputs).
        """
        d = self.design
        dy = np.asarray(y, dtype=float).reshape(d.ny) - d.y_op
        r = np.asarray(r, dtype=float).ravel()
        if r.size == d.nr:
            r_full = matvec(d.Cr.T, r - matvec(d.Cr, d.y_op))
        elif r.size == d.ny:
            r_full = r - d.y_op
        else:
            raise ValueError(f"reference has {r.size} entries, expected nr = {d.nr} or ny = {d.ny}")
        if d.dof == 2:
            ym = dy
        else:
            e = r_full - dy  # the 1-DOF controller's only input
            ym = -e
        track_err = matvec(d.Cr, r_full - dy)  # r - Cr y
        x_ref = self.state_reference(r_full)
        if d.estimator == "current":
            xh = self.xhat + matvec(d.M, ym - matvec(d.C, self.xhat))  # xhat[n|n]
            du = -matvec(d.Kx, xh - x_ref) - matvec(d.Ki, self.xi)
            self.xhat = matvec(d.Ad, xh) + matvec(d.Bd, du)
        else:
            du = -matvec(d.Kx, self.xhat - x_ref) - matvec(d.Ki, self.xi)
            self.xhat = (matvec(d.Ad, self.xhat) + matvec(d.Bd, du)
                         + matvec(d.L, ym - matvec(d.C, self.xhat) - matvec(d.D, du)))
        self.xi = self.xi + d.Ts * track_err
        return d.u_op + du

    def state_reference(self, r_full: np.ndarray) -> np.ndarray:
        """``x_ref`` the regulator subtracts from the estimate: ``C^+ r_full`` or 0 (MATLAB)."""
        if self._Cpinv is None:
            return np.zeros(self.design.nx)
        return matvec(self._Cpinv, r_full)

    def get_state(self) -> dict[str, Any]:
        """JSON-able controller state."""
        return {"xhat": self.xhat.tolist(), "xi": self.xi.tolist()}

    def set_state(self, state: dict[str, Any]) -> None:
        self.reset(state["xhat"], state["xi"])
