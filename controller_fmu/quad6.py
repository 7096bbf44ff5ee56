"""Islam et al.'s LQR and 1-DOF / 2-DOF LQG for the 6-DOF quadrotor: the controller cores.

Runtime classes (:class:`Quad6LQR`, :class:`Quad6LQG`, and :class:`SampledController`,
the sample and hold the Quad6LQR / Quad6LQG FMUs run in ``doStep``) depend only on
numpy; the design functions use scipy and the hover linearisation of
:mod:`plant_model.quadrotor6dof`.  The closed-loop study on these cores (Islam's
conditions, the in-process loop, its metrics) is :mod:`experiments.quad6_inprocess`.

Readings of the garbled tables (state order ``[x, y, z, xdot, ydot, zdot, phi, theta,
psi, p, q, r]``, the paper's ``xs``):

* Table 2 (LQR): ``Q = diag(10, 20, 80, 5, 5, 15, 10, 20, 100, 8, 5, 1)``,
  ``R = diag(1, 0.1, 0.1, 0.1)``.  The 12 rows of the extracted matrix carry exactly
  these diagonal entries in this order; ``R`` is the 4x4 block ``1, 0.1, 0.1, 0.1``
  (the text's "12x4" for R is a typo for 4x4).
* Table 3: ``Qn = 5 I12``, ``Rn = I12`` (so all 12 states are measured).
* Table 4: ``QXU = 1e5 I16``, ``QWV = blkdiag(5 I12, I12)``, ``QI = 1e5 I``.  The
  extraction drops minus signs in exponents (Table 1's ``7.5 10 3`` is ``7.5e-3``),
  so ``1e5`` could be ``1e-5``; as long as QXU and QI carry the same exponent only
  their ratio (1) matters.  MATLAB's ``lqg`` integrates every output, and the table's
  ``QI`` block is printed 12x12, but 12 integrators on 4 inputs are not stabilisable:
  here the integrators act on the four tracked outputs ``x, y, z, psi`` (``QI = 1e5 I4``).
* The paper's ``u2, u3`` are forces multiplied by ``l`` in eq. (8)-(9); the contract's
  ``U2, U3`` are moments, so the paper's input weights are mapped by
  ``R_U = diag(R11, R22 / l^2, R33 / l^2, R44)`` (same cost, other units).

Reference: the contract gives the controllers ``x_ref, y_ref, z_ref, psi_ref`` only;
the desired 12-state (``x_d`` of eq. (16), ``u = u_ss - K (x - x_d)``) embeds them,
with desired velocities from their backward differences (:class:`ReferenceFeedforward`,
switchable) and zero desired tilt and body rates.

The 2-DOF LQG ("r and y separately", Fig. 2) can be read two ways, both kept
(:data:`LQG_READINGS`): MATLAB's ``lqg(..., '2dof')``, where ``r`` enters only the
integrators (``"matlab"``, ``"matlab_qxu_neg"``), and the state-reference servo of
eq. (16)-(18), where the Kalman filter estimates the state from ``u`` and ``y`` and
the regulator acts on ``xhat - x_ref`` plus the integral action (``"state_reference"``,
the main reading, :data:`MAIN_READING`).  With Table 4's weights the MATLAB form follows
a 20 s circle only through its integrators and lags it by about 48 % RMSE in x and y;
the state-reference form tracks it at 2-4 %.  The 1-DOF LQG is the same under both
(its estimator is fed the error ``e = r - y``, there is no separate reference path).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from controller_fmu.lqg import LQGController, LQGDesign, c2d_zoh, design_lqg, matvec
from controller_fmu.lqr import dlqr, lqr
from plant_model import quadrotor6dof as qp

#: Indices of the tracked outputs ``x, y, z, psi`` in the state/measurement vector.
TRACKED = (qp.IX, qp.IY, qp.IZ, qp.IPSI)
REF_NAMES = ("x_ref", "y_ref", "z_ref", "psi_ref")

ISLAM_Q_DIAG = (10.0, 20.0, 80.0, 5.0, 5.0, 15.0, 10.0, 20.0, 100.0, 8.0, 5.0, 1.0)
ISLAM_R_DIAG = (1.0, 0.1, 0.1, 0.1)
ISLAM_QN = 5.0
ISLAM_RN = 1.0
ISLAM_QXU = 1e5
ISLAM_QI = 1e5

#: Readings of Islam's 2-DOF LQG: Table 4's exponents (the extraction drops minus signs,
#: see the module docstring) and where the reference enters (Figs. 2-3, eq. (16)-(18)).
#: Values are keyword arguments of :func:`design_quad6_lqg`; ``reference`` applies to
#: ``dof = 2`` only (:func:`reading_options`).
#:
#: ``"state_reference"`` (the main reading, :data:`MAIN_READING`)
#:     QXU = QI = 1e5 I.  The Kalman filter estimates the state from ``u`` and ``y`` only;
#:     the regulator acts on ``xhat - x_ref`` (``x_ref`` from :class:`ReferenceFeedforward`:
#:     reference positions and heading, their differentiated rates, zero tilt), plus the
#:     integral action on ``r - y`` of ``x, y, z, psi``:
#:     ``u = u_ss - Kx (xhat - x_ref) - Ki xi``.  This is eq. (16)-(18)
#:     (``x = x_d - x_a``, ``u = -K x + u_ss``) with the estimate in place of ``x_a``, and
#:     the text's "it formulates the error between the current states and estimated
#:     states to operate the LQR"; r and y enter on separate paths (Fig. 2).
#: ``"matlab"``
#:     QXU = QI = 1e5 I, MATLAB ``lqg(sys, QXU, QWV, QI, '2dof')``: the estimator sees
#:     ``u`` and ``y``, the reference enters only the integrators,
#:     ``u = u_ss - Kx xhat - Ki xi``.
#: ``"matlab_qxu_neg"``
#:     as ``"matlab"`` with the minus sign restored on QXU's exponent: QXU = 1e-5 I,
#:     QI = 1e5 I (as Table 1's ``7.5 10 3`` is ``7.5e-3``).
#:
#: The 1-DOF LQG (estimator fed ``-e = y - x_ref``) has one structure; under
#: ``"state_reference"`` and ``"matlab"`` it is the same controller (same weights).
LQG_READINGS: dict[str, dict[str, Any]] = {
    "state_reference": {"qxu": 1e5, "qi": 1e5, "reference": "state"},
    "matlab": {"qxu": 1e5, "qi": 1e5, "reference": "integrator"},
    "matlab_qxu_neg": {"qxu": 1e-5, "qi": 1e5, "reference": "integrator"},
}
#: The study's main LQG configuration (the most faithful reading of the paper's text).
MAIN_READING = "state_reference"


def reading_options(reading: str, dof: int) -> dict[str, Any]:
    """Keyword arguments of :func:`design_quad6_lqg` for a reading and ``dof``.

    The 1-DOF form has no separate reference path, so ``reference`` is dropped for it
    (the weights of the reading are kept).
    """
    if reading not in LQG_READINGS:
        raise ValueError(f"unknown LQG reading {reading!r}; expected one of {sorted(LQG_READINGS)}")
    opts = dict(LQG_READINGS[reading])
    if dof == 1:
        opts["reference"] = "integrator"
    return opts


def input_weight_to_moments(R_paper: Sequence[float], params: qp.QuadrotorParams) -> np.ndarray:
    """Map a diagonal weight on the paper's ``[u1 N, u2 N, u3 N, u4 N m]`` to ``[U1..U4]``."""
    r = np.asarray(R_paper, dtype=float).copy()
    r[1] /= params.l ** 2
    r[2] /= params.l ** 2
    return np.diag(r)


