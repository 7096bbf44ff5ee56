"""The plants' Model Exchange vs Co-Simulation comparison (tests/test_me_testbed.py,
tests/test_me_quad6.py): fmpy input signals of held commands and the error estimates the
tolerance is made of.

The tolerance per state and time is ``SAFETY * (e_rk4 + e_cvode)``:

* ``e_rk4``: the global error of the CS run's RK4 by Richardson from a run with the substeps
  halved (4th order: ``err(h) = (x_h - x_{h/2}) * 16 / 15``), as a running maximum over time
  (the difference of two runs may cross zero where the error does not);
* ``e_cvode``: the global error of CVode at ``rtol`` from a run at a tighter tolerance
  (running maximum), plus the floor ``rtol * (1 + |x|)`` (the solver does not do better than
  its own tolerance). Each test module states how much tighter and why.
"""
from __future__ import annotations

import numpy as np


def step_signal(U: np.ndarray, h: float, inputs: tuple[str, ...], zero: tuple[str, ...] = ()) -> np.ndarray:
    """fmpy input: row k of ``U`` (columns ``inputs``) held on [k h, (k + 1) h) (two rows at
    every switching time); the ``zero`` inputs stay 0."""
    n = len(U)
    rows = [(0.0, *U[0])]
    for k in range(1, n):
        rows.append((k * h, *U[k - 1]))
        rows.append((k * h, *U[k]))
    rows.append((n * h, *U[n - 1]))
    names = ("time", *inputs)
    sig = np.zeros(len(rows), dtype=[(c, float) for c in names + tuple(zero)])
    arr = np.array(rows)
    for j, c in enumerate(names):
        sig[c] = arr[:, j]
    return sig


def running_max(a: np.ndarray) -> np.ndarray:
    """Running maximum of |a| over time (axis 0)."""
    return np.maximum.accumulate(np.abs(a), axis=0)


def rk4_error(coarse: np.ndarray, fine: np.ndarray) -> np.ndarray:
    """Global RK4 error of ``coarse`` by Richardson from ``fine`` (half the substep)."""
    return running_max((coarse - fine) * 16.0 / 15.0)


def cvode_error(me: np.ndarray, me_tight: np.ndarray, rtol: float, extrapolation: float = 1.0) -> np.ndarray:
    """Global CVode error of ``me`` (at ``rtol``) from ``me_tight``, times ``extrapolation``
    (10/9 for a run at rtol / 10 if the error is proportional to the tolerance), plus the
    floor ``rtol * (1 + |me|)``."""
    return running_max((me - me_tight) * extrapolation) + rtol * (1.0 + np.abs(me))
