"""discard: the two-mass oscillator at h = 0.1 s where m2 refuses steps longer
than h/4 = 0.025 s that start in [1.0, 1.5) s (fmi2Discard), and spoils its own
state before refusing (x = 1000), so only a master that restores every FMU's
state (fmi2SetFMUstate) and retries shorter gets the right answer.
Reference: expm(A t) z0; retried steps are shorter, so the error can only be
at most that of a plain run.
"""
from __future__ import annotations

from ...case import Case, Run, Score
from ..two_mass import CONNECTIONS, oscillator_parts, oscillator_reference, sweep_score

H = 0.1
_REF = oscillator_reference()

CASE = Case(
    name="discard",
    title="Steps refused in a time window (fmi2Discard, state spoilt)",
    description=" ".join(__doc__.split()),
    criterion="completes at h = 0.1 s with every row on the grid t0 + k h and max |x - x_ref| at most 0.1 m "
              "(the spoilt state gives 1000 m)",
    parts=oscillator_parts(m2_extra={"discard_from": 1.0, "discard_to": 1.5, "max_step": H / 4, "corrupt": True}),
    connections=CONNECTIONS,
    stop_time=4.0,
    steps=(H,),
    outputs=("m1.x", "m2.x"),
    needs=frozenset({"rollback"}),
    tags=frozenset({"discard"}),
    score=lambda case, runs: sweep_score(case, runs, _REF, order_range=None, max_error=0.1),
    reference_note="closed form expm(A t) z0",
)
