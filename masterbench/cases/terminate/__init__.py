"""terminate: an FMU asks to end the simulation at t = 1 s of a 2 s experiment.

MbRamp (y = t) refuses the step that starts at t_end = 1 s with fmi2Discard
and fmi2GetBooleanStatus(fmi2Terminated) = true (FMI 3.0:
terminateSimulation).  The standard's meaning: stop gracefully at the last
communication point, keep every row.  A consumer gain (y = 2 u) is part of
the system to show the other components' rows are kept too.
Reference: ramp.y = t on [0, 1].
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...case import Case, Model, Part, Run, Score, Var
from ..algebraic_loop import GAIN

HERE = Path(__file__).resolve().parent
T_END = 1.0

RAMP = Model(
    identifier="MbRamp",
    folder=HERE,
    description="y = slope t; asks to end the simulation at t_end (masterbench)",
    variables=(
        Var("slope", 0, "Real", "parameter", "fixed", "slope", start=1.0),
        Var("t_end", 1, "Real", "parameter", "fixed", "time at which the FMU asks to end the simulation", start=1.0, unit="s"),
        Var("y", 2, "Real", "output", "continuous", "slope * time", initial="calculated", depends_on=()),
    ),
)


def _score(case: Case, runs: list[Run]) -> Score:
    r = runs[0]
    if r.error is not None:
        return Score("fail", note=f"the run failed instead of stopping at t = {T_END:g}: {r.error}")
    if len(r.time) == 0:
        return Score("fail", note="no rows")
    last = float(r.time[-1])
    if abs(last - T_END) > 1e-9:
        return Score("fail", note=f"last row at t = {last:.9g}, expected the stop requested at t = {T_END:g}")
    n = int(round((T_END - case.start_time) / r.h))
    grid = case.start_time + np.arange(n + 1) * r.h
    t = r.time
    if len(t) not in (n, n + 1) or np.max(np.abs(t - grid[-len(t):])) > 1e-9:
        return Score("fail", note=f"{len(t)} rows, not the grid t0 + k h up to t = {T_END:g}")
    err = float(np.max(np.abs(r.column("ramp.y") - t)))
    ok = err <= 1e-12
    return Score("pass" if ok else "fail", max_error=err,
                 note=f"stopped at t = {last:g} as requested; {len(t)} rows; max |y - t| = {err:.1e}")


CASE = Case(
    name="terminate",
    title="An FMU asks to end the simulation (fmi2Terminated)",
    description=" ".join(__doc__.split()),
    criterion="no error; the last row is at t = 1 s (the requested end), rows on t0 + k h, "
              "ramp.y = t on every row",
    parts=[Part("ramp", RAMP, {"t_end": T_END}), Part("gain", GAIN, {"k": 2.0})],
    connections=[("ramp.y", "gain.u")],
    stop_time=2.0,
    steps=(0.1,),
    outputs=("ramp.y", "gain.y"),
    score=_score,
    reference_note="ramp.y = t, stop at t_end",
)
