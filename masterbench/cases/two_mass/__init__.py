"""two-mass: the linear two-mass oscillator split across two FMUs (MbMass).

    m1 x1'' = -k1 x1 - kc (x1 - x2),   m2 x2'' = -k2 x2 - kc (x2 - x1)

Each FMU steps its own mass exactly for a held input, so the only error is
the master's coupling (zero-order hold of the other mass's position): a
first-order error for Jacobi and Gauss-Seidel alike.  Reference: the closed
form z(t) = expm(A t) z0 of the coupled system (scipy.linalg.expm).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ...case import Case, Model, Part, Run, Score, Var, failed_run, incomplete, max_abs_error, observed_order

HERE = Path(__file__).resolve().parent

_FIXED = dict(causality="parameter", variability="fixed")
MASS = Model(
    identifier="MbMass",
    folder=HERE,
    description="One mass of a linear two-mass oscillator, stepped exactly for a held input (masterbench)",
    variables=(
        Var("m", 0, "Real", description="mass", start=1.0, unit="kg", lo=0.0, **_FIXED),
        Var("k", 1, "Real", description="wall spring stiffness", start=1.0, unit="N/m", **_FIXED),
        Var("kc", 2, "Real", description="coupling spring stiffness", start=1.0, unit="N/m", **_FIXED),
        Var("x0", 3, "Real", description="initial position", start=0.0, unit="m", **_FIXED),
        Var("v0", 4, "Real", description="initial velocity", start=0.0, unit="m/s", **_FIXED),
        Var("discard_from", 5, "Real", description="start of the window where long steps are refused", start=0.0, unit="s", **_FIXED),
        Var("discard_to", 6, "Real", description="end of the window where long steps are refused", start=0.0, unit="s", **_FIXED),
        Var("max_step", 7, "Real", description="longest step accepted inside the window", start=1e300, unit="s", **_FIXED),
        Var("corrupt", 8, "Boolean", description="spoil the own state before refusing a step", start=False, **_FIXED),
        Var("x_other", 9, "Real", "input", "continuous", "position of the other mass", start=0.0, unit="m"),
        Var("x", 10, "Real", "output", "continuous", "position", unit="m", initial="calculated", depends_on=()),
        Var("v", 11, "Real", "output", "continuous", "velocity", unit="m/s", initial="calculated", depends_on=()),
        Var("n_steps", 12, "Real", "output", "discrete", "accepted doStep calls", initial="calculated", depends_on=()),
    ),
)

M1, K1, M2, K2, KC, X10 = 1.0, 1.0, 2.0, 2.0, 0.5, 1.0


def system_matrix(m1: float, k1: float, m2: float, k2: float, kc: float) -> np.ndarray:
    """z = [x1, v1, x2, v2],  z' = A z."""
    return np.array([
        [0.0, 1.0, 0.0, 0.0],
        [-(k1 + kc) / m1, 0.0, kc / m1, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [kc / m2, 0.0, -(k2 + kc) / m2, 0.0],
    ])


def oscillator_reference(m1=M1, k1=K1, m2=M2, k2=K2, kc=KC, x10=X10):
    """The closed form t -> {"m1.x", "m2.x"}: z(t) = expm(A t) z0, on any time grid
    (expm(A h) powers on a uniform grid t0 + k h, expm per point otherwise)."""
    from scipy.linalg import expm

    a = system_matrix(m1, k1, m2, k2, kc)
    z0 = np.array([x10, 0.0, 0.0, 0.0])

    def reference(t: np.ndarray) -> dict[str, np.ndarray]:
        t = np.asarray(t, dtype=float)
        z = np.array([expm(a * ti) @ z0 for ti in t]) if len(t) else np.zeros((0, 4))
        return {"m1.x": z[:, 0], "m2.x": z[:, 2]}

    return reference


def oscillator_parts(kc=KC, m2_multiple=1, m2_extra=None):
    return [
        Part("m1", MASS, {"m": M1, "k": K1, "kc": kc, "x0": X10}),
        Part("m2", MASS, {"m": M2, "k": K2, "kc": kc, **(m2_extra or {})}, step_multiple=m2_multiple),
    ]


CONNECTIONS = [("m1.x", "m2.x_other"), ("m2.x", "m1.x_other")]


def sweep_score(case: Case, runs: list[Run], reference, *, order_range=(0.9, 1.1), max_error=None,
                bounded=None, names=("m1.x", "m2.x")) -> Score:
    """Error at every step of the sweep, observed order, and the case's test."""
    bad = failed_run(runs)
    if bad is not None:
        return Score("fail", note=f"h = {bad.h:g}: {bad.error}")
    for r in runs:
        why = incomplete(case, r)
        if why:
            return Score("fail", note=f"h = {r.h:g}: {why}")
    errors = [max_abs_error(r, reference, names) for r in runs]
    orders = observed_order(errors, [r.h for r in runs])
    hs = ", ".join(f"{r.h:g}" for r in runs)
    note = f"max error {', '.join(f'{e:.3e}' for e in errors)} at h = {hs}"
    if orders:
        note += f"; orders {', '.join(f'{p:.3f}' for p in orders)}"
    ok = True
    if bounded is not None:
        amp = max(float(np.max(np.abs(reference(runs[0].time)[n]))) for n in names)
        peaks = [max(float(np.max(np.abs(r.column(n)))) for n in names) for r in runs]
        note += f"; max |x| {', '.join(f'{p:.3g}' for p in peaks)} (reference {amp:.3g})"
        grown = [r.h for r, p in zip(runs, peaks) if not p <= bounded * amp]
        if grown:
            ok = False
            note += f"; grows beyond {bounded:g}x the reference amplitude at h = {', '.join(f'{h:g}' for h in grown)}"
    if order_range is not None and not all(order_range[0] <= p <= order_range[1] for p in orders):
        ok = False
        note += f"; order outside [{order_range[0]:g}, {order_range[1]:g}]"
    if max_error is not None and not errors[-1] <= max_error:
        ok = False
        note += f"; error at h = {runs[-1].h:g} above {max_error:g}"
    return Score("pass" if ok else "fail", max_error=errors[0], order=orders[-1] if orders else None, note=note)


_REF = oscillator_reference()

CASE = Case(
    name="two-mass",
    title="Two-mass oscillator split across two FMUs",
    description=" ".join(__doc__.split()),
    criterion="completes at h = 0.04, 0.02, 0.01 s; observed order in [0.9, 1.1] for both step halvings; "
              "max |x - x_ref| at h = 0.01 s at most 5e-3 m",
    parts=oscillator_parts(),
    connections=CONNECTIONS,
    stop_time=4.0,
    steps=(0.04, 0.02, 0.01),
    outputs=("m1.x", "m2.x"),
    score=lambda case, runs: sweep_score(case, runs, _REF, max_error=5e-3),
    reference_note="closed form expm(A t) z0",
)
