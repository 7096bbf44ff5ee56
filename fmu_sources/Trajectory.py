"""Trajectory.fmu: circle or helix references for the 6-DOF quadrotor (thin shell).

Core: ``signals.trajectory.Trajectory``.
"""
from fmu_support.shell import ModelError, ShellSlave as Fmi2Slave
from signals.choices import TRAJECTORY_KINDS, choice_from_code
from signals.trajectory import Trajectory as _Trajectory, TrajectoryError

_D = _Trajectory()


class Trajectory(Fmi2Slave):
    description = ("Reference trajectory of Islam et al.'s tracking study: circle x = R cos(2 pi t / T), "
                   "y = R sin(2 pi t / T), z = z0, or helix with z = z0 + climb_rate t; constant heading. "
                   "The shape is the String 'kind' or, for hosts that set only numbers, the Integer "
                   "kind_code (1 circle, 2 helix; 0: use kind).")
    author = "quadrotor-fmus"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        r0 = _D.reference(0.0)
        for name, unit, what, v in (("x_ref", "m", "reference x", r0[0]), ("y_ref", "m", "reference y", r0[1]),
                                    ("z_ref", "m", "reference height z", r0[2]),
                                    ("psi_ref", "rad", "reference heading", r0[3])):
            self.add_output(name, unit, what, v)
        self.add_parameter("kind", None, "'circle' or 'helix'; ignored when kind_code > 0", _D.kind,
                           type="String")
        self.add_parameter("radius", "m", "radius", _D.radius, lo=0.0)
        self.add_parameter("period", "s", "time of one revolution", _D.period, lo=1e-6)
        self.add_parameter("z0", "m", "height at t = 0", _D.z0)
        self.add_parameter("climb_rate", "m/s", "climb rate of the helix (ignored for the circle)",
                           _D.climb_rate)
        self.add_parameter("psi", "rad", "constant heading", _D.psi)
        self.add_parameter("kind_code", None, "the shape as a number, for hosts without String parameters: "
                           "0 (default): use the String kind; 1: circle, 2: helix (kind is then ignored)", 0,
                           type="Integer", lo=0, hi=len(TRAJECTORY_KINDS))
        self.traj = None

    def initialize(self):
        try:
            kind = choice_from_code("kind_code", self.kind_code, TRAJECTORY_KINDS, "kind")
        except ValueError as e:
            raise ModelError(str(e)) from None
        try:
            self.traj = _Trajectory(self.kind if kind is None else kind, self.radius, self.period, self.z0,
                                    self.climb_rate, self.psi)
        except TrajectoryError as e:
            raise ModelError(f"parameters: {e}") from None
        self._publish(self.start_time)

    def _publish(self, t):
        self.x_ref, self.y_ref, self.z_ref, self.psi_ref = self.traj.reference(t)

    def step(self, t, h):
        if self.traj is None:
            raise ModelError("not initialised (parameters were invalid)")
        self._publish(t + h)
