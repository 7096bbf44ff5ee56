"""The papers' claims, each checked against our numbers.

Every claim has its source, our verdict (``supported``, ``not supported``,
``not evaluated``) and the figures the verdict rests on. A claim is
``not evaluated`` when the results it needs are missing from the run.
Every comparison behind a verdict is made on the numbers at 10 significant
digits (:func:`experiments.numbers.less`), so a tie summed in another order
cannot flip it on another machine.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from experiments.numbers import less
from experiments.report import Section, Table, fmt

AXES = ("pitch", "roll", "yaw")


def _tab(res, ctrl, kind, name):
    try:
        return [res["testbed"][ctrl][kind]["tables"][a][name] for a in AXES]
    except KeyError:
        return None


def _mean(v):
    v = [x for x in (v or []) if x is not None]
    return float(np.mean(v)) if v else None


def _recovery(res, ctrl):
    try:
        ps = res["testbed"][ctrl]["anti_disturbance"]["pulses"]
    except KeyError:
        return None
    vals = [p[f"{a}_recovery"] for p in ps for a in AXES]
    # a pulse not recovered before the next one counts as the full 7 s window
    return float(np.mean([7.0 if v is None else v for v in vals]))


def _c_identified_better_than_physical(res):
    s = res.get("identification", {})
    v = s.get("identified_beat_physical") if isinstance(s, dict) else None
    if v is None:
        return None, "identification results missing"
    return bool(v), s.get("identified_beat_physical_detail", "")


def _c_models_better_control(res):
    phys = _tab(res, "PhysicalLQR", "simultaneous", "ss_std")
    arx = _tab(res, "GainScheduledARX", "simultaneous", "ss_std")
    rbf = _tab(res, "RBFARXLQR", "simultaneous", "ss_std")
    if not (phys and arx and rbf):
        return None, "needs PhysicalLQR, GainScheduledARX and RBFARXLQR runs"
    po, ao, ro = (_tab(res, k, "simultaneous", "overshoot") for k in ("PhysicalLQR", "GainScheduledARX", "RBFARXLQR"))
    ok = (less(_mean(arx), _mean(phys)) and less(_mean(rbf), _mean(phys)) and less(_mean(ao), _mean(po))
          and less(_mean(ro), _mean(po)))
    return ok, (f"mean ss std physical {fmt(_mean(phys))}, ARX {fmt(_mean(arx))}, RBF-ARX {fmt(_mean(rbf))} deg; "
                f"mean overshoot {fmt(_mean(po))}, {fmt(_mean(ao))}, {fmt(_mean(ro))} deg")


#: hold after each switch of the simultaneous experiment [s]: a transition that never
#: settles counts with this (a lower bound of its transient time)
SIMULTANEOUS_HOLD = 20.0


def _transient_all_seeds(res, ctrl):
    try:
        seeds = res["testbed"][ctrl]["simultaneous"]["per_seed"]
    except KeyError:
        return None, 0
    vals = [s["tables"][a]["transient_time"] for s in seeds for a in AXES]
    unsettled = sum(v is None for v in vals)
    return float(np.mean([SIMULTANEOUS_HOLD if v is None else v for v in vals])), unsettled


def _c_rbf_faster_than_arx(res):
    arx, na = _transient_all_seeds(res, "GainScheduledARX")
    rbf, nr = _transient_all_seeds(res, "RBFARXLQR")
    if arx is None or rbf is None:
        return None, "needs GainScheduledARX and RBFARXLQR runs"
    note = (f" ({na} and {nr} axis-seed cases never settled, counted as {SIMULTANEOUS_HOLD:g} s)"
            if na or nr else "")
    return less(rbf, arx), (f"mean transient time over axes and seeds ARX {fmt(arx)} s, "
                       f"RBF-ARX {fmt(rbf)} s{note}")


def _c_rbf_recovers_faster(res):
    p, r = _recovery(res, "PhysicalLQR"), _recovery(res, "RBFARXLQR")
    if p is None or r is None:
        return None, "needs PhysicalLQR and RBFARXLQR anti-disturbance runs"
    # "much faster": we ask for at least 20 % shorter mean recovery
    return less(r, 0.8 * p), (f"mean recovery physical {fmt(p)} s, RBF-ARX {fmt(r)} s (8 pulses x 3 axes x seeds; "
                         "'much faster' read as at least 20 % shorter)")


def _c_lqg_rejects_noise(res):
    phys = _tab(res, "PhysicalLQR", "simultaneous", "ss_std")
    out = []
    for k in ("LQG1", "LQG2"):
        v = _tab(res, k, "simultaneous", "ss_std")
        if v:
            out.append((k, _mean(v)))
    if not phys or not out:
        return None, "needs PhysicalLQR and LQG runs"
    return all(less(v, _mean(phys)) for _, v in out), (f"mean ss std physical {fmt(_mean(phys))} deg, "
                                                  + ", ".join(f"{k} {fmt(v)} deg" for k, v in out))


def _from_quad6(key):
    def f(res):
        q = res.get("quad6_study")
        if not isinstance(q, dict) or key not in q.get("claims", {}):
            return None, "6-DOF study results missing"
        c = q["claims"][key]
        return c["verdict"], c["detail"]
    return f


def _c_rbf_close_to_arx(res):
    s = res.get("identification", {})
    if not isinstance(s, dict) or "rbf_close_to_arx" not in s:
        return None, "identification results missing"
    import numpy as np

    a, r = np.mean(s["tables"]["arx"]["std"]), np.mean(s["tables"]["rbfarx"]["std"])
    return s["rbf_close_to_arx"], f"mean residual std ARX model-set {a:.3f} deg, one RBF-ARX model {r:.3f} deg"


CLAIMS: list[tuple[str, str, Callable]] = [
    ("wu-models", "Wu et al. 2013, Tables 2-4: the ARX model-set and the RBF-ARX model predict better than "
     "the physical model in all 16 working regions.", _c_identified_better_than_physical),
    ("wu-rbf-close", "Wu et al. 2013, Table 4: one MIMO RBF-ARX model has modelling accuracy close to the "
     "16-model ARX set (within 20 % in mean residual std).", _c_rbf_close_to_arx),
    ("wu-control", "Wu et al. 2013, Tables 5-6: the ARX model-set and RBF-ARX LQRs show much better control "
     "than the physical-model LQR (smaller steady-state error and overshoot).", _c_models_better_control),
    ("wu-faster", "Wu et al. 2013, Table 7: the RBF-ARX LQR settles faster than the ARX model-set LQR.",
     _c_rbf_faster_than_arx),
    ("wu-disturbance", "Wu et al. 2013, Fig. 23: the RBF-ARX LQR stabilises the testbed much faster than the "
     "physical-model LQR after pulse disturbances.", _c_rbf_recovers_faster),
    ("lqg-noise", "Issue 5 (testbed): an LQG rejects the sensor noise better than the physical LQR "
     "(smaller steady-state error std).", _c_lqg_rejects_noise),
    ("islam-2dof", "Islam et al.: the 2-DOF LQG keeps every axis under 5 % RMSE with disturbance and noise.",
     _from_quad6("2dof_under_5pct")),
    ("islam-lqr", "Islam et al.: the LQR cannot reject the disturbance (largest error under disturbance).",
     _from_quad6("lqr_worst_with_disturbance")),
    ("islam-effort", "Islam et al.: the 1-DOF LQG needs remarkably high control effort; the 2-DOF LQG the least.",
     _from_quad6("effort_order")),
]


def evaluate(results: dict) -> list[dict]:
    out = []
    for key, text, fn in CLAIMS:
        try:
            verdict, detail = fn(results)
        except (KeyError, TypeError, ValueError) as e:
            verdict, detail = None, f"could not evaluate: {type(e).__name__}: {e}"
        out.append(dict(key=key, claim=text,
                        verdict="not evaluated" if verdict is None else ("supported" if verdict else "not supported"),
                        detail=detail))
    return out


def _campaign_cells(c: dict | None) -> list[str]:
    if c is None:
        return ["-", "-"]
    if c.get("status") != "evaluated":
        return ["not evaluated", c.get("detail", "")]
    lo, hi = c["ci95"]
    frac = f"{fmt(c['fraction'])} [{fmt(lo)}, {fmt(hi)}] of {c['n_plants']} plants ({c['verdict']})"
    diffs = "; ".join(f"{d['quantity']}: {fmt(d['mean'])} [{fmt(d['ci95'][0]) if d['ci95'] else '-'}, "
                      f"{fmt(d['ci95'][1]) if d['ci95'] else '-'}]" for d in c["differences"])
    return [frac, diffs]


_WORDS = ("no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten")


def _count(n: int, noun: str = "seed", words: bool = False) -> str:
    """``"3 seeds"`` (``words``: ``"three seeds"``), ``"1 seed"``."""
    count = _WORDS[n] if words and 0 <= n < len(_WORDS) else str(n)
    return f"{count} {noun}{'' if n == 1 else 's'}"


def section(claims: list[dict], campaign: list[dict] | None = None, n_seeds: int = 3) -> Section:
    """The claims table; with ``campaign`` (the campaign's claims, by key) two more columns: the
    fraction of sampled plants where the claim holds and the paired differences, 95 % intervals.
    ``n_seeds``: how many plant seeds the verdicts stand on (the main job's ``--seeds``)."""
    if campaign is None:
        return Section("Claims of the two papers, checked", paragraphs=[
            "Each claim with our verdict and the numbers behind it."],
            tables=[Table("Claims", ["claim", "verdict", "our numbers"],
                          [[c["claim"], c["verdict"], c["detail"]] for c in claims])])
    by_key = {c["key"]: c for c in campaign}
    return Section("Claims of the two papers, checked", paragraphs=[
        f"Each claim with our verdict on the {_count(n_seeds, 'plant seed', words=True)} of the nominal plant "
        "and the numbers behind it; beside it, where the robustness campaign can test it, the fraction of "
        "the campaign's sampled plants where it holds and the paired differences (mean over plants, "
        "positive in the claim's direction), each with a 95 % bootstrap interval."],
        tables=[Table("Claims", ["claim", f"verdict ({_count(n_seeds)})", f"our numbers ({_count(n_seeds)})",
                                 "campaign: holds on", "campaign: paired differences"],
                      [[c["claim"], c["verdict"], c["detail"], *_campaign_cells(by_key.get(c["key"]))]
                       for c in claims])])
