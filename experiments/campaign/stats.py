"""Statistics of a campaign: medians with 95 % bootstrap intervals, success
rates, and the papers' comparative claims as paired comparisons over plants.

* Interval of a statistic: percentile bootstrap, ``B`` resamples (default
  2000) of the flights with replacement, the 2.5 % and 97.5 % quantiles of the
  resampled statistic.
* Medians are over the flights that ran to their end: ``ok`` ones and those
  failed only because they touched a mechanical stop (their metrics exist;
  the success rate counts them as failed). In the pulses scenario the 20 V
  pulses push every controller into the stops, as in the main job.
* A claim compares controllers on the SAME plants (flight k of every
  controller flies plant k): for each plant it holds or not; we give the
  fraction of plants where it holds with a bootstrap interval (resampling
  plants), and for every pairwise difference behind it the mean over the
  plants where both flights ran to their end, with a paired bootstrap
  interval. Outcomes are ordered: an FMU failure (no metrics) is worse than
  touching a stop, which is worse than any value; the claim holds on a plant
  when the claimed-better controller's outcome is strictly better.
* Resampling uses numpy's generator keyed by (campaign seed, purpose), so
  the same flights give the same intervals.
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from experiments.analysis import AXES
from experiments.numbers import round_sig

B_DEFAULT = 2000
LEVEL = 0.95
#: purposes of the resampling generators (fixed: changing one changes the intervals)
PURPOSE_METRICS, PURPOSE_CLAIMS = 1, 2


def rng_for(seed: int, purpose: int, *more: int) -> np.random.Generator:
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, purpose, *more])


def _finite(x) -> np.ndarray:
    a = np.asarray([np.nan if v is None else float(v) for v in x], dtype=float)
    return a[np.isfinite(a)]


def bootstrap_ci(x, stat: Callable = np.median, rng: np.random.Generator | None = None, B: int = B_DEFAULT,
                 level: float = LEVEL) -> tuple[float, float] | None:
    """Percentile bootstrap interval of ``stat`` (called with ``axis=1``) of the finite values of ``x``."""
    a = _finite(x)
    if a.size == 0:
        return None
    if a.size == 1:
        return float(a[0]), float(a[0])
    rng = rng if rng is not None else np.random.default_rng(0)
    idx = rng.integers(0, a.size, size=(B, a.size))
    s = stat(a[idx], axis=1)
    lo, hi = np.quantile(s, [(1 - level) / 2, 1 - (1 - level) / 2])
    return float(lo), float(hi)


def median_ci(x, rng=None, B: int = B_DEFAULT) -> dict:
    a = _finite(x)
    return dict(n=int(a.size), median=float(np.median(a)) if a.size else None,
                ci95=bootstrap_ci(a, np.median, rng, B))


def paired_difference(a, b, rng=None, B: int = B_DEFAULT) -> dict:
    """Mean of ``a - b`` over pairs where both are finite, with a paired bootstrap interval."""
    a = np.asarray([np.nan if v is None else float(v) for v in a], dtype=float)
    b = np.asarray([np.nan if v is None else float(v) for v in b], dtype=float)
    ok = np.isfinite(a) & np.isfinite(b)
    d = a[ok] - b[ok]
    return dict(n_pairs=int(ok.sum()), mean=float(d.mean()) if d.size else None,
                median=float(np.median(d)) if d.size else None, ci95=bootstrap_ci(d, np.mean, rng, B))


def fraction(holds: Sequence[bool], rng=None, B: int = B_DEFAULT) -> dict:
    h = np.asarray(holds, dtype=float)
    return dict(n=int(h.size), fraction=float(h.mean()) if h.size else None, ci95=bootstrap_ci(h, np.mean, rng, B))


# ------------------------------------------------------------------ per controller


def _axes_mean(row: dict, prefix: str, none_as: float | None = None) -> float | None:
    v = [row[f"{prefix}_{a}"] for a in AXES]
    if none_as is not None:
        v = [none_as if x is None else x for x in v]
    if any(x is None for x in v):
        return None
    return float(np.mean(v))


def controller_summary(rows: list[dict], metrics: Sequence[str], seed: int, index: int, B: int = B_DEFAULT) -> dict:
    """n, failed, success rate (with interval), failure reasons, and median + interval of every metric
    over the flights that ran to their end (ok, or failed only by touching a stop: its metrics exist)."""
    ok = [r for r in rows if r["status"] == "ok"]
    done = [r for r in rows if completed(r)]
    reasons: dict[str, int] = {}
    for r in rows:
        if r["status"] != "ok":
            key = r["reason"].split(" at t = ")[0]
            reasons[key] = reasons.get(key, 0) + 1
    out = dict(n=len(rows), failed=len(rows) - len(ok),
               success_rate=fraction([r["status"] == "ok" for r in rows], rng_for(seed, PURPOSE_METRICS, index, 0), B),
               failure_reasons=dict(sorted(reasons.items())), metrics={})
    for j, m in enumerate(metrics):
        vals = [r[m] for r in done]
        if all(v is None for v in vals):
            continue
        s = median_ci(vals, rng_for(seed, PURPOSE_METRICS, index, j + 1), B)
        if m.startswith("transient_"):
            s["settled"] = s["n"]
            s["settled_fraction"] = s["n"] / len(done) if done else None
        out["metrics"][m] = s
    return out


# ------------------------------------------------------------------ claims


def _by_flight(rows: list[dict], ctrl: str) -> dict[int, dict]:
    return {r["flight"]: r for r in rows if r["controller"] == ctrl}


def completed(row: dict) -> bool:
    """The flight ran to its end (its metrics exist): ok, or failed only by touching a stop."""
    return row["status"] == "ok" or row["reason"].startswith("hit a mechanical stop")


def _outcome(row: dict, value: Callable[[dict], float | None], scale: float = 1.0, stops_count: bool = True) -> tuple:
    """Order of outcomes, worse is larger: no metrics (an FMU failed) > touched a stop > larger value.

    ``stops_count=False`` ranks a flight that touched a stop by its value alone (for a
    claim about a quantity a stop contact does not bear on, e.g. the steady-state noise)."""
    v = value(row) if completed(row) else None
    if v is None:
        return (1, 1, math.inf)
    # compared at 10 significant digits: a tie summed in another order stays a tie on every machine
    return (0, int(row["stop_contact"] or 0) if stops_count else 0, round_sig(scale * v))


def _claim(key: str, text: str, rows: list[dict], better: Sequence[str], reference: str,
           quantities: Sequence[tuple[str, Callable[[dict], float | None]]], margin: float, seed: int, index: int,
           B: int, stops_count: bool = True) -> dict:
    """On a plant the claim holds if every ``better`` controller has a better outcome than ``reference`` on
    every quantity (smaller; ``better < margin * reference``); see :func:`_outcome` for failed flights."""
    ref = _by_flight(rows, reference)
    bet = {c: _by_flight(rows, c) for c in better}
    flights = sorted(set(ref).intersection(*[set(b) for b in bet.values()]))
    if not flights:
        return dict(key=key, claim=text, status="not evaluated", detail="no common flights")
    holds = [all(_outcome(bet[c][k], fn, 1.0, stops_count) < _outcome(ref[k], fn, margin, stops_count)
                 for c in better for _, fn in quantities)
             for k in flights]
    diffs = []
    j = 0
    for what, fn in quantities:
        for c in better:
            j += 1
            a = [fn(ref[k]) if completed(ref[k]) else None for k in flights]
            b = [fn(bet[c][k]) if completed(bet[c][k]) else None for k in flights]
            d = paired_difference(a, b, rng_for(seed, PURPOSE_CLAIMS, index, j), B)
            d.update(better=c, reference=reference, quantity=f"{what}, {reference} minus {c}")
            diffs.append(d)
    fr = fraction(holds, rng_for(seed, PURPOSE_CLAIMS, index, 0), B)
    lo, hi = fr["ci95"]
    verdict = "holds on most plants" if lo > 0.5 else ("fails on most plants" if hi < 0.5 else "undecided")
    return dict(key=key, claim=text, status="evaluated", n_plants=len(flights), fraction=fr["fraction"],
                ci95=fr["ci95"], verdict=verdict, differences=diffs)


def claims(rows: list[dict], controllers: Sequence[str], scenario: str, hold: float, seed: int,
           B: int = B_DEFAULT) -> list[dict]:
    """The papers' comparative claims that this campaign can test (others: ``not evaluated``, with why)."""
    have = set(controllers)
    out = []
    step_scenario = scenario != "anti_disturbance"

    def need(key, text, ctrls, scen_ok, why_scen):
        miss = [c for c in ctrls if c not in have]
        if miss:
            out.append(dict(key=key, claim=text, status="not evaluated", detail=f"needs {', '.join(miss)}"))
            return False
        if not scen_ok:
            out.append(dict(key=key, claim=text, status="not evaluated", detail=why_scen))
            return False
        return True

    ss = ("mean ss std over axes [deg]", lambda r: _axes_mean(r, "ss_std"))
    text = ("identified-model LQRs (ARX set, RBF-ARX) have smaller steady-state error std and overshoot "
            "than the physical LQR")
    if need("wu-control", text, ("PhysicalLQR", "GainScheduledARX", "RBFARXLQR"), step_scenario,
            "needs a scenario with setpoint steps"):
        out.append(_claim("wu-control", text, rows, ("GainScheduledARX", "RBFARXLQR"), "PhysicalLQR",
                          (ss, ("mean overshoot over axes [deg]", lambda r: _axes_mean(r, "overshoot"))),
                          1.0, seed, 1, B))
    text = "the RBF-ARX LQR settles faster than the ARX model-set LQR (mean transient time over axes)"
    if need("wu-faster", text, ("GainScheduledARX", "RBFARXLQR"), step_scenario, "needs a scenario with setpoint steps"):
        out.append(_claim("wu-faster", text, rows, ("RBFARXLQR",), "GainScheduledARX",
                          ((f"mean transient time over axes [s] (unsettled: {hold:g} s)",
                            lambda r: _axes_mean(r, "transient", none_as=hold)),), 1.0, seed, 3, B))
    text = "the RBF-ARX LQR recovers much faster (>= 20 % shorter) than the physical LQR after pulse disturbances"
    if need("wu-disturbance", text, ("PhysicalLQR", "RBFARXLQR"), scenario == "anti_disturbance",
            "needs the pulses scenario (anti_disturbance)"):
        out.append(_claim("wu-disturbance", text, rows, ("RBFARXLQR",), "PhysicalLQR",
                          (("mean recovery time over axes and pulses [s]", lambda r: _axes_mean(r, "recovery")),),
                          0.8, seed, 4, B))
    text = "an LQG rejects the sensor noise better than the physical LQR (smaller steady-state error std)"
    lqgs = tuple(c for c in ("LQG1", "LQG2") if c in have)
    if need("lqg-noise", text, ("PhysicalLQR",) + (lqgs or ("LQG1",)), step_scenario,
            "needs a scenario with setpoint holds"):
        # the 1-DOF LQG's setpoint kick can touch a stop in the transient: that says nothing
        # of how it rejects noise in the holds, so stop contacts do not decide this claim
        out.append(_claim("lqg-noise", text, rows, lqgs, "PhysicalLQR", (ss,), 1.0, seed, 5, B, stops_count=False))
    return out


def summary(rows: list[dict], controllers: Sequence[str], metrics: Sequence[str], scenario: str, hold: float,
            seed: int, B: int = B_DEFAULT) -> dict:
    per = {c: controller_summary([r for r in rows if r["controller"] == c], metrics, seed, i, B)
           for i, c in enumerate(controllers)}
    return dict(controllers=per, claims=claims(rows, controllers, scenario, hold, seed, B),
                bootstrap=dict(resamples=B, level=LEVEL, method="percentile"))
