"""LQG servo (1-DOF / 2-DOF) for the 3-DOF testbed: design and sampled runtime core.

Model (stated choice)
---------------------
The paper's physical model of :mod:`controller_fmu.physical_model` (eq. 5:
three decoupled double integrators driven by the four voltages, nominal
parameters), without its integral states, in SI units::

    x = [p, p', r, r', y, y']   (angles in rad from the horizontal posture
                                 pitch 22, roll 20, yaw 0 deg)
    u = [Vf, Vr, Vl, Vb] - u_op  (deviations from the start trim u_op)

discretised with a zero-order hold at ``Ts = 0.1 s``.  (An identified ARX model
would fit the truth plant better; it is not used so that this controller does
not depend on the identification.)

Weights
-------
* ``QXU``, ``QI``: the physical LQR's per-axis weights (angle, rate, integral;
  :data:`controller_fmu.physical_lqr.DEFAULT_Q`) and ``R = I``, read as
  continuous-time weights (``continuous_weights=True`` of
  :func:`controller_fmu.lqg.design_lqg`), so the closed-loop poles stay near the
  physical LQR's (below about 3 rad/s, docs/design.md section 2).
* ``Qn``: the turbulence, 0.3 V rms on every motor voltage (docs/design.md section
  2, item 9), entering like the inputs: ``Qn = Bd (0.3^2 I4) Bd'`` (its time
  constant 0.5 s is long against Ts, so one sample sees it nearly constant),
  plus ``1e-12 I`` to keep the Riccati equation regular.
* ``Rn``: the encoder, about 0.035 deg rms (noise plus quantization),
  ``Rn = (0.035 deg)^2 I3`` in rad^2.

Estimator: MATLAB's ``'current'`` form (``xhat[n|n]``, no extra sample of
delay).  Integral action on ``r - y`` of all three angles.

Runtime (numpy only, inside the FMU): :class:`TestbedLQGController` adds to the
:class:`controller_fmu.lqg.LQGController` law what a real rig needs: the
command is saturated at ``+-Vmax``, the estimator is fed the applied
(saturated) command, and the integrators freeze while the command saturates.
Without saturation it is exactly ``LQGController`` (a test checks it).
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from controller_fmu.lqg import LQGDesign
from controller_fmu.plainla import matvec, rows

DEG = math.pi / 180.0
#: Encoder zero: the horizontal posture reads (22, 20, 0) deg.
Y_OP_DEG = (22.0, 20.0, 0.0)
TURBULENCE_RMS = 0.3  # [V]
TURBULENCE_TAU = 0.5  # [s]
ENCODER_STD_DEG = 0.035  # [deg]
_STATE_IDX = (0, 1, 3, 4, 6, 7)  # angle and rate of each axis in physical_model's 9 states


def testbed_model(nominal=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous ``(A, B, C)`` of the 6-state physical model (angles and rates)."""
    from controller_fmu.physical_model import physical_model

    A9, B9, C9 = physical_model(nominal)
    idx = list(_STATE_IDX)
    return A9[np.ix_(idx, idx)], B9[idx, :], C9[:, idx]


