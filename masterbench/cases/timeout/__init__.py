"""timeout: an FMU whose doStep blocks.

MbBlocker (y = t) sleeps BLOCK_SECONDS of wall-clock time inside the doStep
that starts at t = 0.5 s, then goes on.  A master should notice the call
that does not return, stop the run and say which component and call hung.
The suite runs every master in a subprocess and kills it after the case's
timeout; a master that waits for the call and carries on as if nothing
happened has not reported it either.
"""
from __future__ import annotations

import re
from pathlib import Path

from ...case import Case, Model, Part, Run, Score, Var

HERE = Path(__file__).resolve().parent
BLOCK_AT, BLOCK_SECONDS = 0.5, 4.0

BLOCKER = Model(
    identifier="MbBlocker",
    folder=HERE,
    description="y = t; the step starting at block_at blocks for block_seconds of wall-clock time (masterbench)",
    variables=(
        Var("block_at", 0, "Real", "parameter", "fixed", "time of the step that blocks", start=0.5, unit="s"),
        Var("block_seconds", 1, "Real", "parameter", "fixed", "wall-clock seconds the step blocks", start=20.0, unit="s"),
        Var("y", 2, "Real", "output", "continuous", "time", initial="calculated", depends_on=()),
    ),
)

_TIMEOUT = re.compile(r"time[ -]?out|timed out|did not return", re.IGNORECASE)


def _score(case: Case, runs: list[Run]) -> Score:
    r = runs[0]
    if r.error is None:
        return Score("fail", note=f"no timeout reported: the run waited {BLOCK_SECONDS:g} s in doStep at "
                                  f"t = {BLOCK_AT:g} and completed")
    if r.error.startswith("killed"):
        return Score("fail", note=r.error)
    if _TIMEOUT.search(r.error) and "blk" in r.error:
        return Score("pass", note=f"stopped with: {r.error.splitlines()[0][:300]}")
    return Score("fail", note=f"failed, but not with a timeout of component 'blk': {r.error[:300]}")


CASE = Case(
    name="timeout",
    title="An FMU whose doStep blocks",
    description=" ".join(__doc__.split()),
    criterion=f"the run stops with an error that names component 'blk' and a timeout (the doStep at "
              f"t = {BLOCK_AT:g} s blocks for {BLOCK_SECONDS:g} s); completing, or hanging until the suite's "
              f"30 s limit, fails",
    parts=[Part("blk", BLOCKER, {"block_at": BLOCK_AT, "block_seconds": BLOCK_SECONDS})],
    connections=[],
    stop_time=1.0,
    steps=(0.1,),
    outputs=("blk.y",),
    tags=frozenset({"blocking"}),
    timeout=30.0,
    score=_score,
    reference_note="a timeout error",
)
