"""Piecewise-constant setpoint schedules and input-disturbance pulses.

Both are written as plain text so they travel as one String parameter of the
Setpoints and Disturbance FMUs (and so in SSP parameter sets):

* setpoints: rows ``"t pitch_ref roll_ref yaw_ref"`` separated by ``;`` --
  from time ``t`` on, the references hold the row's values [s, deg];
* pulses: rows ``"t_start duration dVf dVr dVl dVb"`` -- additive voltages on
  ``[t_start, t_start + duration)``; overlapping pulses add.

Times are compared with a tolerance of 1e-9 s so that a switch at 5.0 s is seen
at the communication point ``t0 + 50 * 0.1`` even after rounding.

Grammar (the native Setpoints.c / Disturbance.c parse the same, with the same
messages, in ``native/common/schedule.c``): newlines count as ``;``; rows are
separated by ``;`` (empty rows are skipped but counted in "row N"); inside a
row, items are separated by runs of spaces, tabs, ``\r``, ``\f``, ``\v`` and
commas; an item is an ASCII decimal number ``[+-](digits[.digits]|.digits)[e[+-]digits]``
or ``inf``/``infinity``/``nan`` (any case; refused later as not finite).
Messages quote text with Python's ``ascii()``.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Sequence

from prng import Stream

EPS_T = 1e-9
#: prng purpose of the Disturbance white noise (counter-based: one stream per sample k)
PURPOSE_WHITE_NOISE = 1
_WS = " \t\r\f\v"
_SEP = re.compile(r"[ \t\r\f\v,]+")
_NUMBER = re.compile(r"[+-]?(?:(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|inf|infinity|nan)",
                     re.IGNORECASE | re.ASCII)


class ScheduleError(ValueError):
    """A schedule string or table is malformed (says which row and why)."""


def _parse_rows(text: str, width: int, what: str) -> list[tuple[float, ...]]:
    rows = []
    for i, chunk in enumerate(text.replace("\n", ";").split(";")):
        body = chunk.strip(_WS)
        if not body:
            continue
        items = [v for v in _SEP.split(body) if v]
        if len(items) != width:
            raise ScheduleError(f"{what} row {i + 1} {ascii(body)}: expected {width} numbers, got {len(items)}")
        for v in items:
            if not _NUMBER.fullmatch(v):
                raise ScheduleError(f"{what} row {i + 1} {ascii(body)}: could not convert string to float: "
                                    f"{ascii(v)}")
        vals = tuple(float(v) for v in items)
        if not all(math.isfinite(v) for v in vals):
            raise ScheduleError(f"{what} row {i + 1} {ascii(body)}: values must be finite")
        rows.append(vals)
    return rows


@dataclass(frozen=True)
class SetpointSchedule:
    """Piecewise-constant (pitch_ref, roll_ref, yaw_ref) [deg] over time [s]."""

    rows: tuple[tuple[float, float, float, float], ...]

    def __post_init__(self) -> None:
        if not self.rows:
            raise ScheduleError("setpoint schedule is empty: give at least one row 't pitch roll yaw'")
        for i in range(1, len(self.rows)):
            if not self.rows[i][0] > self.rows[i - 1][0]:
                raise ScheduleError(f"setpoint schedule row {i + 1}: time {self.rows[i][0]} "
                                    f"is not after {self.rows[i - 1][0]}")

    @classmethod
    def parse(cls, text: str) -> "SetpointSchedule":
        return cls(tuple(_parse_rows(text, 4, "setpoint schedule")))  # type: ignore[arg-type]

    @classmethod
    def from_rows(cls, rows: Sequence[Sequence[float]]) -> "SetpointSchedule":
        return cls(tuple(tuple(float(v) for v in r) for r in rows))  # type: ignore[arg-type]

    def to_text(self) -> str:
        return "; ".join(" ".join(f"{v:.12g}" for v in r) for r in self.rows)

    def value(self, t: float) -> tuple[float, float, float]:
        """References at time ``t``; before the first row, the first row's values."""
        cur = self.rows[0]
        for r in self.rows:
            if r[0] <= t + EPS_T:
                cur = r
            else:
                break
        return (cur[1], cur[2], cur[3])


