"""Common FMU shell of the 6-DOF controllers (Quad6LQR, Quad6LQG).

Inputs ``<state>_meas`` (the 12 measured states of
:data:`plant_model.quadrotor6dof.STATE_NAMES`) and ``x_ref, y_ref, z_ref, psi_ref``,
outputs ``U1`` [N] and ``U2, U3, U4`` [N m].  The control law is sampled in
``doStep`` every ``Ts`` seconds and held (no direct feedthrough) by
:class:`controller_fmu.quad6.SampledController`.

A concrete FMU script subclasses :class:`Quad6ControllerShell`, declares its own
parameters after ``super().__init__(**kwargs)`` and implements :meth:`make_law`,
returning ``(law, Ts, u_start)``.  This module runs inside the FMU: numpy only.
"""
from __future__ import annotations

from abc import abstractmethod
from typing import Any, Sequence

from controller_fmu.quad6 import REF_NAMES, SampledController
from plant_model.quadrotor6dof import STATE_NAMES, STATE_UNITS

from fmu_support.shell import ModelError, ShellSlave, read_resource_json, samples_in_step

EPS_T = 1e-9


class Quad6ControllerShell(ShellSlave):
    """Base of the Quad6LQR and Quad6LQG FMUs."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        for name in STATE_NAMES:
            self.add_input(name + "_meas", STATE_UNITS[name], f"measured {name}", 1.0 if name == "z" else 0.0,
                           lo=-1e6, hi=1e6)
        for name in REF_NAMES:
            self.add_input(name, "rad" if name == "psi_ref" else "m", f"reference {name[:-4]}",
                           1.0 if name == "z_ref" else 0.0, lo=-1e6, hi=1e6)
        self.add_output("U1", "N", "total thrust command", 0.0)
        for name, axis in (("U2", "roll"), ("U3", "pitch"), ("U4", "yaw")):
            self.add_output(name, "N.m", f"{axis} moment command", 0.0)
        self.sampled: SampledController | None = None

    @abstractmethod
    def make_law(self) -> tuple[Any, float, Sequence[float]]:
        """Return ``(law, Ts, u_start)``: the control law, its sample period and the trim output."""

    def read_design(self, name: str, what: str = "design") -> Any:
        """The JSON resource ``name``; a missing or unreadable file is a `ModelError`."""
        try:
            return read_resource_json(self.resources, name)
        except OSError as e:
            raise ModelError(f"cannot read the {what}: {e}") from None

    def initialize(self) -> None:
        law, Ts, u0 = self.make_law()
        self.sampled = SampledController(law, Ts, u0, self.start_time)
        self._publish()

    def _publish(self) -> None:
        self.U1, self.U2, self.U3, self.U4 = (float(v) for v in self.sampled.u)

    def step(self, t: float, h: float) -> None:
        if self.sampled is None:
            raise ModelError("controller not initialised (initialization failed earlier)")
        n = samples_in_step(h, self.sampled.Ts, EPS_T)
        y = [getattr(self, name + "_meas") for name in STATE_NAMES]
        r = [getattr(self, name) for name in REF_NAMES]
        try:
            for j in range(n):  # n samples on the inputs held over the step
                self.sampled.sample(t + j * (h / n), y, r)
        except ArithmeticError as e:
            raise ModelError(str(e)) from None
        self._publish()

    def core_state(self) -> dict[str, Any]:
        return {} if self.sampled is None else self.sampled.get_state()

    def restore_core_state(self, state: dict[str, Any]) -> None:
        if state and self.sampled is not None:
            self.sampled.set_state(state)
