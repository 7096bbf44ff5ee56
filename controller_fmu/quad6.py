"""Islam et al.'s LQR and 1-DOF / 2-DOF LQG for the 6-DOF quadrotor, and the closed-loop study.

Runtime classes (:class:`Quad6LQR`, :class:`Quad6LQG`) depend only on numpy; the
design functions use scipy; the study runner uses the plant core
:mod:`plant_model.quadrotor6dof`.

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

import time as _time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from controller_fmu.lqg import LQGController, LQGDesign, c2d_zoh, design_lqg, matvec
from controller_fmu.lqr import dlqr, lqr
from plant_model import quadrotor6dof as qp
from signals.trajectory import Trajectory  # noqa: F401  (re-exported: the study's trajectories)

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


# --------------------------------------------------------------------------- study
@dataclass(frozen=True)
class StudyCase:
    """One uncertainty condition.

    Attributes
    ----------
    name : str
    disturbance : tuple of 4 floats
        Constant additive input disturbance on ``[U1, U2, U3, U4]`` [N, N m, N m, N m].
    noise_std : tuple of 12 floats
        Measurement-noise std per state.
    """

    name: str
    disturbance: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    noise_std: tuple[float, ...] = (0.0,) * 12


def islam_cases(params: qp.QuadrotorParams | None = None, *, disturbance_scale: float = 0.01,
                noise_std_position: float = 0.01) -> dict[str, StudyCase]:
    """The three conditions of Tables 5-6.

    Islam: disturbance ``[4; 4; 4; 4]`` at the control input, noise ``[1, 1, 1]`` along
    X, Y, Z.  Taken literally (4 N m on ``Jx = 7.5e-3`` is 530 rad/s^2; 1 m noise on a
    1 m circle) no controller survives, so they are read as *shapes* with a scale:
    the disturbance is ``disturbance_scale * 4`` in the paper's input units
    ``[u1 N, u2 N, u3 N, u4 N m]``, mapped to moments (``U2 = l u2``, ``U3 = l u3``);
    the noise is white Gaussian with std ``noise_std_position * [1, 1, 1]`` m on the
    measured x, y, z (other states clean).
    """
    P = params if params is not None else qp.QuadrotorParams()
    d = disturbance_scale * 4.0 * np.array([1.0, P.l, P.l, 1.0])
    n = np.zeros(12)
    n[[qp.IX, qp.IY, qp.IZ]] = noise_std_position
    return {
        "clean": StudyCase("clean"),
        "disturbance": StudyCase("disturbance", tuple(d.tolist())),
        "disturbance+noise": StudyCase("disturbance+noise", tuple(d.tolist()), tuple(n.tolist())),
    }


@dataclass
class RunResult:
    """One closed-loop run.

    Attributes
    ----------
    time : ndarray (N+1,)
    x : ndarray (N+1, 12)
        True plant state.
    u : ndarray (N, 4)
        Commanded inputs (held over each sample).
    ref : ndarray (N+1, 4)
    rmse_pct : ndarray (3,)
        RMSE of x, y, z in percent of :meth:`Trajectory.scales`.
    rmse_psi : float
        RMSE of psi [rad].
    effort_rms : ndarray (4,)
        RMS of ``u - u_ss`` per channel.
    effort_peak : ndarray (4,)
        Peak ``|u - u_ss|`` per channel.
    crashed : str or None
        The crash message if the plant left its envelope (the run stops there).
    effort_weighted_rms, effort_weighted_peak : float
        RMS and peak over the run of ``sqrt(du' R du)``, ``du = u - u_ss``, with Islam's
        Table 2 input weight ``R`` in moment units (:data:`EFFORT_WEIGHT`): one number
        per run that adds thrust [N] and moments [N m] the way the paper's cost does.
    """

    time: np.ndarray
    x: np.ndarray
    u: np.ndarray
    ref: np.ndarray
    rmse_pct: np.ndarray
    rmse_psi: float
    effort_rms: np.ndarray
    effort_peak: np.ndarray
    crashed: str | None = None
    effort_weighted_rms: float = 0.0
    effort_weighted_peak: float = 0.0


def effort_weight(params: qp.QuadrotorParams | None = None) -> np.ndarray:
    """Diagonal of the scalar effort's weight: Table 2's ``R`` mapped to ``[U1..U4]``."""
    P = params if params is not None else qp.QuadrotorParams()
    return np.diag(input_weight_to_moments(ISLAM_R_DIAG, P)).copy()


CONTROLLERS = ("LQR", "LQG-1DOF", "LQG-2DOF")


def make_controller(kind: str, params: qp.QuadrotorParams | None = None, *, Ts: float = 0.01,
                    feedforward: bool = True, reading: str = MAIN_READING, **lqg_options: Any):
    """``"LQR"``, ``"LQG-1DOF"`` or ``"LQG-2DOF"`` with Islam's weights.

    ``reading`` (:data:`LQG_READINGS`, default :data:`MAIN_READING`) gives the LQG's
    options (:func:`reading_options`); ``lqg_options`` override them and go to
    :func:`design_quad6_lqg`.  Both are ignored for the LQR.
    """
    if kind == "LQR":
        return Quad6LQR(design_quad6_lqr(params, Ts=Ts), feedforward)
    if kind in ("LQG-1DOF", "LQG-2DOF"):
        dof = 1 if kind == "LQG-1DOF" else 2
        opts = {**reading_options(reading, dof), **lqg_options}
        return Quad6LQG(design_quad6_lqg(params, dof=dof, Ts=Ts, **opts), feedforward)
    raise ValueError(f"unknown controller kind {kind!r}; expected one of {CONTROLLERS}")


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


def simulate(controller, trajectory: Trajectory, case: StudyCase, duration: float, *,
             params: qp.QuadrotorParams | None = None, Ts: float = 0.01, seed: int = 0,
             substeps: int = qp.DEFAULT_SUBSTEPS, settle: float = 0.0,
             step: float | None = None) -> RunResult:
    """Closed loop plant + controller, in process, with the FMU loop's exact semantics.

    This is what the master does with ``trajectory -> controller <-> plant`` under
    Gauss-Seidel with the plant stepped first (systems/quad6_*.ssd), so FMU runs
    equal it to rounding:

    * the craft starts hovering at rest at the trajectory's first point; the plant
      publishes its first measurement at ``t0`` (first noise draw);
    * the controller's held output starts at hover trim ``u_ss``; at the first
      sample it starts bumplessly (:meth:`Quad6LQG.bumpless_start`);
    * macro step ``t_k -> t_k+1`` (``step``, default ``Ts``): the plant integrates
      with ``u + d`` held and measures ``y(t_k+1)``; the trajectory gives
      ``r(t_k+1)``; the controller (:class:`SampledController`, sample time ``Ts``)
      samples both and holds ``u`` over the next step.

    ``settle`` [s] excludes an initial interval from the RMSE (default 0).
    """
    P = params if params is not None else qp.QuadrotorParams()
    h = Ts if step is None else float(step)
    n = int(round(duration / h))
    dist = np.asarray(case.disturbance, dtype=float)
    r0 = np.asarray(trajectory.reference(0.0), dtype=float)
    plant = qp.QuadrotorPlant(P, qp.hover_state(r0[0], r0[1], r0[2], r0[3]),
                              noise_std=np.asarray(case.noise_std), seed=seed, substeps=substeps)
    sampled = SampledController(controller, Ts, P.u_hover)
    X = np.empty((n + 1, 12)); U = np.empty((n, 4)); Rf = np.empty((n + 1, 4))
    T = h * np.arange(n + 1)
    X[0], Rf[0] = plant.x, r0
    u = sampled.u
    crashed = None
    k_end = n
    for k in range(n):
        U[k] = u
        try:
            y = plant.step(u, dist, h, t=T[k])
        except qp.QuadrotorCrash as exc:
            crashed = str(exc)
            k_end = k
            break
        X[k + 1] = plant.x
        r = np.asarray(trajectory.reference(T[k + 1]), dtype=float)
        Rf[k + 1] = r
        u = sampled.sample(T[k], y, r)
    if crashed is not None:
        X, U, Rf, T = X[:k_end + 1], U[:k_end + 1], Rf[:k_end + 1], T[:k_end + 1]
    return run_result(T, X, U, Rf, trajectory, P, settle=settle, crashed=crashed)


def run_result(T: np.ndarray, X: np.ndarray, U: np.ndarray, Rf: np.ndarray, trajectory: Trajectory,
               params: qp.QuadrotorParams | None = None, *, settle: float = 0.0,
               crashed: str | None = None) -> RunResult:
    """Metrics of one run (docs/design.md section 6) from its time series.

    ``T (N+1,)``, true states ``X (N+1, 12)``, held commands ``U (N, 4)`` (``U[k]`` over
    ``[T[k], T[k+1]]``), references ``Rf (N+1, 4)``.  RMSE of x, y, z in percent of
    :meth:`Trajectory.scales` over ``T >= settle``; effort as RMS and peak of ``U - u_ss``
    per channel, and of ``sqrt(du' R du)`` (:func:`effort_weight`).
    """
    P = params if params is not None else qp.QuadrotorParams()
    mask = T >= settle
    err = X[mask][:, [qp.IX, qp.IY, qp.IZ]] - Rf[mask][:, :3]
    rmse = np.sqrt(np.mean(err ** 2, axis=0))
    rmse_psi = float(np.sqrt(np.mean((X[mask][:, qp.IPSI] - Rf[mask][:, 3]) ** 2)))
    du = U - P.u_hover
    w = np.sqrt(np.sum(du ** 2 * effort_weight(P), axis=1))
    scale = np.asarray(trajectory.scales(T[-1]), dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        rmse_pct = np.where(scale > 0.0, 100.0 * rmse / scale, np.nan)  # nan: no amplitude
    return RunResult(time=T, x=X, u=U, ref=Rf, rmse_pct=rmse_pct, rmse_psi=rmse_psi,
                     effort_rms=np.sqrt(np.mean(du ** 2, axis=0)) if len(du) else np.zeros(4),
                     effort_peak=np.max(np.abs(du), axis=0) if len(du) else np.zeros(4),
                     crashed=crashed,
                     effort_weighted_rms=float(np.sqrt(np.mean(w ** 2))) if len(w) else 0.0,
                     effort_weighted_peak=float(np.max(w)) if len(w) else 0.0)


@dataclass
class StudyResult:
    """All runs, keyed ``(trajectory kind, case name, controller kind)``."""

    runs: dict[tuple[str, str, str], RunResult] = field(default_factory=dict)

    def table(self) -> str:
        """Plain-text table of RMSE [%] (x, y, z) and RMS effort per run."""
        lines = [f"{'trajectory':9s} {'case':18s} {'controller':9s} "
                 f"{'x%':>6s} {'y%':>6s} {'z%':>6s} {'psi[rad]':>9s} "
                 f"{'dU1rms':>7s} {'dU2rms':>8s} {'dU3rms':>8s} {'dU4rms':>8s} "
                 f"{'dU1pk':>7s} {'dU2pk':>7s} {'dU3pk':>7s} {'dU4pk':>7s}"]
        for (tk, cn, ck), rr in self.runs.items():
            e, p = rr.effort_rms, rr.effort_peak
            tail = "" if rr.crashed is None else f"  CRASH: {rr.crashed}"
            lines.append(f"{tk:9s} {cn:18s} {ck:9s} {rr.rmse_pct[0]:6.2f} {rr.rmse_pct[1]:6.2f} "
                         f"{rr.rmse_pct[2]:6.2f} {rr.rmse_psi:9.2e} {e[0]:7.3f} {e[1]:8.4f} "
                         f"{e[2]:8.4f} {e[3]:8.4f} {p[0]:7.3f} {p[1]:7.4f} {p[2]:7.4f} "
                         f"{p[3]:7.4f}{tail}")
        return "\n".join(lines)


def run_study(duration: float = 40.0, *, trajectories: Sequence[Trajectory] | None = None,
              cases: dict[str, StudyCase] | None = None,
              controllers: Sequence[str] = CONTROLLERS,
              params: qp.QuadrotorParams | None = None, Ts: float = 0.01, seed: int = 0,
              lqg_options: dict[str, Any] | None = None, settle: float = 0.0,
              feedforward: bool = True, reading: str = MAIN_READING) -> StudyResult:
    """Islam's study: {circle, helix} x {clean, disturbance, disturbance+noise} x controllers.

    Every run uses the same noise seed, so the controllers see the same noise draws.
    The LQGs use ``reading`` (:data:`LQG_READINGS`), overridden by ``lqg_options``.
    """
    P = params if params is not None else qp.QuadrotorParams()
    trajs = trajectories if trajectories is not None else (Trajectory("circle"), Trajectory("helix"))
    cs = cases if cases is not None else islam_cases(P)
    out = StudyResult()
    for tr in trajs:
        for cname, case in cs.items():
            for ck in controllers:
                ctrl = make_controller(ck, P, Ts=Ts, feedforward=feedforward, reading=reading,
                                       **((lqg_options or {}) if ck != "LQR" else {}))
                out.runs[(tr.kind, cname, ck)] = simulate(ctrl, tr, case, duration, params=P,
                                                          Ts=Ts, seed=seed, settle=settle)
    return out


if __name__ == "__main__":  # pragma: no cover - manual study
    t0 = _time.perf_counter()
    res = run_study()
    print(res.table())
    print(f"({_time.perf_counter() - t0:.1f} s)")
