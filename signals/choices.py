"""The Integer codes of the FMUs' String choices (Trajectory ``kind``, Quad6LQG ``reading``).

A code k > 0 selects ``choices[k - 1]``; 0 leaves the String parameter in charge. Its own
module with no imports, so an FMU that needs only these (Trajectory) carries nothing else
(the numeric schedules are :mod:`signals.numeric`).
"""
from __future__ import annotations

from typing import Optional, Sequence

#: Trajectory ``kind_code`` k > 0 means ``TRAJECTORY_KINDS[k - 1]``
TRAJECTORY_KINDS = ("circle", "helix")
#: Quad6LQG ``reading_code`` k > 0 means ``LQG_READING_CODES[k - 1]``
LQG_READING_CODES = ("state_reference", "matlab", "matlab_qxu_neg")


def choice_from_code(name: str, code: int, choices: Sequence[str], string_name: str) -> Optional[str]:
    """The choice selected by an Integer code: None for 0 (use the String), ``choices[code - 1]``."""
    if code == 0:
        return None
    if 1 <= code <= len(choices):
        return choices[code - 1]
    alts = ", ".join(f"{k} ({c!r})" for k, c in enumerate(choices, start=1))
    raise ValueError(f"parameter {name} = {code}: expected 0 (use the String parameter {string_name}), {alts}")
