"""Numeric forms of the String parameters of our FMUs, for hosts that set only numbers.

Some hosts cannot set a String parameter (OMSimulator drops String connectors and
parameters, cofmupy sets every value as a Real), so every String-configured FMU also
takes its configuration as Integer/Real parameters, identical in the pythonfmu and
native flavours (the native models in ``native/models/`` use the same names, limits
and messages):

* Setpoints ``schedule`` (rows ``t pitch_ref roll_ref yaw_ref``): Integer
  ``schedule_rows`` in [0, 32] and, for row i = 1..32, Reals ``schedule_t_<i>`` [s],
  ``schedule_pitch_<i>``, ``schedule_roll_<i>``, ``schedule_yaw_<i>`` [deg];
* Disturbance ``pulses`` (rows ``t_start duration dVf dVr dVl dVb``): Integer
  ``pulses_rows`` in [0, 16] and, for row i = 1..16, Reals ``pulses_t_start_<i>``,
  ``pulses_duration_<i>`` [s], ``pulses_dVf_<i>``, ``pulses_dVr_<i>``, ``pulses_dVl_<i>``,
  ``pulses_dVb_<i>`` [V];
* Trajectory ``kind``: Integer ``kind_code`` in [0, 2]: 1 circle, 2 helix;
* Quad6LQG ``reading``: Integer ``reading_code`` in [0, 3]: 1 state_reference,
  2 matlab, 3 matlab_qxu_neg.

Precedence: a count or code of 0 (the default) means "use the String parameter", as
before; a count or code > 0 selects the numeric form and the String is ignored (not
even parsed). Rows beyond the count are ignored. The numeric rows are checked as the
String is: finite values, setpoint rows strictly increasing in time, pulse durations
positive; a count or code outside its range is refused when set (the variables
declare min/max) and again at initialization.

Names are plain identifiers (not FMI structured names such as ``schedule.t[1]``):
the pythonfmu shell and the native build name a variable by its C field, and hosts
and SSP parameter sets then address every value by a flat name.
"""
from __future__ import annotations

import math
from typing import Any, Callable, Mapping, Optional, Sequence

from signals.choices import LQG_READING_CODES, TRAJECTORY_KINDS, choice_from_code  # noqa: F401 (re-exported)
from signals.schedule import PulseSchedule, ScheduleError, SetpointSchedule

#: most rows of the numeric setpoint schedule (the shipped schedules have at most 18)
SCHEDULE_ROWS_MAX = 32
#: most rows of the numeric pulse schedule (the shipped pulses have 8)
PULSES_ROWS_MAX = 16
#: columns of a numeric setpoint row: ``schedule_<column>_<i>``
SCHEDULE_COLUMNS = ("t", "pitch", "roll", "yaw")
#: columns of a numeric pulse row: ``pulses_<column>_<i>``
PULSES_COLUMNS = ("t_start", "duration", "dVf", "dVr", "dVl", "dVb")


def row_name(prefix: str, column: str, i: int) -> str:
    """``schedule_t_3``: the variable of ``column`` in row ``i`` (1-based)."""
    return f"{prefix}_{column}_{i}"


def _rows(get: Callable[[str], Any], prefix: str, columns: Sequence[str], n: int,
          n_max: int) -> list[tuple[float, ...]]:
    if not 0 <= n <= n_max:
        raise ScheduleError(f"parameter {prefix}_rows = {n}: expected 0 (use the String parameter {prefix}) "
                            f"to {n_max} rows")
    rows = []
    for i in range(1, n + 1):
        row = []
        for c in columns:
            name = row_name(prefix, c, i)
            v = float(get(name))
            if not math.isfinite(v):
                raise ScheduleError(f"parameter {name} = {v!r}: must be finite")
            row.append(v)
        rows.append(tuple(row))
    return rows


def setpoints_from_numbers(get: Callable[[str], Any], n: int) -> SetpointSchedule:
    """The schedule of rows 1..n of the numeric form (``get(name)`` reads a parameter)."""
    rows = _rows(get, "schedule", SCHEDULE_COLUMNS, n, SCHEDULE_ROWS_MAX)
    if not rows:
        raise ScheduleError("parameter schedule_rows = 0: the numeric schedule is empty")
    for i in range(1, len(rows)):
        if not rows[i][0] > rows[i - 1][0]:
            raise ScheduleError(f"parameter schedule_t_{i + 1} = {rows[i][0]!r}: not after schedule_t_{i} = "
                                f"{rows[i - 1][0]!r} (the rows must be sorted in time)")
    return SetpointSchedule.from_rows(rows)


