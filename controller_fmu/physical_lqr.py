"""Physical-model LQR of Wu et al. 2013, section 2: design and sampled runtime core.

Design (build time, :func:`controller_fmu.lqr.lqr`): continuous LQR on the physical model of
eq. (9)-(10), ``dU = -K x`` minimising eq. (11). Runtime (numpy only, inside
the FMU): sampled at ``Ts``; the state is rebuilt from measured angles only:
error ``e = y - ref``, rate by the backward difference of the measured angle
(optionally low-pass filtered), integral by the forward-Euler sum of ``e``.

Choice of Q and R
-----------------
Angles in rad, voltages in V. Per axis ``Q = diag(q_e, q_rate, q_int)`` and
``R = r I``. The weights put the slowest closed-loop poles of the nominal
model near 0.5-0.9 rad/s and the fastest at 2.7 rad/s, below the about
3 rad/s limit: sample hold,
the backward-difference rate and the rotor lag add about 0.18 s of effective
delay on the real (truth) plant, and faster designs limit-cycle into the
stops (docs/design.md section 2). The integral weight is what removes the trim
voltages the physical model does not know about (Us = 0): gravity, pivot
offset and the yaw rotor's reaction-torque trim.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from typing import Any, Sequence

import numpy as np

from plant_model.params import NominalParams

from .plainla import lstsq, matvec

DEG = math.pi / 180.0

#: Default weights (SI units), see module docstring.
DEFAULT_Q = (200.0, 12.0, 150.0,  # pitch: error, rate, integral
             200.0, 12.0, 150.0,  # roll
             150.0, 60.0, 30.0)   # yaw: more rate weight, the yaw rotor's gain halves below trim
DEFAULT_R = (1.0, 1.0, 1.0, 1.0)


@dataclass(frozen=True)
class PhysicalLQRDesign:
    """Everything the runtime controller needs; JSON round trip for FMU resources."""

    K: tuple[tuple[float, ...], ...]  # (4, 9) state feedback, dU = -K x
    Q: tuple[float, ...]
    R: tuple[float, ...]
    Ts: float
    Vmax: float
    rate_filter_tau: float  # first-order filter on the finite-difference rate [s] (0 = off)
    nominal: dict[str, float]
    closed_loop_poles: tuple[tuple[float, float], ...]  # (re, im) of the continuous design

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=1)

    @classmethod
    def from_json(cls, text: str) -> "PhysicalLQRDesign":
        d = json.loads(text)
        return cls(K=tuple(tuple(float(v) for v in row) for row in d["K"]),
                   Q=tuple(d["Q"]), R=tuple(d["R"]), Ts=float(d["Ts"]), Vmax=float(d["Vmax"]),
                   rate_filter_tau=float(d["rate_filter_tau"]), nominal=dict(d["nominal"]),
                   closed_loop_poles=tuple(tuple(p) for p in d["closed_loop_poles"]))


def design_physical_lqr(nominal: NominalParams | None = None, Q: Sequence[float] = DEFAULT_Q,
                        R: Sequence[float] = DEFAULT_R, Ts: float = 0.1,
                        rate_filter_tau: float = 0.0) -> PhysicalLQRDesign:
    """Continuous LQR on the physical model (:func:`controller_fmu.lqr.lqr`)."""
    from .lqr import lqr
    from .physical_model import physical_model

    n = nominal or NominalParams()
    A, B, _ = physical_model(n)
    K, _ = lqr(A, B, np.diag(Q), np.diag(R))
    # the CARE solution's last bits depend on the BLAS kernel (about 1e-15 relative, and noise
    # of 1e-15 in the structural zeros): on a grid of 2**-30 the gains are the same on every
    # machine, so are the identification experiments that this controller runs (issue 19)
    K = np.round(K * 2.0 ** 30) / 2.0 ** 30
    E = np.linalg.eigvals(A - B @ K)
    poles = tuple((float(p.real), float(p.imag)) for p in sorted(np.asarray(E), key=lambda z: (z.real, z.imag)))
    return PhysicalLQRDesign(K=tuple(tuple(float(v) for v in row) for row in K), Q=tuple(map(float, Q)),
                             R=tuple(map(float, R)), Ts=float(Ts), Vmax=n.Vmax,
                             rate_filter_tau=float(rate_filter_tau), nominal=asdict(n),
                             closed_loop_poles=poles)


class PhysicalLQRController:
    """Sampled physical-model LQR: ``U = Us + dU``, ``dU = -K x``, ``Us = 0``.

    ``step(y, ref)`` is called once per sample with the measured angles and
    the setpoints in encoder degrees and returns ``[Vf, Vr, Vl, Vb]`` [V],
    saturated at ``Vmax``. Integrators freeze while the command saturates
    (conditional integration, so a long saturation does not wind them up).
    """

    def __init__(self, design: PhysicalLQRDesign, u_start: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> None:
        self.design = design
        self._K = [list(row) for row in design.K]
        self.reset(u_start)

    def reset(self, u_start: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> None:
        """Reset; integrators start where their share of ``-K x`` best matches ``u_start``.

        ``u_start`` are the voltages the rig needs at the start posture
        (bumpless start, docs/design.md section 2: otherwise yaw drifts for
        seconds while its integrator winds up to the reaction-torque trim).
        The default 0 is the paper's ``Us = 0``.
        """
        self.y_prev: list[float] | None = None
        self.rate = [0.0, 0.0, 0.0]
        # least squares in plain floats (controller_fmu.plainla), so the C twin
        # native/models/PhysicalLQR.c gives the same bits
        Ki = [[-row[2], -row[5], -row[8]] for row in self._K]
        self.z = lstsq(Ki, [float(v) for v in u_start])
        self.u = matvec(Ki, self.z)

    def get_state(self) -> dict[str, Any]:
        return {"y_prev": self.y_prev, "rate": list(self.rate), "z": list(self.z), "u": list(self.u)}

    def set_state(self, s: dict[str, Any]) -> None:
        self.y_prev = None if s["y_prev"] is None else [float(v) for v in s["y_prev"]]
        self.rate = [float(v) for v in s["rate"]]
        self.z = [float(v) for v in s["z"]]
        self.u = [float(v) for v in s["u"]]

    def step(self, y_deg: Sequence[float], ref_deg: Sequence[float]) -> list[float]:
        d = self.design
        Ts = d.Ts
        y = [float(v) * DEG for v in y_deg]
        e = [y[i] - float(ref_deg[i]) * DEG for i in range(3)]
        if self.y_prev is None:
            raw = [0.0, 0.0, 0.0]
        else:
            raw = [(y[i] - self.y_prev[i]) / Ts for i in range(3)]
        if d.rate_filter_tau > 0.0:
            a = math.exp(-Ts / d.rate_filter_tau)
            self.rate = [a * r + (1.0 - a) * w for r, w in zip(self.rate, raw)]
        else:
            self.rate = raw
        x = [e[0], self.rate[0], self.z[0], e[1], self.rate[1], self.z[1], e[2], self.rate[2], self.z[2]]
        u = [-sum(k * xi for k, xi in zip(row, x)) for row in self._K]
        vm = d.Vmax
        saturated = any(abs(v) > vm for v in u)
        u = [vm if v > vm else (-vm if v < -vm else v) for v in u]
        if not saturated:
            self.z = [self.z[i] + Ts * e[i] for i in range(3)]
        self.y_prev = y
        self.u = u
        return u
