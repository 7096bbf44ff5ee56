"""The paper's physical (linear) model of the testbed, eq. (5)-(10).

State (eq. 7), per axis the error, its rate and its integral, in SI units::

    x = [p - ps, (p - ps)', int(p - ps), r - rs, (r - rs)', int(r - rs),
         y - ys, (y - ys)', int(y - ys)]

Inputs ``dU = U - Us = [Vf, Vr, Vl, Vb]`` with ``Us = 0`` (the physical model
has no gravity and no trim, so the paper uses ``Us = 0``), outputs the three
errors. Only numpy is needed here.
"""
from __future__ import annotations

import math

import numpy as np

from plant_model.params import NominalParams

STATE_NAMES = ("pitch_err", "pitch_rate", "pitch_int", "roll_err", "roll_rate", "roll_int",
               "yaw_err", "yaw_rate", "yaw_int")


def physical_model(nominal: NominalParams | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous state-space matrices ``(A, B, C)`` of eq. (9)-(10).

    Returns
    -------
    A : (9, 9) ndarray
    B : (9, 4) ndarray
    C : (3, 9) ndarray
    """
    n = nominal or NominalParams()
    A = np.zeros((9, 9))
    for k in range(3):
        i = 3 * k
        A[i, i + 1] = 1.0  # d(err)/dt = rate
        A[i + 2, i] = 1.0  # d(int)/dt = err
    B = np.zeros((9, 4))
    bp = n.Kfc * n.Lf / n.Jp
    B[1, :] = [-bp, 0.5 * bp, 0.5 * bp, 0.0]  # p'' = Kfc Lf / Jp (0.5 (Vl + Vr) - Vf)
    br = math.sqrt(3.0) * n.Kfc * n.Lf / (2.0 * n.Jr)
    B[4, :] = [0.0, br, -br, 0.0]  # r'' = sqrt(3) Kfc Lf / (2 Jr) (Vr - Vl)
    B[7, 3] = n.Kfc * n.Lb / n.Jy  # y'' = Kfc Lb / Jy Vb
    C = np.zeros((3, 9))
    C[0, 0] = C[1, 3] = C[2, 6] = 1.0
    return A, B, C


def eq5_accelerations(V, nominal: NominalParams | None = None) -> tuple[float, float, float]:
    """Angular accelerations [rad/s^2] of eq. (5) for voltages ``V = [Vf, Vr, Vl, Vb]``."""
    n = nominal or NominalParams()
    Vf, Vr, Vl, Vb = V
    return (n.Kfc * n.Lf / n.Jp * (0.5 * (Vl + Vr) - Vf),
            math.sqrt(3.0) * n.Kfc * n.Lf / (2.0 * n.Jr) * (Vr - Vl),
            n.Kfc * n.Lb / n.Jy * Vb)