def pulses_from_numbers(get: Callable[[str], Any], n: int) -> PulseSchedule:
    """The pulses of rows 1..n of the numeric form (``get(name)`` reads a parameter)."""
    rows = _rows(get, "pulses", PULSES_COLUMNS, n, PULSES_ROWS_MAX)
    for i, r in enumerate(rows, start=1):
        if not r[1] > 0.0:
            raise ScheduleError(f"parameter pulses_duration_{i} = {r[1]!r}: must be positive")
    return PulseSchedule.from_rows(rows)


# ----------------------------------------------------------------------------- writing
def schedule_parameters(text: str) -> Optional[dict[str, Any]]:
    """The numeric parameters equal to a ``schedule`` String, or None when it has more
    than :data:`SCHEDULE_ROWS_MAX` rows (keep the String then). The values are the
    doubles the String parses to, so both forms give the same outputs bit for bit."""
    rows = SetpointSchedule.parse(text).rows
    if len(rows) > SCHEDULE_ROWS_MAX:
        return None
    out: dict[str, Any] = {"schedule_rows": len(rows)}
    for i, r in enumerate(rows, start=1):
        for c, v in zip(SCHEDULE_COLUMNS, r):
            out[row_name("schedule", c, i)] = float(v)
    return out


def pulses_parameters(text: str) -> Optional[dict[str, Any]]:
    """The numeric parameters equal to a ``pulses`` String (``{}`` for no pulses: the
    defaults, ``pulses_rows = 0`` and ``pulses = ''``), or None when it has more than
    :data:`PULSES_ROWS_MAX` rows."""
    rows = PulseSchedule.parse(text).rows
    if len(rows) > PULSES_ROWS_MAX:
        return None
    if not rows:
        return {}
    out: dict[str, Any] = {"pulses_rows": len(rows)}
    for i, r in enumerate(rows, start=1):
        for c, v in zip(PULSES_COLUMNS, r):
            out[row_name("pulses", c, i)] = float(v)
    return out


def code_parameter(name: str, value: str, choices: Sequence[str]) -> Optional[dict[str, Any]]:
    """``{name: code}`` for a String choice, or None when ``value`` is not one of ``choices``."""
    return {name: choices.index(value) + 1} if value in choices else None


#: FMU (file stem) -> String parameter -> its numeric form (a function of the String value)
NUMERIC_FORMS: Mapping[str, Mapping[str, Callable[[str], Optional[dict[str, Any]]]]] = {
    "Setpoints": {"schedule": schedule_parameters},
    "Disturbance": {"pulses": pulses_parameters},
    "Trajectory": {"kind": lambda v: code_parameter("kind_code", v, TRAJECTORY_KINDS)},
    "Quad6LQG": {"reading": lambda v: code_parameter("reading_code", v, LQG_READING_CODES)},
}


def numeric_parameters(fmu: str, parameters: Mapping[str, Any]) -> dict[str, Any]:
    """``parameters`` of an instance of FMU ``fmu`` with every String that has a numeric
    form replaced by it (in place, keeping the order); others unchanged."""
    forms = NUMERIC_FORMS.get(fmu, {})
    out: dict[str, Any] = {}
    for k, v in parameters.items():
        num = forms[k](v) if k in forms and isinstance(v, str) else None
        if num is None:
            out[k] = v
        else:
            out.update(num)
    return out


def numeric_form(system):
    """A copy of a system (``cosim.System``, duck-typed: this layer imports no master)
    whose String parameters of our FMUs (recognised by the FMU file name) are replaced by
    their numeric form where it suffices (:func:`numeric_parameters`); the others are kept."""
    import dataclasses
    from pathlib import Path

    comps = [dataclasses.replace(c, parameters=numeric_parameters(Path(c.source).stem, c.parameters))
             for c in system.components]
    return dataclasses.replace(system, components=comps)
