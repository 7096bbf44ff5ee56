"""Typed parameters of the 3-DOF testbed of Wu et al. 2013.

Two parameter sets live here:

* :class:`NominalParams` -- what the paper's physical model (eq. 5) believes:
  linear thrust ``F = Kfc V``, Y geometry with ``Lc = Lf/2``,
  ``La = sqrt(3)/2 Lf``, ``Lb = Lf``, and catalogue inertias.
* :class:`TestbedParams` -- the truth model: every effect that eq. (5) leaves
  out is a named parameter (docs/design.md section 2). :meth:`TestbedParams.ideal`
  switches all of them off so that the truth model reduces exactly to eq. (5).

Internal units are SI (rad, rad/s, N, N m, V, s). The plant reports angles in
degrees with the paper's encoder zero: horizontal reads pitch = 22, roll = 20,
yaw = 0 (:data:`ENCODER_ZERO_DEG`).

Calibration (why these numbers)
-------------------------------
Scale follows Quanser's 3 DOF Hover (J about 0.055-0.11 kg m^2, Kf about
0.12 N/V, lever about 0.2 m, +-24 V). The truth differs from the nominal model
the way Wu et al. describe their rig: appended equipment makes the inertias
20-30 % larger, the pivot sits 6 mm behind the geometric centre (front lever
longer, side and back levers shorter), the thrust is quadratic in rotor speed
around a 12 V bias with a soft dead zone and weaker reverse thrust, the rotors
lag by 40 ms, the centre of gravity is 11 mm below the pivot and 1-2 mm off
axis (posture-dependent gravity torque: holding pitch 42 needs about 4 V of
differential thrust), and the pivot has viscous and Coulomb friction. Three
horizontal rotors cannot cancel their reaction torques; the drag-to-thrust
ratio ``kappa`` is chosen so the yaw rotor trims at about 4 V against them.
Turbulence of 0.3 V rms (first order, 0.5 s) puts the steady-state error in
the paper's 0.2-1.0 deg range; encoder quantization (4096 counts/rev) and
0.02 deg Gaussian noise give about 0.035 deg without it.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

#: Encoder reading [deg] of the horizontal posture, for (pitch, roll, yaw).
ENCODER_ZERO_DEG = (22.0, 20.0, 0.0)
#: Operating envelope in encoder degrees, eq. (15): pitch in (2, 42), roll in (5, 35).
PITCH_ENVELOPE_DEG = (2.0, 42.0)
ROLL_ENVELOPE_DEG = (5.0, 35.0)
#: Sample period of every testbed controller [s].
TS = 0.1


@dataclass(frozen=True)
class NominalParams:
    """Values of the paper's physical model, eq. (5).

    Attributes
    ----------
    Kfc : float
        Thrust factor [N/V], ``F = Kfc V``.
    Lf : float
        Front lever [m]; ``Lc = Lf/2``, ``La = sqrt(3)/2 Lf``, ``Lb = Lf``.
    Jp, Jr, Jy : float
        Pitch, roll and yaw inertias [kg m^2].
    Vmax : float
        Command saturation [V].
    """

    Kfc: float = 0.1188
    Lf: float = 0.197
    Jp: float = 0.0552
    Jr: float = 0.0552
    Jy: float = 0.110
    Vmax: float = 24.0

    @property
    def Lc(self) -> float:
        return 0.5 * self.Lf

    @property
    def La(self) -> float:
        return 0.5 * math.sqrt(3.0) * self.Lf

    @property
    def Lb(self) -> float:
        return self.Lf


@dataclass(frozen=True)
class TestbedParams:
    """Truth-model parameters of the 3-DOF testbed (docs/design.md section 2).

    Each group below is one effect of docs/design.md section 2; setting the listed
    values to zero (or ``thrust_law="linear"``) switches that effect off.
    Angles of stops are in encoder degrees.
    """

    # 6. true inertias [kg m^2] (pitch about Y, roll about X, yaw about Z) and products
    Jp: float = 0.068
    Jr: float = 0.072
    Jy: float = 0.135
    Jxy: float = 0.002
    Jxz: float = 0.001
    Jyz: float = 0.0015
    # 6. true levers [m] (pivot 6 mm behind the geometric centre)
    Lf: float = 0.203
    Lc: float = 0.0925
    La: float = 0.1706
    Lb: float = 0.191

    # 1. thrust law of the horizontal rotors: quadratic in rotor speed
    thrust_law: str = "quadratic"  # "quadratic" or "linear" (F = kf_bias * omega)
    V_bias: float = 12.0  # bias added by the motor driver to Vf, Vr, Vl [V]
    kf_bias: float = 0.130  # thrust slope dF/dV at the bias voltage [N/V]
    v_deadzone: float = 1.0  # soft dead zone width of the motor driver [V]
    reverse_ratio: float = 0.6  # reverse thrust / forward thrust at equal speed
    # 1. yaw rotor (no bias; it trims against the reaction torques)
    kf_yaw: float = 0.105  # thrust slope of the yaw rotor at yaw_ref_voltage [N/V]
    yaw_ref_voltage: float = 4.0  # voltage at which kf_yaw is the slope [V]
    v_deadzone_yaw: float = 0.5
    Vmax: float = 24.0  # command saturation, applied to V + dV [V]

    # 2. rotor lag (first order) [s]; 0 makes thrust follow the voltage instantly
    tau_motor: float = 0.04

    # 3. centre of gravity relative to the pivot, body frame X fwd, Y, Z up [m]
    mass: float = 2.6
    cg_x: float = 0.002
    cg_y: float = -0.0015
    cg_z: float = -0.011
    g: float = 9.81

    # 4. pivot friction, per axis (pitch, roll, yaw)
    b_pitch: float = 0.010  # viscous [N m s/rad]
    b_roll: float = 0.010
    b_yaw: float = 0.015
    tc_pitch: float = 0.006  # Coulomb [N m], smoothed by tanh(rate / coulomb_width)
    tc_roll: float = 0.006
    tc_yaw: float = 0.008
    coulomb_width: float = 0.02  # [rad/s]

    # 5. reaction torques and gyroscopic coupling
    kappa: float = 0.05  # rotor drag torque / thrust of a horizontal rotor [m]
    kappa_yaw: float = 0.05  # same for the yaw rotor (acts about the pitch axis)
    spin_f: float = 1.0  # spin directions (+1 anticlockwise seen from above / behind)
    spin_r: float = -1.0
    spin_l: float = 1.0
    spin_b: float = 1.0
    h_rotor: float = 1.5e-3  # rotor angular momentum per volt of rotor speed [N m s/V]
    body_gyro: bool = True  # include -Omega x (J Omega)

    # 7. sensors
    quantization_deg: float = 360.0 / 4096.0
    noise_std_deg: float = 0.02

    # 8. mechanical stops (encoder degrees): rigid and inelastic; an axis that reaches one
    # stops dead there and rests on it while the net torque presses it into the stop
    # (plant_model/testbed.py, "Mechanical stops")
    pitch_stops_deg: tuple[float, float] = (0.0, 44.0)
    roll_stops_deg: tuple[float, float] = (3.0, 37.0)
    yaw_stops_deg: tuple[float, float] = (-90.0, 90.0)

    # 9. turbulence: first-order filtered noise on the motor voltages
    turbulence_rms: float = 0.3  # [V]
    turbulence_tau: float = 0.5  # [s]

    # integration
    max_substep: float = 0.0125  # RK4 substep bound [s] (8 per 0.1 s)

    def __post_init__(self) -> None:
        problems = []
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                problems.append(f"{f.name} = {v!r} is not finite")
        for name in ("Jp", "Jr", "Jy", "mass", "max_substep"):
            if getattr(self, name) <= 0:
                problems.append(f"{name} must be positive, got {getattr(self, name)!r}")
        for name in ("tau_motor", "turbulence_rms", "noise_std_deg", "quantization_deg",
                     "v_deadzone", "v_deadzone_yaw", "coulomb_width", "turbulence_tau"):
            if getattr(self, name) < 0:
                problems.append(f"{name} must not be negative, got {getattr(self, name)!r}")
        if self.thrust_law not in ("quadratic", "linear"):
            problems.append(f"thrust_law must be 'quadratic' or 'linear', got {ascii(self.thrust_law)}")
        for name in ("kf_bias", "kf_yaw"):  # thrust slopes: zero makes the rotor useless
            if getattr(self, name) <= 0:
                problems.append(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.reverse_ratio < 0:
            problems.append(f"reverse_ratio must not be negative, got {self.reverse_ratio!r}")
        if self.thrust_law == "quadratic":
            # kf_bias / kf_yaw are the slopes at V_bias / yaw_ref_voltage; a quadratic law has
            # zero slope at 0 V (docs/design.md section 2), so these must lie outside 0
            for name in ("V_bias", "yaw_ref_voltage"):
                if getattr(self, name) <= 0:
                    problems.append(f"{name} must be positive with thrust_law='quadratic' (the thrust "
                                    f"slope is zero at 0 V), got {getattr(self, name)!r}")
        for name in ("pitch_stops_deg", "roll_stops_deg", "yaw_stops_deg"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                problems.append(f"{name} must be (low, high) with low < high, got {(lo, hi)!r}")
        if self.Vmax <= 0:
            problems.append(f"Vmax must be positive, got {self.Vmax!r}")
        # values that would divide by zero later (derive): a soft dead zone that swallows the
        # bias (2 g(V) g'(V) = 0), and an inertia matrix that is not positive definite
        if self.thrust_law == "quadratic":
            for v_name, w_name, k_name in (("V_bias", "v_deadzone", "kf_bias"),
                                           ("yaw_ref_voltage", "v_deadzone_yaw", "kf_yaw")):
                v, w, k = getattr(self, v_name), getattr(self, w_name), getattr(self, k_name)
                if v > 0 and w >= 0 and k > 0 and math.isfinite(v) and math.isfinite(w) and math.isfinite(k):
                    den = thrust_slope_denominator(v, w)
                    if not (den > 0.0 and math.isfinite(k / den)):
                        problems.append(f"{v_name} = {v!r} with {w_name} = {w!r}: the soft dead zone leaves "
                                        f"no thrust slope at {v_name} (2 g g' = {den!r})")
        inertia = (self.Jr, self.Jp, self.Jy, self.Jxy, self.Jxz, self.Jyz)
        if all(isinstance(v, (int, float)) and math.isfinite(v) for v in inertia) and min(inertia[:3]) > 0:
            m2, det = inertia_minors(*inertia)
            if not (m2 > 0.0 and det > 0.0):
                problems.append(f"the inertia matrix is not positive definite: products Jxy = {self.Jxy!r}, "
                                f"Jxz = {self.Jxz!r}, Jyz = {self.Jyz!r} are too large for Jr, Jp, Jy")
        if problems:
            raise ValueError("invalid TestbedParams: " + "; ".join(problems))

    @classmethod
    def ideal(cls, nominal: NominalParams | None = None) -> "TestbedParams":
        """Truth model with every effect off: reduces exactly to eq. (5).

        Linear thrust with ``Kfc``, no bias, no lag, CG at the pivot, no
        friction, no reaction or gyroscopic torques, nominal inertias and
        levers, perfect sensors, stops far away, no turbulence.
        """
        n = nominal or NominalParams()
        return cls(
            Jp=n.Jp, Jr=n.Jr, Jy=n.Jy, Jxy=0.0, Jxz=0.0, Jyz=0.0,
            Lf=n.Lf, Lc=n.Lc, La=n.La, Lb=n.Lb,
            thrust_law="linear", V_bias=0.0, kf_bias=n.Kfc, v_deadzone=0.0, reverse_ratio=1.0,
            kf_yaw=n.Kfc, yaw_ref_voltage=0.0, v_deadzone_yaw=0.0, Vmax=1e9,
            tau_motor=0.0, mass=1.0, cg_x=0.0, cg_y=0.0, cg_z=0.0,
            b_pitch=0.0, b_roll=0.0, b_yaw=0.0, tc_pitch=0.0, tc_roll=0.0, tc_yaw=0.0,
            kappa=0.0, kappa_yaw=0.0, h_rotor=0.0, body_gyro=False,
            quantization_deg=0.0, noise_std_deg=0.0,
            pitch_stops_deg=(-1e6, 1e6), roll_stops_deg=(-1e6, 1e6), yaw_stops_deg=(-1e6, 1e6),
            turbulence_rms=0.0,
        )

    def with_(self, **changes: Any) -> "TestbedParams":
        """Copy with some fields changed (validated)."""
        return replace(self, **changes)

    def noiseless(self) -> "TestbedParams":
        """Same physics with sensor noise, quantization and turbulence off."""
        return replace(self, quantization_deg=0.0, noise_std_deg=0.0, turbulence_rms=0.0)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TestbedParams":
        """Parameters from JSON-like data (``to_dict`` output, a ``params_json`` object).

        Unknown fields are refused first (all named, sorted); then each field's type
        (numbers as floats, an int taken as the float it converts to, a too large int as
        +-inf; ``thrust_law`` a string, ``body_gyro`` a boolean, stops 2 numbers); then
        the values (``__post_init__``). The native QuadrotorTestbed.c gives the same
        messages in the same order.
        """
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown TestbedParams fields: {', '.join(unknown)}")
        kw: dict[str, Any] = {}
        problems = []
        for f in fields(cls):
            if f.name not in d:
                continue
            v = d[f.name]
            if f.name == "thrust_law":
                if not isinstance(v, str):
                    problems.append(f"thrust_law must be a string, got {_json_kind(v)}")
            elif f.name == "body_gyro":
                if not isinstance(v, bool):
                    problems.append(f"body_gyro must be true or false, got {_json_kind(v)}")
            elif f.name.endswith("_stops_deg"):
                if (isinstance(v, (list, tuple)) and len(v) == 2
                        and all(_json_kind(x) == "a number" for x in v)):
                    v = (_to_float(v[0]), _to_float(v[1]))
                else:
                    problems.append(f"{f.name} must be an array of 2 numbers [low, high], got {_json_kind(v)}")
            elif _json_kind(v) == "a number":
                v = _to_float(v)
            else:
                problems.append(f"{f.name} must be a number, got {_json_kind(v)}")
            kw[f.name] = v
        if problems:
            raise ValueError("invalid TestbedParams: " + "; ".join(problems))
        return cls(**kw)


def _json_kind(v: Any) -> str:
    """What a JSON value is, for messages (the C twin names them the same way)."""
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, (int, float)):
        return "a number"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, (list, tuple)):
        return "an array"
    if isinstance(v, dict):
        return "an object"
    return "null"


def _to_float(v: Any) -> float:
    """A JSON number as a float: a huge int becomes +-inf, as C's strtod reads it."""
    try:
        return float(v)
    except OverflowError:
        return math.inf if v > 0 else -math.inf


