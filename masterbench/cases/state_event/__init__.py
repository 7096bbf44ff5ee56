"""state-event: a bouncing ball run through Model Exchange; the master integrates it.

MbBall (``ball.py``, ``MbBall.c``) is dropped from h0 = 1 m at rest (g = 9.81,
restitution e = 0.5) and comes to rest at the impact whose rebound speed
would fall below v_min = 1e-3 m/s.  One FMU offers Model Exchange and an
exact Co-Simulation; the case runs it as Model Exchange (``cosim:Interface``
annotation in the system file), so the master integrates the ODE between
communication points and must find every impact as a state event (the zero
of the event indicator h) and apply the FMU's reset there.  A master that
imports only Co-Simulation gets "not supported".

Reference, closed form (v1 = sqrt(2 g h0)): impacts at t1 = sqrt(2 h0 / g),
t_{k+1} = t_k + 2 e^k v1 / g (13 impacts, 12 rebounds, rest from 1.3544 s);
between them h(t) = e^k v1 s - g s^2 / 2, s = t - t_k, a parabola.  Scored on
h at every communication point and on the impact times the master reports
(``Run.events``, the state events of the ball), each impact time error
``dt_k`` weighted by the impact speed ``w_k = e^(k-1) v1`` (``|dt_k| w_k`` is
the height error that timing error means; the late impacts are slow, so
their times are ill-conditioned: a 5e-8 m height error shifts the 13th,
at 1.1 mm/s, by 46 us).  Two communication steps (0.01 s and 0.1 s): the
events are located by the solver, not by the communication grid, so both
meet the same bound.
"""
from __future__ import annotations

import math

import numpy as np

from ...case import Case, Model, Part, Run, Score, failed_run, incomplete
from .ball import BALL_VARIABLES, HERE, height, impact_times

H0, G, E, V_MIN = 1.0, 9.81, 0.5, 1e-3
#: bound on |h - h_ref| at the communication points and on |dt_k| w_k [m]:
#: CVode at the master's default rtol = 1e-8 (absolute 1e-8 m) is measured
#: at 5e-8 m; 1e-6 m leaves a factor 20 and still fails a master that takes
#: the impacts at communication points (an error of the order of g h^2 / 8,
#: 1.2e-4 m at h = 0.01 s) or misses one
TOL = 1e-6

BALL = Model(
    identifier="MbBall",
    folder=HERE,
    description="bouncing ball: Model Exchange with a state event, exact Co-Simulation (masterbench)",
    variables=tuple(BALL_VARIABLES),
    step_size=0.01,
    model_exchange=True,
)


def reference(t: np.ndarray) -> dict[str, np.ndarray]:
    return {"ball.h": height(t, H0, G, E, V_MIN)}


def _impacts(run: Run) -> list[float]:
    return [float(e["time"]) for e in run.events if e.get("component") == "ball" and "state" in e.get("kind", "")]


def _score(case: Case, runs: list[Run]) -> Score:
    bad = failed_run(runs)
    if bad is not None:
        return Score("fail", note=f"h = {bad.h:g}: {bad.error}")
    ref_t = np.array(impact_times(H0, G, E, V_MIN))
    speeds = math.sqrt(2.0 * G * H0) * E ** np.arange(len(ref_t))
    worst, notes, ok = 0.0, [], True
    for r in runs:
        why = incomplete(case, r)
        if why is not None:
            return Score("fail", note=f"h = {r.h:g}: {why}")
        e_h = float(np.max(np.abs(r.column("ball.h") - reference(r.time)["ball.h"])))
        if not math.isfinite(e_h):
            return Score("fail", note=f"h = {r.h:g}: non-finite height")
        found = np.array(_impacts(r))
        if len(found) != len(ref_t):
            ok = False
            notes.append(f"h = {r.h:g}: {len(found)} impacts reported, the closed form has {len(ref_t)}")
            e_t = math.inf
        else:
            e_t = float(np.max(np.abs(found - ref_t) * speeds))
        bounces = int(round(float(r.column("ball.bounces")[-1]))) if "ball.bounces" in r.values else -1
        if bounces != len(ref_t) - 1:
            ok = False
            notes.append(f"h = {r.h:g}: {bounces} rebounds counted, expected {len(ref_t) - 1}")
        ok = ok and e_h <= TOL and e_t <= TOL
        worst = max(worst, e_h, e_t if math.isfinite(e_t) else 0.0)
        dt = float(np.max(np.abs(found - ref_t))) if len(found) == len(ref_t) else math.nan
        notes.append(f"h = {r.h:g}: max |h - h_ref| = {e_h:.1e} m, max |dt_k| w_k = {e_t:.1e} m "
                     f"(max |dt_k| = {dt:.1e} s)")
    return Score("pass" if ok else "fail", max_error=worst, note="; ".join(notes))


CASE = Case(
    name="state-event",
    title="Model Exchange: a bouncing ball's impacts as state events",
    description=" ".join(__doc__.split()),
    criterion=f"run as Model Exchange; at every step, max |h - h_ref| <= {TOL:g} m at the communication "
              f"points, {len(impact_times(H0, G, E, V_MIN))} impacts reported with max |dt_k| w_k <= {TOL:g} m, "
              f"{len(impact_times(H0, G, E, V_MIN)) - 1} rebounds counted",
    parts=[Part("ball", BALL, {"h0": H0, "g": G, "e": E, "v_min": V_MIN}, interface="me")],
    connections=[],
    stop_time=2.0,
    steps=(0.01, 0.1),
    outputs=("ball.h", "ball.v", "ball.bounces"),
    score=_score,
    reference_note="closed form: parabolas between impacts t_1 = sqrt(2 h0/g), t_{k+1} = t_k + 2 e^k sqrt(2 g h0)/g",
)
