"""feedthrough-chain: source -> gain -> gain, every output with declared dependencies.

    src: y = sin t (depends on no input),  g1: y = 2 u,  g2: y = u + 1

listed in the system file in reverse order (g2, g1, src), so a master must
order the components from the declared dependencies (the modelDescription's
``<Outputs><Unknown dependencies=...>``), not from the file.  A
Gauss-Seidel master in dependency order gives the exact values at every
communication point; each Jacobi step delays each connection by one step.
Reference: g1.y = 2 sin t, g2.y = 2 sin t + 1.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...case import Case, Model, Part, Run, Score, Var, incomplete, max_abs_error
from ..algebraic_loop import GAIN

HERE = Path(__file__).resolve().parent

SOURCE = Model(
    identifier="MbSource",
    folder=HERE,
    description="y = b + a sin(w t), no inputs (masterbench)",
    variables=(
        Var("b", 0, "Real", "parameter", "fixed", "constant offset", start=0.0),
        Var("a", 1, "Real", "parameter", "fixed", "amplitude", start=1.0),
        Var("w", 2, "Real", "parameter", "fixed", "angular frequency", start=1.0, unit="rad/s"),
        Var("y", 3, "Real", "output", "continuous", "b + a sin(w t)", initial="calculated", depends_on=()),
    ),
)


def reference(t):
    s = np.sin(np.asarray(t, dtype=float))
    return {"src.y": s, "g1.y": 2.0 * s, "g2.y": 2.0 * s + 1.0}


def _score(case: Case, runs: list[Run]) -> Score:
    r = runs[0]
    if r.error is not None:
        return Score("fail", note=r.error)
    why = incomplete(case, r)
    if why:
        return Score("fail", note=why)
    err = max_abs_error(r, reference, ("src.y", "g1.y", "g2.y"))
    ok = err <= 1e-12
    return Score("pass" if ok else "fail", max_error=err,
                 note=f"max error {err:.3e}" + ("" if ok else " (outputs lag their inputs: not stepped in dependency order)"))


CASE = Case(
    name="feedthrough-chain",
    title="Feedthrough chain with declared dependencies, listed in reverse",
    description=" ".join(__doc__.split()),
    criterion="completes at h = 0.1 s with every output within 1e-12 of its exact value at every communication point",
    parts=[Part("g2", GAIN, {"k": 1.0, "b": 1.0}), Part("g1", GAIN, {"k": 2.0}), Part("src", SOURCE)],
    connections=[("g1.y", "g2.u"), ("src.y", "g1.u")],
    stop_time=2.0,
    steps=(0.1,),
    outputs=("src.y", "g1.y", "g2.y"),
    score=_score,
    reference_note="g2.y = 2 sin t + 1",
)
