"""The 16 working regions of Wu et al. eq. (15), on which identification and gain scheduling rest.

    region = fix((p - 2) / 10) * 4 + fix((r - 5) / 7.5) + 1,   p in (2, 42), r in (5, 35)

Postures outside the envelope map to the nearest region. numpy only (runs
inside the GainScheduledARX FMU).
"""
from __future__ import annotations

import math

import numpy as np

PITCH_LO, PITCH_STEP, ROLL_LO, ROLL_STEP = 2.0, 10.0, 5.0, 7.5


def region_of(pitch: float, roll: float) -> int:
    """Working region 1..16 of one posture [deg]."""
    i = min(3, max(0, int(math.floor((pitch - PITCH_LO) / PITCH_STEP))))
    j = min(3, max(0, int(math.floor((roll - ROLL_LO) / ROLL_STEP))))
    return 4 * i + j + 1


def regions(pitch, roll) -> np.ndarray:
    """:func:`region_of` of arrays of postures."""
    i = np.clip(np.floor((np.asarray(pitch, dtype=float) - PITCH_LO) / PITCH_STEP), 0, 3)
    j = np.clip(np.floor((np.asarray(roll, dtype=float) - ROLL_LO) / ROLL_STEP), 0, 3)
    return (4 * i + j + 1).astype(int)


def region_bounds(region: int) -> tuple[tuple[float, float], tuple[float, float]]:
    """((pitch_lo, pitch_hi), (roll_lo, roll_hi)) of a region [deg]."""
    if not 1 <= region <= 16:
        raise ValueError(f"region must be 1..16, got {region!r}")
    i, j = divmod(region - 1, 4)
    return ((PITCH_LO + PITCH_STEP * i, PITCH_LO + PITCH_STEP * (i + 1)),
            (ROLL_LO + ROLL_STEP * j, ROLL_LO + ROLL_STEP * (j + 1)))


def region_center(region: int) -> tuple[float, float]:
    """(pitch, roll) at the centre of a region [deg]."""
    (p0, p1), (r0, r1) = region_bounds(region)
    return (0.5 * (p0 + p1), 0.5 * (r0 + r1))
