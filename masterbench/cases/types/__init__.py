"""types: Integer, Boolean and String connections.

MbTypeSource outputs, after n steps, count = n (Integer), odd = n mod 2
(Boolean), label = "step n" (String, with a space); MbTypeSink (direct
feedthrough from all three) reports count_seen = count_in and ok = 1 when
the three inputs it received agree.  Reference: count_seen = k - lag at
row k, with the same lag (0 for Gauss-Seidel, 1 for Jacobi) on every row,
and ok = 1 everywhere.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...case import Case, Model, Part, Run, Score, Var, incomplete

HERE = Path(__file__).resolve().parent

TYPE_SOURCE = Model(
    identifier="MbTypeSource",
    folder=HERE,
    description="Integer, Boolean and String outputs: count, odd, label (masterbench)",
    variables=(
        Var("count", 0, "Integer", "output", "discrete", "accepted steps", initial="calculated", depends_on=()),
        Var("odd", 1, "Boolean", "output", "discrete", "count is odd", initial="calculated", depends_on=()),
        Var("label", 2, "String", "output", "discrete", "\"step <count>\"", initial="calculated", depends_on=()),
    ),
)
TYPE_SINK = Model(
    identifier="MbTypeSink",
    folder=HERE,
    description="Integer, Boolean and String inputs, checked against each other (masterbench)",
    variables=(
        Var("count_in", 0, "Integer", "input", "discrete", "count", start=0),
        Var("odd_in", 1, "Boolean", "input", "discrete", "odd", start=False),
        Var("label_in", 2, "String", "input", "discrete", "label", start="step 0"),
        Var("count_seen", 3, "Real", "output", "discrete", "count_in as a Real", initial="calculated",
            depends_on=("count_in",)),
        Var("ok", 4, "Real", "output", "discrete", "1 when odd_in and label_in agree with count_in, else 0",
            initial="calculated", depends_on=("count_in", "odd_in", "label_in")),
    ),
)


def _score(case: Case, runs: list[Run]) -> Score:
    r = runs[0]
    if r.error is not None:
        return Score("fail", note=r.error)
    why = incomplete(case, r)
    if why:
        return Score("fail", note=why)
    k = np.rint((r.time - case.start_time) / r.h)
    seen = r.column("sink.count_seen")
    ok = r.column("sink.ok")
    best = None
    for lag in (0, 1):
        err = float(np.max(np.abs(seen - np.maximum(k - lag, 0))))
        if best is None or err < best[1]:
            best = (lag, err)
    lag, err = best
    bad = int(np.sum(ok != 1.0))
    passed = err == 0.0 and bad == 0
    note = f"count arrives with a lag of {lag} step(s); ok = 1 on {len(ok) - bad} of {len(ok)} rows"
    if err:
        note += f"; count_seen off by up to {err:g}"
    return Score("pass" if passed else "fail", max_error=err, note=note)


CASE = Case(
    name="types",
    title="Integer, Boolean and String connections",
    description=" ".join(__doc__.split()),
    criterion="completes at h = 0.1 s; sink.ok = 1 on every row (Boolean and String agree with the Integer) "
              "and sink.count_seen = k - lag on row k with one lag (0 or 1) for all rows",
    parts=[Part("src", TYPE_SOURCE), Part("sink", TYPE_SINK)],
    connections=[("src.count", "sink.count_in"), ("src.odd", "sink.odd_in"), ("src.label", "sink.label_in")],
    stop_time=1.0,
    steps=(0.1,),
    outputs=("sink.count_seen", "sink.ok"),
    score=_score,
    reference_note="count_seen = k - lag, ok = 1",
)