@dataclass(frozen=True)
class PulseSchedule:
    """Sum of rectangular voltage pulses on (dVf, dVr, dVl, dVb) [V]."""

    rows: tuple[tuple[float, float, float, float, float, float], ...] = ()

    def __post_init__(self) -> None:
        for i, r in enumerate(self.rows):
            if r[1] <= 0:
                raise ScheduleError(f"pulse row {i + 1}: duration {r[1]} must be positive")

    @classmethod
    def parse(cls, text: str) -> "PulseSchedule":
        return cls(tuple(_parse_rows(text, 6, "pulse schedule")))  # type: ignore[arg-type]

    @classmethod
    def from_rows(cls, rows: Sequence[Sequence[float]]) -> "PulseSchedule":
        return cls(tuple(tuple(float(v) for v in r) for r in rows))  # type: ignore[arg-type]

    def to_text(self) -> str:
        return "; ".join(" ".join(f"{v:.12g}" for v in r) for r in self.rows)

    def value(self, t: float) -> tuple[float, float, float, float]:
        out = [0.0, 0.0, 0.0, 0.0]
        for t0, dur, *dv in self.rows:
            if t0 <= t + EPS_T and t + EPS_T < t0 + dur:
                for i in range(4):
                    out[i] += dv[i]
        return (out[0], out[1], out[2], out[3])


# ---------------------------------------------------------------------- excitation signals
@dataclass(frozen=True)
class WhiteNoise:
    """Seeded zero-mean Gaussian noise on (dVf, dVr, dVl, dVb) [V], held per sample.

    The value on ``[k T, (k+1) T)`` is ``std_i * e_i``, ``e`` the 4 normals (in the
    order dVf, dVr, dVl, dVb) of the portable counter-based stream
    ``prng.Stream(seed, PURPOSE_WHITE_NOISE, k)``, ``k = floor(t / T + 1e-6)``: a pure
    function of the sample index, so an FMU built on it has no hidden state and any
    run (or a run resumed from a saved FMU state) reproduces the same sequence; the
    native Disturbance.c draws the same numbers. ``std`` of zero (the default)
    switches a channel off; before t = 0 (k < 0) the noise is 0.
    """

    std: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    seed: int = 0
    period: float = 0.1

    def __post_init__(self) -> None:
        if len(self.std) != 4 or not all(math.isfinite(s) and s >= 0.0 for s in self.std):
            raise ScheduleError(f"noise std must be 4 finite values >= 0, got {self.std!r}")
        if not (math.isfinite(self.period) and self.period > 0.0):
            raise ScheduleError(f"noise period must be positive, got {self.period!r}")

    @property
    def active(self) -> bool:
        return any(s > 0.0 for s in self.std)

    def value(self, t: float) -> tuple[float, float, float, float]:
        if not self.active:
            return (0.0, 0.0, 0.0, 0.0)
        k = int(math.floor(t / self.period + 1e-6))
        if k < 0:
            return (0.0, 0.0, 0.0, 0.0)
        g = Stream(int(self.seed), PURPOSE_WHITE_NOISE, k)
        e0, e1, e2, e3 = g.normal(), g.normal(), g.normal(), g.normal()
        return (self.std[0] * e0, self.std[1] * e1, self.std[2] * e2, self.std[3] * e3)


@dataclass(frozen=True)
class SineWave:
    """``amplitude * sin(2 pi t / period + phase)`` per axis (pitch, roll, yaw) [deg].

    An amplitude of zero (the default) or a period of zero switches an axis off.
    Phases in radians.
    """

    amplitude: tuple[float, float, float] = (0.0, 0.0, 0.0)
    period: tuple[float, float, float] = (0.0, 0.0, 0.0)
    phase: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("amplitude", "period", "phase"):
            v = getattr(self, name)
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise ScheduleError(f"sine {name} must be 3 finite values, got {v!r}")
        if any(p < 0.0 for p in self.period):
            raise ScheduleError(f"sine periods must be >= 0, got {self.period!r}")

    def value(self, t: float) -> tuple[float, float, float]:
        out = []
        for a, p, ph in zip(self.amplitude, self.period, self.phase):
            if a == 0.0 or not p > 0.0:
                out.append(0.0)
                continue
            x = 2.0 * math.pi * t / p + ph  # inf for a period of 1e-320: then nan, as C's sin (math.sin raises)
            out.append(a * math.sin(x) if math.isfinite(x) else math.nan)
        return (out[0], out[1], out[2])


@dataclass(frozen=True)
class SumSignal:
    """Sum of signals with ``value(t)`` tuples of the same length (e.g. pulses + noise)."""

    parts: tuple

    def value(self, t: float) -> tuple:
        vals = [p.value(t) for p in self.parts]
        return tuple(sum(v[i] for v in vals) for i in range(len(vals[0])))