def embed_reference(r: np.ndarray) -> np.ndarray:
    """Desired 12-state ``x_ref`` from ``[x_ref, y_ref, z_ref, psi_ref]`` (other entries 0)."""
    xr = np.zeros(12)
    xr[list(TRACKED)] = np.asarray(r, dtype=float).reshape(4)
    return xr


def solve_small(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``A^-1 b`` for a small square ``A`` by Gaussian elimination in plain floats.

    Partial pivoting (the first row of largest ``|pivot|``), row operations on
    ``[A | b]``, back substitution: the order the native Quad6LQG uses
    (``native/models/Quad6LQG.c``), so both give the same doubles.  A non-square or
    singular ``A`` falls back to least squares (``numpy.linalg.lstsq``).
    """
    A = np.asarray(A, dtype=float)
    n = len(b)
    if A.shape != (n, n):
        return np.linalg.lstsq(A, b, rcond=None)[0]
    M = [[float(A[i, j]) for j in range(n)] + [float(b[i])] for i in range(n)]
    for k in range(n):
        p = max(range(k, n), key=lambda i: abs(M[i][k]))
        if M[p][k] == 0.0:
            return np.linalg.lstsq(A, b, rcond=None)[0]
        M[k], M[p] = M[p], M[k]
        for i in range(k + 1, n):
            f = M[i][k] / M[k][k]
            for j in range(k, n + 1):
                M[i][j] -= f * M[k][j]
    x = [0.0] * n
    for i in reversed(range(n)):
        s = M[i][n]
        for j in range(i + 1, n):
            s -= M[i][j] * x[j]
        x[i] = s / M[i][i]
    return np.array(x)


class ReferenceFeedforward:
    """Desired 12-state from ``[x_ref, y_ref, z_ref, psi_ref]`` with differentiated rates.

    Islam's LQR acts on ``Delta x = x_d - x_a`` (eq. (16)), the error to a *desired
    state*; the contract delivers only positions and heading, so the desired
    velocities (and yaw rate) are the backward differences ``(r[n] - r[n-1]) / Ts``
    (zero at the first sample).  Desired tilt and roll/pitch rates are zero.
    With ``enabled=False`` every desired rate is zero (:func:`embed_reference`).
    """

    def __init__(self, Ts: float, enabled: bool = True):
        self.Ts = float(Ts)
        self.enabled = bool(enabled)
        self.prev: np.ndarray | None = None

    def __call__(self, r: np.ndarray) -> np.ndarray:
        r = np.asarray(r, dtype=float).reshape(4)
        xr = embed_reference(r)
        if self.enabled and self.prev is not None:
            rate = (r - self.prev) / self.Ts
            xr[[qp.IXD, qp.IYD, qp.IZD]] = rate[:3]
            xr[qp.IR] = rate[3]
        self.prev = r.copy()
        return xr

    def get_state(self) -> dict[str, Any]:
        return {"prev": None if self.prev is None else self.prev.tolist()}

    def set_state(self, state: dict[str, Any]) -> None:
        p = state.get("prev")
        self.prev = None if p is None else np.asarray(p, dtype=float)


# --------------------------------------------------------------------------- LQR
@dataclass
class Quad6LQRDesign:
    """Gain of Islam's LQR (JSON-able): ``u = u_ss - K (x - x_ref)``.

    Attributes
    ----------
    K : ndarray (4, 12)
    u_ss : ndarray (4,)
    Ts : float
        Sample time of the discrete implementation [s] (zero-order hold on ``u``).
    """

    K: np.ndarray
    u_ss: np.ndarray
    Ts: float = 0.01

    def __post_init__(self) -> None:
        self.K = np.asarray(self.K, dtype=float).reshape(4, 12)
        self.u_ss = np.asarray(self.u_ss, dtype=float).reshape(4)

    def to_dict(self) -> dict[str, Any]:
        return {"K": self.K.tolist(), "u_ss": self.u_ss.tolist(), "Ts": float(self.Ts)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Quad6LQRDesign":
        return cls(K=np.asarray(d["K"]), u_ss=np.asarray(d["u_ss"]), Ts=float(d["Ts"]))


def design_quad6_lqr(params: qp.QuadrotorParams | None = None, *, Ts: float = 0.01,
                     Q_diag: Sequence[float] = ISLAM_Q_DIAG,
                     R_diag: Sequence[float] = ISLAM_R_DIAG, psi_ss: float = 0.0,
                     discrete: bool = True) -> Quad6LQRDesign:
    """LQR on the hover linearisation with Table 2 weights.

    ``discrete=True`` (default): DARE on the ZOH model.  ``discrete=False``: the paper's
    continuous gain (CARE), applied at ``Ts`` with a sample hold (unstable at 100 Hz,
    tests/test_quad6_controllers.py).
    """
    P = params if params is not None else qp.QuadrotorParams()
    A, B = qp.linearize_hover(P, psi_ss)
    Q = np.diag(np.asarray(Q_diag, dtype=float))
    R = input_weight_to_moments(R_diag, P)
    if discrete:
        Ad, Bd = c2d_zoh(A, B, Ts)
        K, _ = dlqr(Ad, Bd, Q * Ts, R * Ts)
    else:
        K, _ = lqr(A, B, Q, R)
    return Quad6LQRDesign(K=K, u_ss=P.u_hover, Ts=Ts)


class Quad6LQR:
    """State feedback ``u = u_ss - K (y - x_ref)`` on the (noisy) 12-state measurement.

    ``x_ref`` comes from :class:`ReferenceFeedforward` (its only state is the previous
    reference).
    """

    def __init__(self, design: Quad6LQRDesign, feedforward: bool = True):
        self.design = design
        self.ref = ReferenceFeedforward(design.Ts, feedforward)

    def step(self, y: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Control from the 12-state measurement ``y`` and ``r = [x_ref, y_ref, z_ref, psi_ref]``."""
        d = self.design
        return d.u_ss - matvec(d.K, np.asarray(y, dtype=float) - self.ref(r))

    def bumpless_start(self, y0: np.ndarray, r0: np.ndarray) -> None:
        """Nothing to initialise (no integrator)."""

    def get_state(self) -> dict[str, Any]:
        return {"ref": self.ref.get_state()}

    def set_state(self, state: dict[str, Any]) -> None:
        self.ref.set_state(state["ref"])


# --------------------------------------------------------------------------- LQG
def design_quad6_lqg(params: qp.QuadrotorParams | None = None, *, dof: int = 2,
                     Ts: float = 0.01, qxu: float = ISLAM_QXU, qi: float = ISLAM_QI,
                     Qn: float = ISLAM_QN, Rn: float = ISLAM_RN,
                     R_paper_units: bool = True, estimator: str = "delayed",
                     continuous_weights: bool = True, psi_ss: float = 0.0,
                     reference: str = "integrator") -> LQGDesign:
    """Islam's LQG (Tables 3-4) on the hover linearisation, measuring all 12 states.

    Parameters
    ----------
    dof : {1, 2}
    qxu, qi : float
        ``QXU = qxu I16`` (input block mapped to moment units if ``R_paper_units``),
        ``QI = qi I4`` on the integrals of the ``x, y, z, psi`` errors.
    Qn, Rn : float
        ``QWV = blkdiag(Qn I12, Rn I12)``.
    continuous_weights : bool
        Read the weights as continuous-time (Islam used a continuous Simulink design);
        see :func:`controller_fmu.lqg.design_lqg`.
    reference : {"integrator", "state"}
        2-DOF only: ``"integrator"`` is MATLAB's ``lqg`` (reference only through the
        integrators), ``"state"`` the state-reference servo (:data:`LQG_READINGS`).
        The gains are the same.
    """
    P = params if params is not None else qp.QuadrotorParams()
    A, B = qp.linearize_hover(P, psi_ss)
    C, D = np.eye(12), np.zeros((12, 4))
    Ru = input_weight_to_moments([1.0] * 4, P) if R_paper_units else np.eye(4)
    QXU = qxu * np.block([[np.eye(12), np.zeros((12, 4))], [np.zeros((4, 12)), Ru]])
    QWV = np.diag([Qn] * 12 + [Rn] * 12)
    QI = qi * np.eye(4)
    y_op = qp.hover_state(0.0, 0.0, 0.0, psi_ss)
    return design_lqg(A, B, C, D, QXU, QWV, QI, Ts, dof=dof, tracked=list(TRACKED),
                      estimator=estimator, continuous=True,
                      continuous_weights=continuous_weights, u_op=P.u_hover, y_op=y_op,
                      reference=reference)


class Quad6LQG(LQGController):
    """:class:`~controller_fmu.lqg.LQGController` for the quadrotor.

    ``step(y, r)`` takes the 12-state measurement and ``[x_ref, y_ref, z_ref, psi_ref]``
    and hands the core the full 12-output reference ``x_ref`` of
    :class:`ReferenceFeedforward` (desired positions, heading, differentiated rates):

    * 1-DOF: the estimator is fed ``-e = y - x_ref`` (MATLAB's ``e = r - y`` with ``r``
      as long as ``y``), ``u = u_ss - Kx xhat - Ki xi``;
    * 2-DOF, ``reference="state"`` (:data:`MAIN_READING`): the estimator is fed ``y``
      (and ``u``), ``u = u_ss - Kx (xhat - x_ref) - Ki xi``;
    * 2-DOF, ``reference="integrator"`` (MATLAB): the estimator is fed ``y``,
      ``u = u_ss - Kx xhat - Ki xi``; only the tracked part of ``x_ref`` (the
      integrators' ``r``) is used, so feedforward changes nothing there.

    Every form integrates ``r - y`` of ``x, y, z, psi``.
    """

    def __init__(self, design: LQGDesign, feedforward: bool = True, xhat0=None, xi0=None):
        self.ref = ReferenceFeedforward(design.Ts, feedforward)
        super().__init__(design, xhat0, xi0)

    def step(self, y, r) -> np.ndarray:
        return super().step(y, self.ref(r))

    def get_state(self) -> dict[str, Any]:
        s = super().get_state()
        s["ref"] = self.ref.get_state()
        return s

    def set_state(self, state: dict[str, Any]) -> None:
        super().set_state(state)
        self.ref.set_state(state["ref"])

    def bumpless_start(self, y0: np.ndarray, r0: np.ndarray) -> None:
        """Start the estimator at the first measurement and the integrators at trim.

        The estimate is what the estimator would see (``y0 - y_op`` for 2-DOF, the
        negated error for 1-DOF, pseudo-inverse of ``C``); the integrators are chosen
        (:func:`solve_small`; least squares if ``Ki`` is not square and regular) so that the
        first control equals ``u_op``
        (``Ki xi = -Kx (xhat - x_ref)``, ``x_ref`` the embedded first reference for
        ``reference="state"``, else 0).  This is the "start integrators at trim" rule;
        MATLAB/Simulink would start both at zero.
        """
        d = self.design
        dy = np.asarray(y0, dtype=float) - d.y_op
        r_dev = np.asarray(r0, dtype=float) - matvec(d.Cr, d.y_op)
        ym = dy if d.dof == 2 else dy - embed_reference(r_dev)
        self.xhat = np.linalg.lstsq(d.C, ym, rcond=None)[0]
        x_ref = self.state_reference(embed_reference(r_dev))
        self.xi = solve_small(d.Ki, -matvec(d.Kx, self.xhat - x_ref))


# --------------------------------------------------------------------------- sample and hold
class SampledController:
    """Sample-and-hold wrapper: what the Quad6LQR / Quad6LQG FMUs run in ``doStep``.

    The held output starts at the trim ``u_start`` (hover).  At the first sample
    the wrapped controller is started bumplessly on that sample
    (``bumpless_start(y, r)``); at every sample time ``t_s = t_start + j Ts`` (within
    1e-9 s) ``u = controller.step(y, r)`` is computed and held until the next one.
    The inputs seen in ``doStep(t, h)`` are those the master set before the step:
    under Gauss-Seidel with the plant stepped first, ``y(t + h)`` and ``r(t + h)``.
    """

    EPS_T = 1e-9

    def __init__(self, controller: Any, Ts: float, u_start: Sequence[float], t_start: float = 0.0):
        self.controller = controller
        self.Ts = float(Ts)
        self.u = np.asarray(u_start, dtype=float).reshape(4).copy()
        self.next_sample = float(t_start)
        self.started = False

    def sample(self, t: float, y: Sequence[float], r: Sequence[float]) -> np.ndarray:
        """Called once per communication step starting at ``t``; returns the held output."""
        if t + self.EPS_T >= self.next_sample:
            if not self.started:
                self.controller.bumpless_start(np.asarray(y, dtype=float), np.asarray(r, dtype=float))
                self.started = True
            u = np.asarray(self.controller.step(y, r), dtype=float)
            if not np.all(np.isfinite(u)):
                raise ArithmeticError(f"control law returned a non-finite command {u.tolist()!r}")
            self.u = u
            self.next_sample += self.Ts
            if self.next_sample < t - self.EPS_T:  # keep the sample clock on the grid
                self.next_sample = t + self.Ts
        return self.u

    def get_state(self) -> dict[str, Any]:
        return {"controller": self.controller.get_state(), "u": self.u.tolist(),
                "next_sample": self.next_sample, "started": self.started}

    def set_state(self, s: dict[str, Any]) -> None:
        self.controller.set_state(s["controller"])
        self.u = np.asarray(s["u"], dtype=float)
        self.next_sample = float(s["next_sample"])
        self.started = bool(s["started"])
