"""The variables a plant FMU adds for Model Exchange (native flavours only).

Model Exchange needs the continuous states, their derivatives and (FMI 3.0) the event
indicators as variables of their own; the pythonfmu twin (Co-Simulation only) has none of
them. ``me_variables(name, twin)`` returns them, with value references above the twin's,
for ``build_native_fmu(..., model_exchange=True)``; the model's ``ModelData`` holds the
fields they name (``NativeVar.field``). ``None`` for a model without Model Exchange.
"""
from __future__ import annotations

from typing import Sequence

from fmu_support.native_build import NativeVar

__all__ = ["me_variables", "ME_MODELS"]

# (state name, field, unit, derivative unit, description)
_TESTBED_STATES = (
    ("pitch_angle", "x[0]", "rad", "rad/s", "pitch angle from the horizontal posture (continuous state)"),
    ("roll_angle", "x[1]", "rad", "rad/s", "roll angle from the horizontal posture (continuous state)"),
    ("yaw_angle", "x[2]", "rad", "rad/s", "yaw angle (continuous state)"),
    ("pitch_rate", "x[3]", "rad/s", "rad/s2", "pitch rate (continuous state)"),
    ("roll_rate", "x[4]", "rad/s", "rad/s2", "roll rate (continuous state)"),
    ("yaw_rate", "x[5]", "rad/s", "rad/s2", "yaw rate (continuous state)"),
    ("F_f", "x[6]", "N", "N/s", "front rotor thrust (continuous state, first-order lag)"),
    ("F_r", "x[7]", "N", "N/s", "right rotor thrust (continuous state, first-order lag)"),
    ("F_l", "x[8]", "N", "N/s", "left rotor thrust (continuous state, first-order lag)"),
    ("F_b", "x[9]", "N", "N/s", "back (yaw) rotor thrust (continuous state, first-order lag)"),
)
_TESTBED_INDICATORS = tuple(
    (f"z_{axis}_{side}", f"z[{2 * i + k}]",
     f"event indicator of the {side} stop of {axis}: while free, the distance to the stop (positive "
     f"inside); while resting on it, its reaction torque, signed positive while resting is valid; 1 "
     f"while resting on the other stop")
    for i, axis in enumerate(("pitch", "roll", "yaw")) for k, side in enumerate(("lower", "upper")))

_QUAD6_STATES = (("x", "m"), ("y", "m"), ("z", "m"), ("xdot", "m/s"), ("ydot", "m/s"), ("zdot", "m/s"),
                 ("phi", "rad"), ("theta", "rad"), ("psi", "rad"), ("p", "rad/s"), ("q", "rad/s"),
                 ("r", "rad/s"))
_DER_UNIT = {"m": "m/s", "m/s": "m/s2", "rad": "rad/s", "rad/s": "rad/s2"}
_QUAD6_INDICATORS = (
    ("z_floor_margin", "zi[0]", "event indicator: z - z_floor (the crash at the floor)"),
    ("phi_tilt_margin", "zi[1]", "event indicator: max_tilt - |phi| (the crash by overturning)"),
    ("theta_tilt_margin", "zi[2]", "event indicator: max_tilt - |theta| (the crash by overturning)"),
)


def _testbed(vr: int) -> list[NativeVar]:
    out = [NativeVar("noise_period", vr, "Real", "parameter", "fixed",
                     "Model Exchange only: period of the zero-order-hold grid on which sensor noise and "
                     "turbulence are drawn (time events at start + k noise_period); Co-Simulation draws at "
                     "every communication point, so CS stepped with h = noise_period draws the same samples",
                     start=0.1, unit="s", lo=1e-6, hi=1e6)]
    vr += 1
    for name, fld, unit, dunit, what in _TESTBED_STATES:
        out.append(NativeVar(name, vr, "Real", "local", "continuous", what, start=0.0, unit=unit,
                             initial="approx", field=fld))
        out.append(NativeVar(f"der({name})", vr + 1, "Real", "local", "continuous", f"time derivative of {name}",
                             unit=dunit, initial="calculated", field="d" + fld, derivative_of=name))
        vr += 2
    for name, fld, what in _TESTBED_INDICATORS:
        out.append(NativeVar(name, vr, "Real", "local", "continuous", what, initial="calculated", field=fld,
                             event_indicator=True))
        vr += 1
    return out


def _quad6(vr: int) -> list[NativeVar]:
    out = [NativeVar("noise_period", vr, "Real", "parameter", "fixed",
                     "Model Exchange only: period of the zero-order-hold grid on which the sensor noise is "
                     "drawn (time events at start + k noise_period); Co-Simulation draws at every "
                     "communication point, so CS stepped with h = noise_period draws the same samples",
                     start=0.01, unit="s", lo=1e-6, hi=1e6)]
    vr += 1
    for i, (name, unit) in enumerate(_QUAD6_STATES):
        out.append(NativeVar(f"der({name})", vr, "Real", "local", "continuous", f"time derivative of {name}",
                             unit=_DER_UNIT[unit], initial="calculated", field=f"dxs[{i}]", derivative_of=name))
        vr += 1
    for name, fld, what in _QUAD6_INDICATORS:
        out.append(NativeVar(name, vr, "Real", "local", "continuous", what, initial="calculated", field=fld,
                             event_indicator=True))
        vr += 1
    return out


ME_MODELS = {"QuadrotorTestbed": _testbed, "Quadrotor6DOF": _quad6}


def me_variables(name: str, twin: Sequence[NativeVar]) -> list[NativeVar] | None:
    """The Model Exchange variables of FMU ``name`` (value references above ``twin``'s), or None."""
    make = ME_MODELS.get(name)
    if make is None:
        return None
    return make(max(v.vr for v in twin) + 1)
