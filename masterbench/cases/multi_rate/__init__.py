"""multi-rate: the two-mass oscillator with m2 stepped every second base step.

m1 steps at h, m2 at 2h (its input held over its step, its output visible
to m1 when its step ends).  Still first order.  The FMUs count their
accepted steps (output ``n_steps``), so the case also checks that m2 really
ran at 2h: a master that steps everything at h would be more accurate and
would otherwise pass for the wrong reason.  Reference: expm(A t) z0.
SSP: m2 carries ``cosim:StepMultiple value="2"`` (this project) and
``osp:StepSizeHint`` (libcosim) annotations.
"""
from __future__ import annotations

import math

from ...case import Case, Run, Score, failed_run, incomplete
from ..two_mass import CONNECTIONS, oscillator_parts, oscillator_reference, sweep_score

MULTIPLE = 2
_REF = oscillator_reference()


def _score(case: Case, runs: list[Run]) -> Score:
    score = sweep_score(case, runs, _REF, max_error=1e-2)
    if failed_run(runs) is not None or any(incomplete(case, r) for r in runs):
        return score
    for r in runs:
        n = int(round((case.stop_time - case.start_time) / r.h))
        m1, m2 = r.column("m1.n_steps")[-1], r.column("m2.n_steps")[-1]
        if not (math.isclose(m1, n) and math.isclose(m2, n / MULTIPLE)):
            score.status = "fail"
            score.note += (f"; at h = {r.h:g} m1 took {m1:g} steps and m2 {m2:g} "
                           f"(multi-rate: {n} and {n // MULTIPLE})")
            return score
    score.note += f"; m2 stepped at {MULTIPLE} h"
    return score


CASE = Case(
    name="multi-rate",
    title="Two-mass oscillator, m2 at twice the communication step",
    description=" ".join(__doc__.split()),
    criterion="completes at h = 0.04, 0.02, 0.01 s with m1 stepped N times and m2 N/2 times (step 2 h); "
              "order in [0.9, 1.1]; max error at h = 0.01 s at most 1e-2 m",
    parts=oscillator_parts(m2_multiple=MULTIPLE),
    connections=CONNECTIONS,
    stop_time=4.0,
    steps=(0.04, 0.02, 0.01),
    outputs=("m1.x", "m2.x", "m1.n_steps", "m2.n_steps"),
    needs=frozenset({"multi-rate"}),
    score=_score,
    reference_note="closed form expm(A t) z0",
)
