"""MIMO RBF-ARX model-based global LQR of Wu et al. 2013, section 4 (eq. 24-31).

Every sample t the controller

1. takes the setpoint as the steady output ``Ys`` and the model's steady
   input for it, ``Us`` (eq. 25 at ``w_s = [pitch_ref, roll_ref]``,
   :meth:`sysid.rbfarx.RbfArxModel.steady_state`, minimum norm; cached per
   setpoint);
2. freezes the RBF-ARX model at the newest model index ``w = [pitch(t),
   roll(t)]`` -- the ``w(t-1)`` of eq. (24) for the prediction of ``Y(t+1)``,
   the first output its command can still act on -- giving the local ARX
   ``C(w), A_k(w), B_k(w)`` (eq. 26);
3. builds the incremental state space with integral states (eq. 27,
   :func:`sysid.statespace.incremental_state_space`) and solves the DARE
   (eq. 22) warm-started from the previous sample's solution
   (:class:`controller_fmu.lqr.DareSolver`: Newton-Kleinman from the previous
   P, falling back to ``scipy.linalg.solve_discrete_are``);
4. applies ``U = Us - K X`` (eq. 29-31), X rebuilt from the last measured
   outputs and applied inputs; the paper folds ``dC(w) = C(w) - C(w_s)`` into
   the output states (``x1 = Y - Ys - dC``), which this controller does
   (``fold_dc=True``); the integral states sum ``x1`` and freeze while the
   command saturates.

Q and R as for the gain-scheduled controller (same units, same defaults), so
the two identified-model controllers are compared at equal weights.

numpy/scipy only at run time (this module runs inside RBFARXLQR.fmu).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from controller_fmu.lqr import DareSolver
from sysid.rbfarx import RbfArxModel

from .gain_scheduled_arx import (DEFAULT_REF_TAU, DEFAULT_Q_I, DEFAULT_Q_Y, DEFAULT_R, IncrementalLQRCore,
                                 ModelResourceError, design_dict, malformed_design, weights)


@dataclass(frozen=True)
class RbfArxLqrDesign:
    """The identified RBF-ARX model and the LQR weights (the FMU's resource, JSON)."""

    model: RbfArxModel
    q_y: tuple[float, ...] = DEFAULT_Q_Y
    q_i: tuple[float, ...] = DEFAULT_Q_I
    r: tuple[float, ...] = DEFAULT_R
    Ts: float = 0.1
    Vmax: float = 24.0
    ref_tau: float = DEFAULT_REF_TAU
    fold_dc: bool = True
    metadata: dict = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps({"kind": "RbfArxLqrDesign", "model": self.model.to_dict(), "q_y": list(self.q_y),
                           "q_i": list(self.q_i), "r": list(self.r), "Ts": self.Ts, "Vmax": self.Vmax, "ref_tau": self.ref_tau,
                           "fold_dc": self.fold_dc, "metadata": self.metadata})

    @classmethod
    def from_json(cls, text: str) -> "RbfArxLqrDesign":
        """Parse and check (raises :class:`ModelResourceError` saying what is wrong)."""
        d = design_dict(text, "RbfArxLqrDesign", "an RbfArxLqrDesign")
        with malformed_design():
            m = RbfArxModel.from_dict(d["model"])
            des = cls(m, tuple(d["q_y"]), tuple(d["q_i"]), tuple(d["r"]), float(d["Ts"]), float(d["Vmax"]),
                      float(d.get("ref_tau", DEFAULT_REF_TAU)), bool(d.get("fold_dc", True)),
                      dict(d.get("metadata", {})))
        bad = [k for k in ("Z_Y", "lam_Y", "Z_U", "lam_U", "Cw", "Aw", "Bw")
               if not np.all(np.isfinite(getattr(m, k)))]
        if bad:
            raise ModelResourceError(f"model arrays with non-finite values: {', '.join(bad)}")
        return des


class RbfArxLQRController(IncrementalLQRCore):
    """Sampled RBF-ARX global LQR: ``step(y_deg, ref_deg) -> [Vf, Vr, Vl, Vb]``."""

    def __init__(self, design: RbfArxLqrDesign, u_start: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> None:
        self._use_design(design, design.model.n)
        self.model = design.model
        self.Q, self.R = weights(self.n, design.q_y, design.q_i, design.r)
        self.solver = DareSolver(self.Q, self.R)
        self.reset(u_start)

    def reset(self, u_start: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> None:
        self.solver.reset()
        self.K = None
        self._reset_history(u_start)

    def get_state(self) -> dict[str, Any]:
        P = self.solver.P
        return {"P": None if P is None else P.tolist(), "K": None if self.K is None else self.K.tolist(),
                **self._history_state()}

    def set_state(self, s: dict[str, Any]) -> None:
        self.solver.P = None if s["P"] is None else np.asarray(s["P"], dtype=float)
        self.K = None if s["K"] is None else np.asarray(s["K"], dtype=float)
        self._restore_history(s)

    def steady(self, ref: Sequence[float]):
        key = tuple(float(v) for v in ref)

        def compute():
            Us, _, loc = self.model.steady_state(np.asarray(key), atol=1e-6)
            return Us, loc.C

        return self._cached_steady(key, compute)

    def step(self, y_deg: Sequence[float], ref_deg: Sequence[float]) -> list[float]:
        self._push_y(y_deg)
        ref_deg = self._filter_ref(ref_deg)
        Us, C_s = self.steady(ref_deg)
        w = [float(y_deg[i]) for i in self.model.w_index]
        loc = self.model.local(w)
        ss = loc.state_space()
        self.K, _ = self.solver.solve(ss.A, ss.B)
        offset = (loc.C - C_s) if self.design.fold_dc else None
        return self._apply(loc.A, loc.B, loc.nk, self.K, Us, ref_deg, offset)
