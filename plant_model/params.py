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
        # every check is a Rule of RULES (below), in the order of the messages; the native
        # QuadrotorTestbed.c runs C generated from the same RULES (fmu_support/native_codegen.py)
        problems = [msg for rule in RULES for msg in rule.problems(self)]
        if problems:
            raise ValueError(f"invalid {CLASS_NAME}: " + "; ".join(problems))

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
        +-inf; ``thrust_law`` a string, ``body_gyro`` a boolean, stops 2 numbers: the JSON
        type of each field type is `JSON_TYPES`); then the values (``__post_init__``). The
        native QuadrotorTestbed.c reads ``params_json`` with the same field table and checks
        (generated from this class and `RULES`), so it gives the same messages in the same order.
        """
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown {CLASS_NAME} fields: {', '.join(unknown)}")
        kw: dict[str, Any] = {}
        problems = []
        for f in fields(cls):
            if f.name not in d:
                continue
            v = d[f.name]
            ok, v = _JSON_READERS[f.type](v)
            if not ok:
                problems.append(JSON_TYPES[f.type].format(name=f.name, kind=_json_kind(v)))
            kw[f.name] = v
        if problems:
            raise ValueError(f"invalid {CLASS_NAME}: " + "; ".join(problems))
        return cls(**kw)


CLASS_NAME = TestbedParams.__name__  # in the messages of both flavours

#: The JSON value each field type of TestbedParams takes in `TestbedParams.from_dict` (and in the
#: native plant's ``params_json``), and the message when a value is not one.
JSON_TYPES = {
    "float": "{name} must be a number, got {kind}",
    "str": "{name} must be a string, got {kind}",
    "bool": "{name} must be true or false, got {kind}",
    "tuple[float, float]": "{name} must be an array of 2 numbers [low, high], got {kind}",
}


def _read_pair(v: Any) -> tuple[bool, Any]:
    if isinstance(v, (list, tuple)) and len(v) == 2 and all(_json_kind(x) == "a number" for x in v):
        return True, (_to_float(v[0]), _to_float(v[1]))
    return False, v


#: ``(ok, value)`` of a JSON value for each key of JSON_TYPES (numbers become floats)
_JSON_READERS = {
    "float": lambda v: (True, _to_float(v)) if _json_kind(v) == "a number" else (False, v),
    "str": lambda v: (isinstance(v, str), v),
    "bool": lambda v: (isinstance(v, bool), v),
    "tuple[float, float]": _read_pair,
}


@dataclass(frozen=True)
class Rule:
    """One check of `TestbedParams.__post_init__`, as data.

    The same declaration gives the Python check (`problems`) and the C check of the native
    plant (``fmu_support/native_codegen.py`` writes it into the FMU's generated
    ``QuadrotorTestbed_params.h``), so both flavours refuse the same values with the same
    messages in the same order.

    Attributes
    ----------
    kind : str
        A key of `RULE_MESSAGES`:

        - ``"finite"``: each field that holds a float is finite;
        - ``"positive"``: each field is > 0 (NaN passes: ``finite`` names it);
        - ``"non_negative"``: each field is >= 0;
        - ``"choice"``: the (string) field is one of ``choices``;
        - ``"ordered"``: the pair ``(low, high)`` has low < high;
        - ``"thrust_slope"``: fields ``(v, w, k)``: the soft dead zone of width ``w`` leaves a
          thrust slope at ``v`` (`thrust_slope_denominator`; checked when ``v, k > 0``,
          ``w >= 0``, all finite);
        - ``"positive_definite"``: fields ``(Jr, Jp, Jy, Jxy, Jxz, Jyz)``: the inertia matrix is
          positive definite (`inertia_minors`; checked when all are finite and the diagonal > 0).
    fields : tuple of str
        The fields checked, in message order (each one on its own for the one-field kinds).
    when : (str, str) or None
        ``(field, value)``: the rule applies only while that (choice) field has that value.
    note : str
        Said after "positive" (kind ``"positive"``): why the rule applies.
    choices : tuple of str
        The allowed values (kind ``"choice"``).
    """

    kind: str
    fields: tuple[str, ...]
    when: tuple[str, str] | None = None
    note: str = ""
    choices: tuple[str, ...] = ()

    def applies(self, p: "TestbedParams") -> bool:
        return self.when is None or getattr(p, self.when[0]) == self.when[1]

    def constants(self) -> dict[str, str]:
        """The parts of the message known without the values: ``{note}``, ``{choices}``."""
        return {"note": self.note, "choices": " or ".join(repr(c) for c in self.choices)}

    def problems(self, p: "TestbedParams") -> list[str]:
        """The messages of this rule for ``p`` (none when it holds or does not apply)."""
        if not self.applies(p):
            return []
        template = RULE_MESSAGES[self.kind]
        return [template.format(**self.constants(), **values) for values in _RULE_CHECKS[self.kind](self, p)]


#: The message of each rule kind; ``{name}`` / ``{value}`` are the field and its value (repr;
#: ascii for a choice), ``{name0}``, ``{value0}``, ... those of a several-field rule.
RULE_MESSAGES = {
    "finite": "{name} = {value} is not finite",
    "positive": "{name} must be positive{note}, got {value}",
    "non_negative": "{name} must not be negative, got {value}",
    "choice": "{name} must be {choices}, got {value}",
    "ordered": "{name} must be (low, high) with low < high, got ({low}, {high})",
    "thrust_slope": ("{name0} = {value0} with {name1} = {value1}: the soft dead zone leaves no thrust slope "
                     "at {name0} (2 g g' = {den})"),
    "positive_definite": ("the inertia matrix is not positive definite: products {name3} = {value3}, "
                          "{name4} = {value4}, {name5} = {value5} are too large for {name0}, {name1}, {name2}"),
}


def _check_finite(rule: Rule, p: TestbedParams):
    for name in rule.fields:
        v = getattr(p, name)
        if isinstance(v, float) and not math.isfinite(v):
            yield {"name": name, "value": repr(v)}


def _check_positive(rule: Rule, p: TestbedParams):
    for name in rule.fields:
        if getattr(p, name) <= 0:
            yield {"name": name, "value": repr(getattr(p, name))}


def _check_non_negative(rule: Rule, p: TestbedParams):
    for name in rule.fields:
        if getattr(p, name) < 0:
            yield {"name": name, "value": repr(getattr(p, name))}


def _check_choice(rule: Rule, p: TestbedParams):
    for name in rule.fields:
        if getattr(p, name) not in rule.choices:
            yield {"name": name, "value": ascii(getattr(p, name))}


def _check_ordered(rule: Rule, p: TestbedParams):
    for name in rule.fields:
        lo, hi = getattr(p, name)
        if not lo < hi:
            yield {"name": name, "low": repr(lo), "high": repr(hi)}


def _several(rule: Rule, p: TestbedParams) -> dict[str, str]:
    """``name<i>`` and ``value<i>`` (repr) of a several-field rule."""
    out = {}
    for i, name in enumerate(rule.fields):
        out[f"name{i}"], out[f"value{i}"] = name, repr(getattr(p, name))
    return out


def _check_thrust_slope(rule: Rule, p: TestbedParams):
    # a soft dead zone that swallows the bias (2 g(V) g'(V) = 0) would divide by zero in derive()
    v, w, k = (getattr(p, name) for name in rule.fields)
    if v > 0 and w >= 0 and k > 0 and math.isfinite(v) and math.isfinite(w) and math.isfinite(k):
        den = thrust_slope_denominator(v, w)
        if not (den > 0.0 and math.isfinite(k / den)):
            yield {**_several(rule, p), "den": repr(den)}


def _check_positive_definite(rule: Rule, p: TestbedParams):
    inertia = tuple(getattr(p, name) for name in rule.fields)  # Jr, Jp, Jy, Jxy, Jxz, Jyz
    if all(isinstance(v, (int, float)) and math.isfinite(v) for v in inertia) and min(inertia[:3]) > 0:
        m2, det = inertia_minors(*inertia)
        if not (m2 > 0.0 and det > 0.0):
            yield _several(rule, p)


_RULE_CHECKS = {"finite": _check_finite, "positive": _check_positive, "non_negative": _check_non_negative,
                "choice": _check_choice, "ordered": _check_ordered, "thrust_slope": _check_thrust_slope,
                "positive_definite": _check_positive_definite}

_QUADRATIC = ("thrust_law", "quadratic")

#: The checks of TestbedParams, in the order of their messages (docs/design.md section 2).
RULES = (
    Rule("finite", tuple(f.name for f in fields(TestbedParams))),
    Rule("positive", ("Jp", "Jr", "Jy", "mass", "max_substep")),
    Rule("non_negative", ("tau_motor", "turbulence_rms", "noise_std_deg", "quantization_deg",
                          "v_deadzone", "v_deadzone_yaw", "coulomb_width", "turbulence_tau")),
    Rule("choice", ("thrust_law",), choices=("quadratic", "linear")),
    Rule("positive", ("kf_bias", "kf_yaw")),  # thrust slopes: zero makes the rotor useless
    Rule("non_negative", ("reverse_ratio",)),
    # kf_bias / kf_yaw are the slopes at V_bias / yaw_ref_voltage; a quadratic law has zero slope
    # at 0 V (docs/design.md section 2), so these must lie outside 0
    Rule("positive", ("V_bias", "yaw_ref_voltage"), when=_QUADRATIC,
         note=" with thrust_law='quadratic' (the thrust slope is zero at 0 V)"),
    Rule("ordered", ("pitch_stops_deg", "roll_stops_deg", "yaw_stops_deg")),
    Rule("positive", ("Vmax",)),
    # values that would divide by zero later (derive): a soft dead zone that swallows the bias,
    # and an inertia matrix that is not positive definite
    Rule("thrust_slope", ("V_bias", "v_deadzone", "kf_bias"), when=_QUADRATIC),
    Rule("thrust_slope", ("yaw_ref_voltage", "v_deadzone_yaw", "kf_yaw"), when=_QUADRATIC),
    Rule("positive_definite", ("Jr", "Jp", "Jy", "Jxy", "Jxz", "Jyz")),
)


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
