"""Validation of the identified controllers: steps from the horizontal posture into every region and back."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from experiments.inprocess import run_loop
from metrics.step_response import transition_metrics
from plant_model.params import TestbedParams
from plant_model.testbed import TestbedPlant
from signals.schedule import PulseSchedule, SetpointSchedule
from sysid.data import TS
from sysid.regions import region_center

HOME = (22.0, 20.0, 0.0)  # horizontal posture (a corner of regions 6, 7, 10, 11)


def region_step_schedule(hold: float = 12.0, regions: Sequence[int] = range(1, 17)):
    """Setpoints stepping from the horizontal posture into each region's centre and back.

    Rows: ``HOME`` for ``hold`` s, then region i's centre for ``hold`` s, for
    each region in turn, ending at ``HOME``. Returns ``(SetpointSchedule,
    stop_time, steps)`` with ``steps`` a list of ``(region, t_switch, t_end,
    ref_before, ref_after)`` for every step in and out.
    """
    rows, steps, t = [], [], 0.0
    for i in regions:
        c = (*region_center(i), 0.0)
        rows.append((t, *HOME))
        rows.append((t + hold, *c))
        steps.append((i, t + hold, t + 2 * hold, HOME, c))
        steps.append((i, t + 2 * hold, t + 3 * hold, c, HOME))
        t += 2 * hold
    rows.append((t, *HOME))
    return SetpointSchedule.from_rows(rows), t + hold, steps


@dataclass(frozen=True)
class StepResult:
    """Settling of one region step (pitch and roll stepped; yaw held at 0)."""

    region: int
    direction: str  # "in" or "out"
    transient_time: tuple[float, float, float]  # [s] per axis (metrics.step_response rule)
    overshoot: tuple[float, float, float]  # [deg]
    final_error: tuple[float, float, float]  # mean error over the last 3 s of the hold [deg]
    ss_std: tuple[float, float, float]

    @property
    def settled(self) -> bool:
        """Pitch and roll settle inside the band before the hold ends, and every axis
        ends within 1 deg of its setpoint on average (turbulence: 0.2-0.7 deg std)."""
        return all(math.isfinite(t) for t in self.transient_time[:2]) and \
            all(abs(e) <= 1.0 for e in self.final_error)


def run_region_steps(controller, params=None, seed: int = 7, hold: float = 12.0,
                     regions: Sequence[int] = range(1, 17)) -> tuple[list[StepResult], np.ndarray]:
    """Run :func:`region_step_schedule` in closed loop with the truth plant (in process).

    ``controller`` must have been built with ``u_start`` = the trim at
    ``HOME``. Returns the per-step results and the recorded run.
    """
    params = params or TestbedParams()
    sched, stop, steps = region_step_schedule(hold, regions)
    plant = TestbedPlant(params, seed=seed, initial_deg=HOME)
    d = run_loop(plant, controller, sched, PulseSchedule(), stop, TS)
    t = d["time"]
    out = []
    for k, (i, t0, t1, a, b) in enumerate(steps):
        tt, ov, fe, sd = [], [], [], []
        for ax, name in enumerate(("pitch", "roll", "yaw")):
            y = d["plant." + name]
            m = transition_metrics(t, y, t0, t1 - TS, a[ax], b[ax], axis=name)
            tt.append(m.transient_time)
            ov.append(m.overshoot)
            sd.append(m.ss_std)
            late = (t >= t1 - 3.0) & (t < t1 - 1e-9)
            fe.append(float(np.mean(y[late]) - b[ax]))
        out.append(StepResult(i, "in" if k % 2 == 0 else "out", tuple(tt), tuple(ov), tuple(fe), tuple(sd)))
    return out, d


def format_region_steps(results: Sequence[StepResult]) -> str:
    lines = ["| region | step | transient time p/r/y [s] | overshoot p/r/y [deg] | final error p/r/y [deg] "
             "| ss std p/r/y [deg] | settled |", "|---:|---|---|---|---|---|---|"]
    for r in results:
        f = lambda v, d: "/".join(f"{x:.{d}f}" for x in v)  # noqa: E731
        lines.append(f"| {r.region} | {r.direction} | {f(r.transient_time, 1)} | {f(r.overshoot, 2)} | "
                     f"{f(r.final_error, 2)} | {f(r.ss_std, 2)} | {'yes' if r.settled else 'NO'} |")
    return "\n".join(lines)