def testbed_model_with_turbulence(nominal=None, tau: float = TURBULENCE_TAU
                                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 6-state model plus 4 turbulence states ``d`` (first order, time constant ``tau``).

    ``x' = A x + B (u + d)``, ``d' = -d / tau + w``: the coloured turbulence on the
    four motor voltages of docs/design.md section 2 (item 9).  ``d`` is uncontrollable but
    stable, so the LQR exists and its gain contains the disturbance feedforward
    ``u = ... - Kd dhat``; one combination of the four voltages moves no axis and is
    unobservable (stable, so the Kalman filter exists too).
    """
    A6, B6, C6 = testbed_model(nominal)
    A = np.zeros((10, 10))
    A[:6, :6] = A6
    A[:6, 6:] = B6
    A[6:, 6:] = -np.eye(4) / tau
    B = np.vstack([B6, np.zeros((4, 4))])
    C = np.hstack([C6, np.zeros((3, 4))])
    return A, B, C


def design_testbed_lqg(dof: int = 2, *, Ts: float = 0.1, nominal=None,
                       Q: Sequence[float] | None = None, R: Sequence[float] = (1.0, 1.0, 1.0, 1.0),
                       turbulence_rms: float = TURBULENCE_RMS, encoder_std_deg: float = ENCODER_STD_DEG,
                       estimator: str = "current", u_op: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
                       turbulence_model: bool = True) -> LQGDesign:
    """LQG servo design on the discretised physical model (see module docstring).

    Parameters
    ----------
    Q : 9 floats, optional
        Per axis (angle, rate, integral) weights; default the physical LQR's.
    u_op : 4 floats
        Operating-point voltages stored in the design (the runtime core's
        ``u_start`` overrides it for a bumpless start).
    """
    from controller_fmu.lqg import c2d_zoh, design_lqg
    from controller_fmu.physical_lqr import DEFAULT_Q

    q = np.asarray(DEFAULT_Q if Q is None else Q, dtype=float).reshape(3, 3)
    if turbulence_model:
        A, B, C = testbed_model_with_turbulence(nominal)
    else:
        A, B, C = testbed_model(nominal)
    nx = A.shape[0]
    QXU = np.zeros((nx + 4, nx + 4))
    QXU[:6, :6] = np.diag(q[:, :2].ravel())
    QXU[nx:, nx:] = np.diag(np.asarray(R, dtype=float))
    QI = np.diag(q[:, 2])
    # Discrete covariances; continuous_weights=True below maps Qn -> Qn Ts and
    # Rn -> Rn / Ts, so the intensities passed are the covariances / Ts and * Ts.
    Qn_d = 1e-12 * np.eye(nx)
    if turbulence_model:
        a = math.exp(-Ts / TURBULENCE_TAU)
        Qn_d[6:, 6:] += (1.0 - a * a) * turbulence_rms ** 2 * np.eye(4)  # stationary variance rms^2
    else:
        _, Bd = c2d_zoh(A, B, Ts)
        Qn_d += Bd @ (turbulence_rms ** 2 * np.eye(4)) @ Bd.T
    Rn_d = (encoder_std_deg * DEG) ** 2 * np.eye(3)
    QWV = np.zeros((nx + 3, nx + 3))
    QWV[:nx, :nx] = Qn_d / Ts
    QWV[nx:, nx:] = Rn_d * Ts
    y_op = np.asarray(Y_OP_DEG) * DEG
    return design_lqg(A, B, C, np.zeros((3, 4)), QXU, QWV, QI, Ts, dof=dof, estimator=estimator,
                      continuous=True, continuous_weights=True, u_op=u_op, y_op=y_op)


class TestbedLQGController:
    """Sampled LQG for the testbed: ``step(y_deg, ref_deg) -> [Vf, Vr, Vl, Vb]``.

    Per sample (``ym = y - y_op`` for 2-DOF, ``-(r - y)`` for 1-DOF, angles in rad)::

        current:  xh = xhat + M (ym - C xhat)           # xhat[n|n]
        delayed:  xh = xhat
        u   = sat(u_op - Kx xh - Ki xi)                  # +-Vmax
        xhat <- Ad xh + Bd (u - u_op)   (+ L (ym - C xhat) for the delayed form)
        xi   <- xi + Ts (r - y)         unless u saturated

    Parameters
    ----------
    design : LQGDesign
        From :func:`design_testbed_lqg` (any ``dof``/``estimator``).
    u_start : 4 floats
        Trim voltages of the start posture: ``u_op`` is set to them and the
        integrators start at zero, so the first command is ``u_start`` when the
        rig starts at rest on its setpoint (bumpless start).
    Vmax : float
    """

    def __init__(self, design: LQGDesign, u_start: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
                 Vmax: float = 24.0) -> None:
        self.design = design
        self.Vmax = float(Vmax)
        self.u_op = np.asarray(u_start, dtype=float).reshape(4).copy()
        # the design as lists of Python floats: the law runs in plain floats
        # (controller_fmu.plainla), so the C twin native/models/LQG.c gives the same bits
        d = design
        self._m = {k: rows(getattr(d, k)) for k in ("Ad", "Bd", "C", "Kx", "Ki", "L", "M", "Cr")}
        self._y_op = [float(v) for v in d.y_op]
        self.reset()

    def reset(self) -> None:
        d = self.design
        self.xhat = np.zeros(d.nx)
        self.xi = np.zeros(d.nr)
        self.u = [float(v) for v in self.u_op]

    def step(self, y_deg: Sequence[float], ref_deg: Sequence[float]) -> list[float]:
        d, m = self.design, self._m
        dy = [float(v) * DEG - o for v, o in zip(y_deg, self._y_op)]
        dr = [float(v) * DEG - o for v, o in zip(ref_deg, self._y_op)]
        ym = dy if d.dof == 2 else [-(a - b) for a, b in zip(dr, dy)]
        xhat = [float(v) for v in self.xhat]
        xi = [float(v) for v in self.xi]
        u_op = [float(v) for v in self.u_op]
        innov = [a - b for a, b in zip(ym, matvec(m["C"], xhat))]
        current = d.estimator == "current"
        xh = [a + b for a, b in zip(xhat, matvec(m["M"], innov))] if current else xhat
        u = [(o - a) - b for o, a, b in zip(u_op, matvec(m["Kx"], xh), matvec(m["Ki"], xi))]
        vm = self.Vmax
        saturated = any(abs(v) > vm for v in u)
        u = [vm if v > vm else (-vm if v < -vm else v) for v in u]
        du = [a - o for a, o in zip(u, u_op)]
        if current:
            xhat = [a + b for a, b in zip(matvec(m["Ad"], xh), matvec(m["Bd"], du))]
        else:
            xhat = [(a + b) + c for a, b, c in zip(matvec(m["Ad"], xhat), matvec(m["Bd"], du),
                                                   matvec(m["L"], innov))]
        self.xhat = np.array(xhat)
        if not saturated:
            e = matvec(m["Cr"], [r - y for r, y in zip(dr, dy)])
            self.xi = np.array([x + d.Ts * v for x, v in zip(xi, e)])
        self.u = u
        return list(self.u)

    def get_state(self) -> dict[str, Any]:
        return {"xhat": self.xhat.tolist(), "xi": self.xi.tolist(), "u": list(self.u),
                "u_op": self.u_op.tolist()}

    def set_state(self, s: dict[str, Any]) -> None:
        self.xhat = np.asarray(s["xhat"], dtype=float)
        self.xi = np.asarray(s["xi"], dtype=float)
        self.u = [float(v) for v in s["u"]]
        self.u_op = np.asarray(s["u_op"], dtype=float)
