"""Reference trajectories of Islam et al.'s tracking study: circle and helix.

Runtime code (standard library only): it runs inside ``Trajectory.fmu`` and in
the controllers' in-process study.

``x = radius cos(w t)``, ``y = radius sin(w t)``, ``z = z0 + climb_rate t`` (helix)
or ``z0`` (circle), ``psi = psi`` (constant heading), ``w = 2 pi / period``; outputs
``[x_ref, y_ref, z_ref, psi_ref]`` in m, m, m, rad.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

KINDS = ("circle", "helix")
REF_NAMES = ("x_ref", "y_ref", "z_ref", "psi_ref")


class TrajectoryError(ValueError):
    """An impossible trajectory parameter (names it and says why)."""


@dataclass(frozen=True)
class Trajectory:
    """Circle or helix about the z axis with a constant heading.

    Attributes
    ----------
    kind : {"circle", "helix"}
    radius : float
        Radius [m] (>= 0; 0 gives a hover at ``(0, 0, z0)``).
    period : float
        Time of one revolution [s] (> 0).
    z0 : float
        Height at t = 0 [m].
    climb_rate : float
        Climb rate of the helix [m/s] (ignored for the circle).
    psi : float
        Heading [rad].
    """

    kind: str = "circle"
    radius: float = 1.0
    period: float = 20.0
    z0: float = 1.0
    climb_rate: float = 0.1
    psi: float = 0.0

    def __post_init__(self) -> None:
        problems = []
        if self.kind not in KINDS:
            problems.append(f"kind must be one of {KINDS}, got {self.kind!r}")
        for name in ("radius", "period", "z0", "climb_rate", "psi"):
            if not math.isfinite(getattr(self, name)):
                problems.append(f"{name} must be finite, got {getattr(self, name)!r}")
        if self.radius < 0.0:
            problems.append(f"radius must be >= 0, got {self.radius!r}")
        if not self.period > 0.0:
            problems.append(f"period must be > 0, got {self.period!r}")
        if problems:
            raise TrajectoryError("; ".join(problems))

    def reference(self, t: float) -> list[float]:
        """``[x_ref, y_ref, z_ref, psi_ref]`` at time ``t`` [s]."""
        w = 2.0 * math.pi / self.period
        z = self.z0 + (self.climb_rate * t if self.kind == "helix" else 0.0)
        return [self.radius * math.cos(w * t), self.radius * math.sin(w * t), z, self.psi]

    def scales(self, t_end: float) -> list[float]:
        """Normaliser per axis x, y, z of the RMSE in percent (docs/design.md section 6).

        ``x, y``: the trajectory's amplitude ``radius``.  ``z`` (constant or a ramp,
        no amplitude): the peak ``|z_ref|`` over ``[0, t_end]`` (``|z0|`` for the circle).
        """
        zmax = abs(self.z0) + (abs(self.climb_rate) * t_end if self.kind == "helix" else 0.0)
        return [self.radius, self.radius, zmax]