def thrust_slope_denominator(v: float, w: float) -> float:
    """``2 g(v) g'(v)`` of the soft dead zone ``g(v) = v - w tanh(v/w)`` (``g = v`` for w = 0):
    the thrust slope of ``F = ct g|g|`` at ``v`` is ``ct`` times this."""
    if w <= 0.0:
        return 2.0 * v * 1.0
    t = math.tanh(v / w)
    return 2.0 * (v - w * t) * (t * t)


def inertia_minors(Jr: float, Jp: float, Jy: float, Jxy: float, Jxz: float, Jyz: float
                   ) -> tuple[float, float]:
    """Second leading minor and determinant of the inertia matrix
    ``[[Jr, -Jxy, -Jxz], [-Jxy, Jp, -Jyz], [-Jxz, -Jyz, Jy]]`` (XYZ order), computed as in
    :func:`inertia_inverse`."""
    c = inertia_cofactors(Jr, Jp, Jy, Jxy, Jxz, Jyz)
    return Jr * Jp - Jxy * Jxy, c[6]


def inertia_cofactors(Jr: float, Jp: float, Jy: float, Jxy: float, Jxz: float, Jyz: float
                      ) -> tuple[float, float, float, float, float, float, float]:
    """Cofactors ``(c00, c01, c02, c11, c12, c22)`` and determinant of the symmetric inertia
    matrix; plain floats in a fixed order (the C twin does the same operations)."""
    a, b, c = Jr, -Jxy, -Jxz
    d, e, f = Jp, -Jyz, Jy
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    det = a * c00 + b * c01 + c * c02
    return c00, c01, c02, c11, c12, c22, det
