"""algebraic-loop: two gains in a loop, both with declared direct feedthrough.

    g1: y1 = k1 u1 + b + a sin(w t),   g2: y2 = k2 u2,   u1 = y2,  u2 = y1

Fixed point at every t:  y1* = (b + a sin(w t)) / (1 - k1 k2),  y2* = k2 y1*
(k1 k2 = -0.4: fixed-point iteration converges).  The time-varying offset
makes a master that only delays the loop by one step visibly wrong at
every step, not only at the start.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ...case import Case, Model, Part, Run, Score, Var, failed_run, incomplete, max_abs_error

HERE = Path(__file__).resolve().parent

GAIN = Model(
    identifier="MbGain",
    folder=HERE,
    description="y = k u + b + a sin(w t), direct feedthrough (masterbench)",
    variables=(
        Var("k", 0, "Real", "parameter", "fixed", "gain", start=1.0),
        Var("b", 1, "Real", "parameter", "fixed", "constant offset", start=0.0),
        Var("a", 2, "Real", "parameter", "fixed", "amplitude of the sine offset", start=0.0),
        Var("w", 3, "Real", "parameter", "fixed", "angular frequency of the sine offset", start=1.0, unit="rad/s"),
        Var("u", 4, "Real", "input", "continuous", "input", start=0.0),
        Var("y", 5, "Real", "output", "continuous", "output", initial="calculated", depends_on=("u",)),
    ),
)

K1, K2, B, A, W = 0.5, -0.8, 1.0, 1.0, 2.0


def reference(t: np.ndarray) -> dict[str, np.ndarray]:
    y1 = (B + A * np.sin(W * np.asarray(t, dtype=float))) / (1.0 - K1 * K2)
    return {"g1.y": y1, "g2.y": K2 * y1}


def _score(case: Case, runs: list[Run]) -> Score:
    r = runs[0]
    if r.error is not None:
        return Score("fail", note=r.error)
    why = incomplete(case, r)
    if why:
        return Score("fail", note=why)
    err = max_abs_error(r, reference, ("g1.y", "g2.y"))
    ok = err <= 1e-9
    return Score("pass" if ok else "fail", max_error=err,
                 note=f"max |y - y*| = {err:.3e}" + ("" if ok else " (above 1e-9: the loop is not solved at each step)"))


CASE = Case(
    name="algebraic-loop",
    title="Algebraic loop of two gains with a known fixed point",
    description=" ".join(__doc__.split()),
    criterion="completes at h = 0.1 s with |y - y*| at most 1e-9 at every communication point",
    parts=[Part("g1", GAIN, {"k": K1, "b": B, "a": A, "w": W}), Part("g2", GAIN, {"k": K2})],
    connections=[("g2.y", "g1.u"), ("g1.y", "g2.u")],
    stop_time=2.0,
    steps=(0.1,),
    outputs=("g1.y", "g2.y"),
    tags=frozenset({"algebraic-loop"}),
    score=_score,
    reference_note="fixed point y1* = (b + a sin(w t)) / (1 - k1 k2)",
)
