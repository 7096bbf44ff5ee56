"""Metrics of one testbed run, as plain data for tables and results.json.

Definitions (docs/design.md section 6, ``metrics.step_response``):

* per transition and axis: overshoot, transient time, steady-state error std;
* per controller and axis, for the paper's Tables 5-7 (simultaneous
  experiment): steady-state std = mean over the holds, overshoot = largest
  over the transitions, transient time = longest over the transitions;
* per disturbance pulse and axis: peak deviation from the setpoint between
  the pulse start and the next pulse, and recovery time = time from the pulse
  end until the 1 s moving average of the error stays inside
  ``max(0.5 deg, 3 x its std before the first pulse)``;
* control effort: rms of each command about its run mean [V], and the largest
  command magnitude.
"""
from __future__ import annotations

import math

import numpy as np

from metrics.step_response import moving_average, schedule_metrics
from sysid.regions import regions
from signals.schedule import PulseSchedule

AXES = ("pitch", "roll", "yaw")
VOLTS = ("Vf", "Vr", "Vl", "Vb")


def _num(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def transitions(data: np.ndarray) -> list[dict]:
    ms = schedule_metrics(data["time"], {a: data[f"plant.{a}"] for a in AXES},
                          {a: data[f"setpoints.{a}_ref"] for a in AXES})
    return [dict(axis=m.axis, t=m.t_switch, y0=m.y0, y1=m.y1, overshoot=_num(m.overshoot),
                 transient_time=_num(m.transient_time), ss_std=_num(m.ss_std),
                 ss_mean_error=_num(m.ss_mean_error), band=_num(m.band), step=m.y0 != m.y1)
            for m in ms]


def table_figures(trans: list[dict]) -> dict[str, dict[str, float | None]]:
    """Per-axis figures for Tables 5-7 from the transitions of one run."""
    out = {}
    for a in AXES:
        mine = [m for m in trans if m["axis"] == a]
        steps = [m for m in mine if m["step"]]
        std = [m["ss_std"] for m in mine if m["ss_std"] is not None]
        over = [m["overshoot"] for m in steps if m["overshoot"] is not None]
        tt = [m["transient_time"] for m in steps]
        out[a] = dict(ss_std=float(np.mean(std)) if std else None,
                      overshoot=max(over) if over else None,
                      transient_time=(None if any(v is None for v in tt) else max(tt)) if tt else None)
    return out


def pulse_metrics(data: np.ndarray, pulses: str, smooth: float = 1.0) -> list[dict]:
    sched = PulseSchedule.parse(pulses)
    if not sched.rows:
        return []
    t = data["time"]
    starts = [r[0] for r in sched.rows]
    quiet = t < starts[0]
    out = []
    for i, (t0, dur, *dv) in enumerate(sched.rows):
        t_next = starts[i + 1] if i + 1 < len(starts) else t[-1] + 1e-9
        win = (t >= t0 - 1e-9) & (t < t_next - 1e-9)
        motor = VOLTS[int(np.argmax(np.abs(dv)))]
        row = dict(t=t0, duration=dur, motor=motor, dV=float(dv[int(np.argmax(np.abs(dv)))]))
        for a in AXES:
            e = data[f"plant.{a}"] - data[f"setpoints.{a}_ref"]
            base = float(np.std(moving_average(t[quiet], e[quiet], smooth))) if quiet.any() else 0.0
            band = max(0.5, 3.0 * base)
            row[f"{a}_peak"] = float(np.max(np.abs(e[win])))
            after = win & (t >= t0 + dur - 1e-9)
            ta, ea = t[after], moving_average(t[after], e[after], smooth)
            outside = np.abs(ea) > band
            if not outside.any():
                rec = 0.0
            elif outside[-1]:
                rec = None
            else:
                rec = float(ta[int(np.nonzero(outside)[0][-1]) + 1] - (t0 + dur))
            row[f"{a}_recovery"] = rec
            row[f"{a}_band"] = band
        out.append(row)
    return out


def effort(data: np.ndarray) -> dict[str, float]:
    U = np.column_stack([data[f"controller.{v}"] for v in VOLTS])
    return dict(rms=float(np.sqrt(np.mean(np.sum((U - U.mean(axis=0)) ** 2, axis=1)))),
                max_abs=float(np.abs(U).max()),
                per_motor_rms={v: float(np.std(U[:, i])) for i, v in enumerate(VOLTS)})


def analyse(data: np.ndarray, pulses: str = "") -> dict:
    """Every metric of one run (JSON-able)."""
    trans = transitions(data)
    visited = regions(data["plant.pitch"], data["plant.roll"])
    return dict(transitions=trans, tables=table_figures(trans), pulses=pulse_metrics(data, pulses),
                effort=effort(data), stop_contact=bool(np.max(data["plant.stop_contact"]) > 0),
                regions_visited=sorted({int(r) for r in visited}),
                max_abs_error={a: float(np.max(np.abs(data[f"plant.{a}"] - data[f"setpoints.{a}_ref"])))
                               for a in AXES})


def combine(runs: list[dict]) -> dict:
    """Average several :func:`analyse` results of the same experiment (different seeds).

    Numbers are averaged over the seeds where they exist (a transition that
    never settled in one seed is left out of its mean; ``n_settled`` says in
    how many it did), flags are or-ed, visited regions united.
    """
    first = runs[0]
    out = _avg(runs)
    out["seeds"] = len(runs)
    out["regions_visited"] = sorted({r for a in runs for r in a["regions_visited"]})
    out["stop_contact"] = any(a["stop_contact"] for a in runs)
    for i, m in enumerate(out["transitions"]):
        m["n_settled"] = sum(a["transitions"][i]["transient_time"] is not None for a in runs)
    out["per_seed"] = [{"tables": a["tables"], "stop_contact": a["stop_contact"]} for a in runs]
    # Table 7 averages the seeds that settled: say how many did
    out["tables_settled"] = {ax: sum(a["tables"][ax]["transient_time"] is not None for a in runs)
                             for ax in first["tables"]}
    return out


def _avg(values: list):
    v0 = values[0]
    if isinstance(v0, dict):
        return {k: _avg([v[k] for v in values]) for k in v0}
    if isinstance(v0, list):
        if all(isinstance(v, list) and len(v) == len(v0) for v in values):
            return [_avg([v[i] for v in values]) for i in range(len(v0))]
        return v0
    if isinstance(v0, bool) or isinstance(v0, str) or v0 is None and all(v is None for v in values):
        return v0
    nums = [float(v) for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)]
    if isinstance(v0, int) and all(v == v0 for v in values):
        return v0
    return float(np.mean(nums)) if nums else None
