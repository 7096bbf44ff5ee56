"""Piecewise-constant setpoint schedules and input-disturbance pulses.

Both are written as plain text so they travel as one String parameter of the
Setpoints and Disturbance FMUs (and so in SSP parameter sets):

* setpoints: rows ``"t pitch_ref roll_ref yaw_ref"`` separated by ``;`` --
  from time ``t`` on, the references hold the row's values [s, deg];
* pulses: rows ``"t_start duration dVf dVr dVl dVb"`` -- additive voltages on
  ``[t_start, t_start + duration)``; overlapping pulses add.

Times are compared with a tolerance of 1e-9 s so that a switch at 5.0 s is seen
at the communication point ``t0 + 50 * 0.1`` even after rounding.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

EPS_T = 1e-9


class ScheduleError(ValueError):
    """A schedule string or table is malformed (says which row and why)."""


def _parse_rows(text: str, width: int, what: str) -> list[tuple[float, ...]]:
    rows = []
    for i, chunk in enumerate(part for part in text.replace("\n", ";").split(";")):
        if not chunk.strip():
            continue
        items = chunk.replace(",", " ").split()
        if len(items) != width:
            raise ScheduleError(f"{what} row {i + 1} {chunk.strip()!r}: expected {width} numbers, got {len(items)}")
        try:
            vals = tuple(float(v) for v in items)
        except ValueError as exc:
            raise ScheduleError(f"{what} row {i + 1} {chunk.strip()!r}: {exc}") from None
        if not all(math.isfinite(v) for v in vals):
            raise ScheduleError(f"{what} row {i + 1} {chunk.strip()!r}: values must be finite")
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

    def switch_times(self) -> list[float]:
        return [r[0] for r in self.rows]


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
