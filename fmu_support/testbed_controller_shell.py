"""Common FMU shell of every testbed controller (docs/design.md section 4).

Inputs ``pitch, roll, yaw, pitch_ref, roll_ref, yaw_ref`` [deg], outputs
``Vf, Vr, Vl, Vb`` [V]. The controller samples its inputs in ``doStep`` every
``Ts`` seconds of simulation time and holds its output until the next sample:
it has no direct feedthrough, so under Gauss-Seidel (plant stepped first) the
loop has no artificial delay and under Jacobi it has one communication step.

A concrete FMU script subclasses :class:`TestbedControllerShell` and
implements :meth:`make_controller`, returning an object with
``step(y, ref) -> u``, ``u``, ``get_state()`` and ``set_state()``.
"""
from __future__ import annotations

import math
from abc import abstractmethod
from typing import Any

from fmu_support.shell import ModelError, ShellSlave, read_resource_text, samples_in_step

ANGLE_ABSURD = 360.0  # |angle| beyond this [deg] is a bad input
EPS_T = 1e-9


class TestbedControllerShell(ShellSlave):
    """Base of PhysicalLQR, GainScheduledARX, RBFARXLQR and LQG FMUs."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        for name in ("pitch", "roll", "yaw"):
            self.add_input(name, "deg", f"measured {name} angle (encoder degrees)", 0.0,
                           lo=-ANGLE_ABSURD, hi=ANGLE_ABSURD)
        for name, z in (("pitch_ref", 22.0), ("roll_ref", 20.0), ("yaw_ref", 0.0)):
            self.add_input(name, "deg", f"setpoint of {name[:-4]} (encoder degrees)", z,
                           lo=-ANGLE_ABSURD, hi=ANGLE_ABSURD)
        for name in ("Vf", "Vr", "Vl", "Vb"):
            self.add_output(name, "V", f"command voltage of motor {name[1:]}", 0.0)
        for name in ("Vf", "Vr", "Vl", "Vb"):
            self.add_parameter("u_start_" + name, "V", f"{name} at the start: integrators start at the "
                               "trim voltages of the start posture (bumpless start); 0 = paper's Us = 0", 0.0)
        self.controller = None
        self.Ts = 0.1
        self.next_sample = 0.0
        self.n_samples = 0

    @abstractmethod
    def make_controller(self, u_start: tuple[float, float, float, float]) -> tuple[Any, float]:
        """Return ``(controller, Ts)`` for the start voltages ``u_start``."""

    def read_resource(self, name: str) -> str:
        try:
            return read_resource_text(self.resources, name)
        except OSError as e:
            raise ModelError(f"cannot read resource {name!r} of {self.modelName}: {e}") from None

    def initialize(self) -> None:
        u0 = (self.u_start_Vf, self.u_start_Vr, self.u_start_Vl, self.u_start_Vb)
        self.controller, self.Ts = self.make_controller(u0)
        self.n_samples = 0
        self.next_sample = self.start_time
        self._publish()

    def _publish(self) -> None:
        self.Vf, self.Vr, self.Vl, self.Vb = self.controller.u

    def step(self, t: float, h: float) -> None:
        if self.controller is None:
            raise ModelError("controller not initialised (initialization failed earlier)")
        n = samples_in_step(h, self.Ts, EPS_T)
        if n == 1:
            self._sample_step(t, h)
            return
        for j in range(n):  # n samples on the inputs held over the step
            self._sample_step(t + j * (h / n), h / n)

    def _sample_step(self, t: float, h: float) -> None:
        if t + EPS_T >= self.next_sample:
            u = self.controller.step((self.pitch, self.roll, self.yaw),
                                     (self.pitch_ref, self.roll_ref, self.yaw_ref))
            if not all(math.isfinite(v) for v in u):
                raise ModelError(f"control law returned a non-finite command {u!r}")
            # next sample on the grid start + k Ts (never accumulated), after this step's start
            self.n_samples = max(self.n_samples + 1,
                                 math.ceil((t + h - self.start_time) / self.Ts - 1e-9))
            self.next_sample = self.start_time + self.n_samples * self.Ts
            self._publish()

    def core_state(self) -> dict[str, Any]:
        if self.controller is None:
            return {}
        return {"controller": self.controller.get_state(), "n_samples": self.n_samples}

    def restore_core_state(self, state: dict[str, Any]) -> None:
        if state and self.controller is not None:
            self.controller.set_state(state["controller"])
            self.n_samples = int(state["n_samples"])
            self.next_sample = self.start_time + self.n_samples * self.Ts
