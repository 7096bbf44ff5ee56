"""Step rejection and error control (see :mod:`cosim.master`): saving and
restoring every FMU's state (fmi2GetFMUstate / fmi2SetFMUstate) with the
output buffer, the recursive halving of a discarded step
(``on_discard="retry"``), and step-doubling error control
(:class:`StepControl`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from fmpy.fmi1 import FMICallException

from .failures import _Terminated
from .ports import real_output_slots
from .results import StepRejection

@dataclass(frozen=True)
class StepControl:
    """Error-controlled step size by step doubling (see module docstring).

    Parameters
    ----------
    atol, rtol : float
        Absolute and relative tolerance on every Real output.
    max_halvings : int
        Smallest step ``h / 2**max_halvings``.
    max_doublings : int
        Largest step ``h * 2**max_doublings``.
    """

    atol: float = 1e-6
    rtol: float = 1e-6
    max_halvings: int = 10
    max_doublings: int = 0

    def __post_init__(self) -> None:
        if not (self.atol >= 0 and self.rtol >= 0 and self.atol + self.rtol > 0):
            raise ValueError(f"StepControl needs atol, rtol >= 0 and not both 0, not {self.atol!r}, {self.rtol!r}")
        if self.max_halvings < 1 or self.max_doublings < 0:
            raise ValueError("StepControl needs max_halvings >= 1 and max_doublings >= 0")


class Rollback:
    """Mixin of :class:`~cosim.master.Simulation`: save/restore, rejection, step doubling."""

    def _save(self, depth: int) -> None:
        """fmi2GetFMUstate of every instance into slot ``depth`` (and the output buffer)."""
        t = self.time
        while len(self._saved_buf) <= depth:
            self._saved_buf.append(None)
        self._saved_buf[depth] = self._buf.copy()
        for inst in self._instances:
            while len(inst.states) <= depth:
                inst.states.append(None)
            old = inst.states[depth]
            self._mark(inst, "fmi2GetFMUstate", t)
            try:
                if old is not None:
                    inst.states[depth] = None
                    inst.free_state(old)
                inst.states[depth] = inst.get_state()
            except FMICallException as exc:
                self._fail(inst, exc.function, exc.status, t, str(exc))

    def _restore(self, depth: int, t: float) -> None:
        for inst in self._instances:
            self._mark(inst, "fmi2SetFMUstate", t)
            try:
                inst.set_state(inst.states[depth])
            except FMICallException as exc:
                self._fail(inst, exc.function, exc.status, t, str(exc))
        self._buf[:] = self._saved_buf[depth]

    def _advance(self, t0: float, h: float, n: int, size: int, depth: int) -> None:
        """Step from ``t0 + n h`` by ``size h`` (h here: the finest unit), halving on a discard."""
        t, H = t0 + n * h, size * h
        if self.on_discard == "retry":
            self._save(depth)
        culprit = self._attempt(t, H)
        if culprit is None:
            return
        if self.on_discard != "retry" or depth >= self.max_halvings or size < 2:
            self._fail(culprit, "fmi2DoStep", 2, t,
                       f"returned fmi2Discard" + (f" (still at h = {H:.9g} after {depth} halvings)" if depth else ""))
        self._restore(depth, t)
        self._rejections.append(StepRejection(time=t, step=H, component=culprit.name, reason="fmi2Discard"))
        half = size // 2
        self._advance(t0, h, n, half, depth + 1)
        self._advance(t0, h, n + half, size - half, depth + 1)

    def _run_controlled(self) -> None:
        """Step-doubling error control from the current time to the stop time."""
        sc = self.step_control
        u = self.step_size / 2 ** sc.max_halvings  # finest step
        t0 = self.start_time
        n = self._k * 2 ** sc.max_halvings
        n_stop = self.n_steps * 2 ** sc.max_halvings
        size_max = 2 ** (sc.max_halvings + sc.max_doublings)
        size = 2 ** sc.max_halvings
        real = real_output_slots(self._instances)
        buf = self._buf
        while n < n_stop:
            size = min(size, n_stop - n)
            t, H = t0 + n * u, size * u
            if size < 2:
                culprit = self._rejections[-1].component if self._rejections else None
                self._fail(self._by_name.get(culprit, self._ordered[0]), "fmi2DoStep", None, t,
                           f"step size control: no step down to h = {H:.3g} meets atol = {sc.atol:g}, "
                           f"rtol = {sc.rtol:g}")
            self._save(0)
            err = math.inf
            culprit = self._attempt(t, H)
            who = culprit.name if culprit is not None else None
            if culprit is None:
                y1 = buf[real]
                self._restore(0, t)
                half = size // 2
                c2 = self._attempt(t, half * u)
                if c2 is None:
                    mid = buf.copy()
                    c2 = self._attempt(t + half * u, (size - half) * u)
                if c2 is None:
                    y2 = buf[real]
                    scale = sc.atol + sc.rtol * np.maximum(np.abs(y1), np.abs(y2))
                    err = float(np.max(np.abs(y2 - y1) / scale, initial=0.0))
                else:
                    who = c2.name
            if err <= 1.0:
                self._record_row(mid, t + half * u)
                self._record_row(buf, t + H)
                n += size
                if self._term_request is not None:
                    self._k = n // 2 ** sc.max_halvings
                    raise _Terminated(self._term_request[0], t + H, self._term_request[3])
                if err <= 0.125 and 2 * size <= size_max:
                    size *= 2  # local error ~ H^2: doubling keeps err <= 0.5
                continue
            self._restore(0, t)
            reason = "fmi2Discard" if who is not None else f"error estimate {err:.3g} > 1"
            self._rejections.append(StepRejection(time=t, step=H, component=who, reason=reason))
            size //= 2
        self._k = self.n_steps
