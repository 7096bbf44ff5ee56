"""MbBall: the bouncing ball of the state-event case (declaration and build only).

A ball dropped from ``h0`` (at rest) under gravity ``g`` onto a floor at h = 0 with
restitution ``e``; it comes to rest for good at the impact whose rebound speed would be
below ``v_min`` (no Zeno chattering). One FMU offers Model Exchange (states h, v; one event
indicator z_floor: h while falling, the apex height h + v^2/(2 g) while rising, so that an
integrator's error in h near the floor cannot fake an impact; the impact is the state event
z_floor = h = 0) and Co-Simulation (exact: every impact inside a step at its exact time).
Closed form, with v1 = sqrt(2 g h0)::

    t_1 = sqrt(2 h0 / g),   t_{k+1} = t_k + 2 e^k v1 / g,
    h(t) = e^k v1 s - g s^2 / 2  for s = t - t_k in [0, t_{k+1} - t_k]  (k >= 1)

until the first k with e^k v1 < v_min, where it rests at h = 0.
"""
from __future__ import annotations

from pathlib import Path

from fmu_support.native_build import NativeVar

HERE = Path(__file__).resolve().parent

__all__ = ["BALL_VARIABLES", "build_ball", "impact_times", "height", "HERE"]

BALL_VARIABLES: list[NativeVar] = [
    NativeVar("h0", 0, "Real", "parameter", "fixed", "drop height (the ball starts at rest)", start=1.0, unit="m",
              lo=0.0, hi=1e6),
    NativeVar("g", 1, "Real", "parameter", "fixed", "gravitational acceleration", start=9.81, unit="m/s2",
              lo=0.0, hi=1e6),
    NativeVar("e", 2, "Real", "parameter", "fixed", "coefficient of restitution (rebound speed / impact speed)",
              start=0.5, lo=0.0, hi=1.0),
    NativeVar("v_min", 3, "Real", "parameter", "fixed",
              "the ball comes to rest at an impact whose rebound speed would be below v_min", start=1e-2,
              unit="m/s", lo=0.0, hi=1e6),
    NativeVar("h", 4, "Real", "output", "continuous", "height above the floor (continuous state)", unit="m",
              initial="calculated", depends_on=()),
    NativeVar("v", 5, "Real", "output", "continuous", "vertical velocity, up positive (continuous state)",
              unit="m/s", initial="calculated", depends_on=()),
    NativeVar("bounces", 6, "Integer", "output", "discrete", "number of rebounds so far", initial="calculated",
              depends_on=()),
    NativeVar("der(h)", 7, "Real", "local", "continuous", "time derivative of h", unit="m/s", initial="calculated",
              field="der_h", derivative_of="h"),
    NativeVar("der(v)", 8, "Real", "local", "continuous", "time derivative of v", unit="m/s2",
              initial="calculated", field="der_v", derivative_of="v"),
    NativeVar("z_floor", 9, "Real", "local", "continuous",
              "event indicator: the height h while falling (the impact is its zero crossing), the apex height "
              "h + v^2/(2 g) while rising, g while resting", initial="calculated", event_indicator=True),
    NativeVar("resting", 10, "Boolean", "local", "discrete", "the ball rests on the floor for good",
              initial="calculated"),
]


def build_ball(dest: Path, fmi_version: int = 2) -> Path:
    """Build ``dest/MbBall.fmu`` (Model Exchange and Co-Simulation, FMI ``fmi_version``)."""
    from fmu_support.native_build import build_native_fmu

    return build_native_fmu("MbBall", BALL_VARIABLES, [HERE / "MbBall.c"], Path(dest), fmi_version=fmi_version,
                            step_size=0.01, include_dirs=[HERE], model_exchange=True,
                            description="bouncing ball: Model Exchange with a state event, exact "
                                        "Co-Simulation (masterbench)")


def impact_times(h0: float = 1.0, g: float = 9.81, e: float = 0.5, v_min: float = 1e-2) -> list[float]:
    """Closed-form impact times t_1, t_2, ... up to the impact at which the ball comes to rest."""
    import math

    v1 = math.sqrt(2.0 * g * h0)
    t = [math.sqrt(2.0 * h0 / g)]
    k = 1
    while e ** k * v1 >= v_min:
        t.append(t[-1] + 2.0 * e ** k * v1 / g)
        k += 1
    return t


def height(t, h0: float = 1.0, g: float = 9.81, e: float = 0.5, v_min: float = 1e-2):
    """Closed-form h(t) (array in, array out)."""
    import math

    import numpy as np

    t = np.asarray(t, dtype=float)
    ti = impact_times(h0, g, e, v_min)
    v1 = math.sqrt(2.0 * g * h0)
    out = np.where(t < ti[0], h0 - 0.5 * g * t ** 2, 0.0)
    for k in range(1, len(ti)):
        s = t - ti[k - 1]
        inside = (t >= ti[k - 1]) & (t < ti[k])
        out = np.where(inside, e ** k * v1 * s - 0.5 * g * s ** 2, out)
    return out
