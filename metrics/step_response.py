"""Step-response metrics of docs/design.md section 6 (Wu et al. Tables 5-7).

For one transition of one axis (setpoint switched from ``y0`` to ``y1`` at
``t_switch``, held until ``t_end``):

* **overshoot** [deg]: largest excursion beyond ``y1`` in the direction of the
  step, 0 if none (Table 6);
* **transient time** [s]: time after ``t_switch`` from which the 1 s moving
  average of the output stays inside ``y1 +- band`` until ``t_end``, with
  ``band = max(5 % |y1 - y0|, 3 * noise_std)``; ``noise_std`` is the std of
  the moving-average error over the settled window, so the band is never
  narrower than what the noise alone would violate (Table 7);
* **steady-state error std** [deg]: std of the raw error ``y - y1`` over the
  settled window (Table 5).

The settled window is the part of the hold after ``max(transient time, half
the hold)``, so a slow transient does not leak into the steady-state figure.
A transition that never settles gets ``transient_time = nan`` and the settled
window falls back to the last half of the hold.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TransitionMetrics:
    axis: str
    t_switch: float
    y0: float
    y1: float
    overshoot: float
    transient_time: float
    ss_std: float
    ss_mean_error: float
    band: float


def moving_average(t: np.ndarray, y: np.ndarray, window: float) -> np.ndarray:
    """Centred moving average over ``window`` seconds on a uniform grid (edges shrink)."""
    if window <= 0 or len(t) < 2:
        return y.copy()
    h = float(t[1] - t[0])
    n = max(1, int(round(window / h)))
    if n <= 1:
        return y.copy()
    c = np.cumsum(np.concatenate([[0.0], y]))
    half = n // 2
    idx = np.arange(len(y))
    lo = np.clip(idx - half, 0, len(y))
    hi = np.clip(idx - half + n, 0, len(y))
    return (c[hi] - c[lo]) / (hi - lo)


def transition_metrics(t: np.ndarray, y: np.ndarray, t_switch: float, t_end: float, y0: float,
                       y1: float, axis: str = "", smooth: float = 1.0,
                       band_frac: float = 0.05, noise_factor: float = 3.0) -> TransitionMetrics:
    """Metrics of one transition; see the module docstring for the definitions."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    sel = (t >= t_switch - 1e-9) & (t <= t_end + 1e-9)
    ts, ys = t[sel], y[sel]
    if len(ts) < 4:
        raise ValueError(f"transition of {axis!r} at t = {t_switch} s has fewer than 4 samples")
    ym = moving_average(ts, ys, smooth)
    err_m = ym - y1
    half = t_switch + 0.5 * (t_end - t_switch)
    step = y1 - y0
    late = ts >= half
    noise = float(np.std(err_m[late])) if late.any() else 0.0
    band = max(band_frac * abs(step), noise_factor * noise)
    outside = np.abs(err_m) > band
    if not outside.any():
        tt = 0.0
    elif outside[-1]:
        tt = math.nan
    else:
        last = int(np.nonzero(outside)[0][-1])
        tt = float(ts[last + 1] - t_switch)
    start_ss = half if math.isnan(tt) else max(half, t_switch + tt)
    ss = ts >= start_ss - 1e-9
    e = ys[ss] - y1
    if step > 0:
        over = max(0.0, float(np.max(ys - y1)))
    elif step < 0:
        over = max(0.0, float(np.max(y1 - ys)))
    else:
        over = float(np.max(np.abs(ys - y1)))
    return TransitionMetrics(axis=axis, t_switch=float(t_switch), y0=float(y0), y1=float(y1),
                             overshoot=over, transient_time=tt, ss_std=float(np.std(e)),
                             ss_mean_error=float(np.mean(e)), band=band)


def schedule_metrics(t: np.ndarray, outputs: dict[str, np.ndarray], refs: dict[str, np.ndarray],
                     **kw) -> list[TransitionMetrics]:
    """Metrics of every transition found in the reference signals.

    ``outputs`` and ``refs`` map an axis name to its measured output and its
    reference over ``t``. A transition is every change of the reference;
    the hold runs to the next change of any axis or the end of the run.
    Axes whose reference does not change in a transition are reported with
    ``y0 == y1`` (overshoot is then the peak deviation).
    """
    t = np.asarray(t, dtype=float)
    switch_idx = sorted({int(i) + 1 for r in refs.values()
                         for i in np.nonzero(np.abs(np.diff(np.asarray(r))) > 1e-12)[0]})
    bounds = [0] + switch_idx + [len(t)]
    res = []
    for j, k in enumerate(switch_idx):
        t_end = t[bounds[j + 2] - 1]
        for axis, r in refs.items():
            r = np.asarray(r)
            res.append(transition_metrics(t, outputs[axis], t[k], t_end, r[k - 1], r[k], axis=axis, **kw))
    return res
