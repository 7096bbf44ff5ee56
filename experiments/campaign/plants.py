"""The sampled plants of a campaign: which truth-model parameters vary, and how.

Every uncertain parameter of :class:`plant_model.params.TestbedParams`
(docs/design.md section 8) is drawn per flight from a declared distribution scaled
by the campaign's ``spread`` S:

    value = nominal * (1 + S * u),   u uniform in [-1, 1)

i.e. +-S relative, uniform, around the truth model's nominal value (signed
values such as the CG offsets keep their sign; S <= 0.9 keeps every value
strictly positive where the model needs it). The plant noise seed of the
flight is drawn from the same stream.

The draw uses the portable generator :class:`prng.Stream` keyed by
``(seed, PURPOSE_PLANTS, flight)`` only, so flight ``k`` of a campaign is the
same plant whether it runs alone, first, last, on any worker. The controllers
do not change: they were designed on the nominal or identified models, which
is the point of the test.

The values reach the plant FMU through its parameters: ``noise_std`` [deg] and
``turbulence_rms`` [V] directly, ``seed``, and every other one in the JSON
object ``params_json`` (field names of ``TestbedParams``).
"""
from __future__ import annotations

import json
from dataclasses import dataclass

from plant_model.params import TestbedParams
from prng import Stream

#: purpose number of the campaign's plant draws in :class:`prng.Stream` (documented, fixed)
PURPOSE_PLANTS = 0xCA3A

#: largest accepted ``--spread`` (keeps every drawn value's sign and positivity)
MAX_SPREAD = 0.9


@dataclass(frozen=True)
class Uncertain:
    """One uncertain truth-model parameter: ``field`` of TestbedParams, its group and unit."""

    field: str
    group: str
    unit: str


#: every uncertain parameter, in draw order (the order is part of the contract:
#: appending keeps earlier draws, reordering changes every plant)
UNCERTAIN: tuple[Uncertain, ...] = (
    Uncertain("Jp", "inertia", "kg m^2"),
    Uncertain("Jr", "inertia", "kg m^2"),
    Uncertain("Jy", "inertia", "kg m^2"),
    Uncertain("kf_bias", "thrust gain", "N/V"),
    Uncertain("kf_yaw", "thrust gain", "N/V"),
    Uncertain("V_bias", "thrust bias", "V"),
    Uncertain("tau_motor", "rotor lag", "s"),
    Uncertain("cg_x", "CG offset", "m"),
    Uncertain("cg_y", "CG offset", "m"),
    Uncertain("cg_z", "CG offset", "m"),
    Uncertain("b_pitch", "friction", "N m s/rad"),
    Uncertain("b_roll", "friction", "N m s/rad"),
    Uncertain("b_yaw", "friction", "N m s/rad"),
    Uncertain("tc_pitch", "friction", "N m"),
    Uncertain("tc_roll", "friction", "N m"),
    Uncertain("tc_yaw", "friction", "N m"),
    Uncertain("kappa", "reaction torque", "m"),
    Uncertain("kappa_yaw", "reaction torque", "m"),
    Uncertain("turbulence_rms", "turbulence", "V"),
    Uncertain("noise_std_deg", "sensor noise", "deg"),
)

PARAM_NAMES: tuple[str, ...] = tuple(u.field for u in UNCERTAIN)

#: parameters that are FMU parameters of QuadrotorTestbed (the rest go in params_json)
FMU_PARAMETER = {"noise_std_deg": "noise_std", "turbulence_rms": "turbulence_rms"}


@dataclass(frozen=True)
class Plant:
    """The drawn plant of one flight."""

    flight: int
    seed: int  # noise seed of the plant FMU
    values: dict  # field -> drawn value, in UNCERTAIN order

    def fmu_parameters(self) -> dict:
        """Parameters of the QuadrotorTestbed FMU that make this plant."""
        out = {"seed": self.seed}
        rest = {}
        for name, v in self.values.items():
            if name in FMU_PARAMETER:
                out[FMU_PARAMETER[name]] = v
            else:
                rest[name] = v
        out["params_json"] = json.dumps(rest, sort_keys=True)
        return out


#: the truth model's nominal values (TestbedParams is frozen: computed once)
_NOMINAL = TestbedParams().to_dict()


def check_spread(spread: float) -> None:
    if not (0.0 <= spread <= MAX_SPREAD):
        raise ValueError(f"--spread must lie in [0, {MAX_SPREAD:g}], got {spread:g}")


def draw(seed: int, flight: int, spread: float, nominal: TestbedParams | None = None) -> Plant:
    """The plant of flight ``flight`` of the campaign seeded ``seed``.

    Depends only on its arguments (not on any other flight or any global state).
    """
    check_spread(spread)
    if flight < 0:
        raise ValueError(f"flight index must not be negative, got {flight}")
    nom = _NOMINAL if nominal is None else nominal.to_dict()
    rng = Stream(int(seed), PURPOSE_PLANTS, int(flight))
    noise_seed = int(rng.next_u64() >> 33)  # 31 bits: fits an FMI Integer
    values = {}
    for u in UNCERTAIN:
        x = 2.0 * rng.uniform() - 1.0
        values[u.field] = float(nom[u.field]) * (1.0 + spread * x)
    return Plant(flight=int(flight), seed=noise_seed, values=values)


def describe(spread: float) -> list[dict]:
    """The declared distributions (for summary.json and the report)."""
    nom = TestbedParams().to_dict()
    out = []
    for u in UNCERTAIN:
        lo, hi = sorted((nom[u.field] * (1 - spread), nom[u.field] * (1 + spread)))
        out.append(dict(name=u.field, group=u.group, unit=u.unit, nominal=nom[u.field],
                        distribution=f"uniform, nominal x (1 +- {spread:g})", low=lo, high=hi))
    return out
