"""Output of a campaign: ``flights.csv``, ``summary.json``, ``index.html`` and its plots.

``flights.csv``: one row per (controller, flight), sorted by controller (in
the order of ``--controllers``) then flight; columns
:data:`experiments.campaign.flights.COLUMNS`; floats at 10 significant digits
(:func:`experiments.numbers.round_sig`, written with ``repr``), a missing
value (a transient that never settled, a metric of a failed flight) as an
empty cell; no wall-clock or host column, so
a rerun gives the same bytes. ``summary.json`` (sorted keys) holds the
campaign's settings, the declared distributions, per controller n, failed,
success rate, and median + 95 % bootstrap interval of every metric, and the
claims, every float at 10 significant digits. ``campaign.json`` is what
``campaign-replay`` needs.
"""
from __future__ import annotations

import csv
import html
import io
import json
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from experiments.analysis import AXES
from experiments.campaign.flights import COLUMNS
from experiments.campaign.plants import PARAM_NAMES
from experiments.campaign.stats import completed
from experiments.numbers import round_sig, rounded


def sort_rows(rows: list[dict], controllers: Sequence[str]) -> list[dict]:
    pos = {c: i for i, c in enumerate(controllers)}
    return sorted(rows, key=lambda r: (pos.get(r["controller"], len(pos)), r["controller"], r["flight"]))


def cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return repr(round_sig(v)) if math.isfinite(v) else ""
    return str(v)


def csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([cell(r.get(c)) for c in COLUMNS])
    return buf.getvalue()


_INT = {"flight", "seed", "stop_contact"}
_STR = {"controller", "status", "reason"}


def parse_cell(col: str, s: str):
    if col in _STR:
        return s
    if s == "":
        return None
    return int(s) if col in _INT else float(s)


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return [{k: parse_cell(k, v) for k, v in r.items()} for r in csv.DictReader(f)]


def write_json(path: Path, obj) -> None:
    path.write_text(json.dumps(rounded(obj), indent=1, sort_keys=True, allow_nan=False) + "\n")


# ------------------------------------------------------------------ plots


def _series(rows, ctrl, fn):
    out = []
    for r in rows:
        if r["controller"] == ctrl and completed(r):
            v = fn(r)
            if v is not None and math.isfinite(v):
                out.append(v)
    return out


def _mean_axes(prefix):
    def f(r):
        v = [r[f"{prefix}_{a}"] for a in AXES]
        return None if any(x is None for x in v) else float(np.mean(v))
    return f


def _max_axes(prefix):
    def f(r):
        v = [r[f"{prefix}_{a}"] for a in AXES]
        return None if any(x is None for x in v) else float(np.max(v))
    return f


PLOTTED = (
    ("transient time, longest axis [s]", _max_axes("transient")),
    ("overshoot, largest axis [deg]", _max_axes("overshoot")),
    ("steady-state error std, mean of axes [deg]", _mean_axes("ss_std")),
    ("recovery after pulses, mean of axes [s]", _mean_axes("recovery")),
    ("peak deviation under pulses, largest axis [deg]", _max_axes("peak")),
    ("control effort rms [V]", lambda r: r["effort"]),
)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def distribution_plot(rows, controllers, path: Path) -> Path | None:
    plt = _plt()
    panels = [(t, fn) for t, fn in PLOTTED if any(_series(rows, c, fn) for c in controllers)]
    if not panels:
        return None
    ncol = 2
    nrow = (len(panels) + 1) // 2
    fig, axs = plt.subplots(nrow, ncol, figsize=(11, 3.2 * nrow), squeeze=False)
    for ax, (title, fn) in zip(axs.flat, panels):
        data = [_series(rows, c, fn) for c in controllers]
        pos = [i + 1 for i, d in enumerate(data) if d]
        if pos:
            ax.violinplot([data[i - 1] for i in pos], positions=pos, showmedians=True, widths=0.8)
            ax.boxplot([data[i - 1] for i in pos], positions=pos, widths=0.15, showfliers=False)
        ax.set_xticks(range(1, len(controllers) + 1), controllers, fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
    for ax in list(axs.flat)[len(panels):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=90, metadata={"Software": None})
    plt.close(fig)
    return path


def cdf_plot(rows, controllers, path: Path) -> Path | None:
    plt = _plt()
    fn = _max_axes("transient")
    if not any(_series(rows, c, fn) for c in controllers):
        return None
    fig, ax = plt.subplots(figsize=(7, 4))
    for c in controllers:
        mine = [r for r in rows if r["controller"] == c]
        v = np.sort(_series(rows, c, fn))
        if not mine:
            continue
        y = np.arange(1, v.size + 1) / len(mine)  # unsettled and failed flights never reach the curve
        ax.step(np.concatenate([[0.0], v]), np.concatenate([[0.0], y]), where="post", label=c)
    ax.set_xlabel("transient time, longest axis [s]")
    ax.set_ylabel("fraction of flights settled")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("CDF of the transient time (unsettled and failed flights keep the curve below 1)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90, metadata={"Software": None})
    plt.close(fig)
    return path


def influence(rows, controllers) -> list[tuple[str, float]]:
    """Parameters ranked by their largest |Spearman correlation|, over the controllers, with failure
    (within each controller whose flights both failed and succeeded), or, if no controller has both,
    with the longest-axis transient time (unsettled counted as twice the largest)."""
    from scipy.stats import spearmanr

    per = {c: [r for r in rows if r["controller"] == c] for c in controllers}
    mixed = {c: m for c, m in per.items() if len({r["status"] == "ok" for r in m}) == 2}
    targets = []
    if mixed:
        for m in mixed.values():
            targets.append((m, np.array([0.0 if r["status"] == "ok" else 1.0 for r in m])))
    else:
        for m in per.values():
            v = [_max_axes("transient")(r) for r in m]
            big = max([x for x in v if x is not None], default=1.0) * 2
            targets.append((m, np.array([big if x is None else x for x in v], dtype=float)))
    out = []
    for p in PARAM_NAMES:
        best = 0.0
        for m, y in targets:
            x = np.array([r[p] for r in m], dtype=float)
            if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
                continue
            rho = spearmanr(x, y).statistic
            if math.isfinite(rho):
                best = max(best, float(abs(rho)))
        out.append((p, best))
    return sorted(out, key=lambda t: (-t[1], t[0]))


def success_plot(rows, controllers, ranked, path: Path, top: int = 3, bins: int = 5) -> Path | None:
    plt = _plt()
    if not rows:
        return None
    names = [p for p, _ in ranked[:top]]
    fig, axs = plt.subplots(1, len(names), figsize=(4 * len(names), 3.4), squeeze=False)
    for ax, p in zip(axs.flat, names):
        x_all = np.array([r[p] for r in rows], dtype=float)
        edges = np.linspace(x_all.min(), x_all.max(), bins + 1) if np.ptp(x_all) > 0 else np.array([x_all[0] - 1, x_all[0] + 1])
        mids = 0.5 * (edges[1:] + edges[:-1])
        for c in controllers:
            mine = [r for r in rows if r["controller"] == c]
            x = np.array([r[p] for r in mine], dtype=float)
            ok = np.array([r["status"] == "ok" for r in mine])
            k = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(mids) - 1)
            rate = [ok[k == i].mean() if (k == i).any() else np.nan for i in range(len(mids))]
            ax.plot(mids, rate, marker="o", label=c)
        ax.set_xlabel(p)
        ax.set_ylabel("success rate")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axs.flat[0].legend(fontsize=7)
    fig.suptitle("success rate against the most influential parameters", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90, metadata={"Software": None})
    plt.close(fig)
    return path


def plots(rows, controllers, out_dir: Path, prefix: str = "") -> tuple[list[tuple[str, str]], list]:
    """Write the plots; returns [(file name relative to out_dir, caption)] and the parameter ranking."""
    figs = []
    ranked = influence(rows, controllers)
    for fn, name, cap in (
            (distribution_plot, "distributions.png", "distribution of every metric per controller "
             "(violin, box: quartiles; flights that ran to their end)"),
            (cdf_plot, "transient_cdf.png", "CDF of the transient time")):
        p = fn(rows, controllers, out_dir / f"{prefix}{name}")
        if p is not None:
            figs.append((p.name, cap))
    p = success_plot(rows, controllers, ranked, out_dir / f"{prefix}success_vs_parameters.png")
    if p is not None:
        figs.append((p.name, "success rate against the three most influential parameters (largest |Spearman rho| "
                     "with failure within a controller, or with the transient time if no controller both failed "
                     "and succeeded)"))
    return figs, ranked


# ------------------------------------------------------------------ tables (for index.html and the main report)


def summary_tables(summary: dict, controllers: Sequence[str]):
    from experiments.report import Table, fmt

    hdr = ["controller", "flights", "failed", "success rate [95 % CI]"]
    rows = []
    for c in controllers:
        s = summary["controllers"][c]
        sr = s["success_rate"]
        rows.append([c, s["n"], s["failed"], f"{fmt(sr['fraction'])} {_ci(sr['ci95'])}"])
    t1 = Table("Flights and success rate", hdr, rows)
    metrics = []
    for c in controllers:
        metrics += [m for m in summary["controllers"][c]["metrics"] if m not in metrics]
    mrows = []
    for m in metrics:
        cells = [m]
        for c in controllers:
            s = summary["controllers"][c]["metrics"].get(m)
            cells.append("-" if not s or s["median"] is None else f"{fmt(s['median'])} {_ci(s['ci95'])}"
                         + (f" ({s['n']} settled)" if m.startswith("transient_") else ""))
        mrows.append(cells)
    t2 = Table("Median [95 % bootstrap interval] over the flights that ran to their end", ["metric"] + list(controllers), mrows)
    crows = []
    for cl in summary["claims"]:
        if cl["status"] != "evaluated":
            crows.append([cl["claim"], "-", "not evaluated: " + cl.get("detail", ""), "-"])
            continue
        diffs = "; ".join(f"{d['quantity']}: {fmt(d['mean'])} {_ci(d['ci95'])} over {d['n_pairs']} plants"
                          for d in cl["differences"])
        crows.append([cl["claim"], f"{fmt(cl['fraction'])} {_ci(cl['ci95'])}", cl["verdict"], diffs])
    t3 = Table("Claims: fraction of plants where each holds, paired differences (mean [95 % CI])",
               ["claim", "fraction of plants", "verdict", "paired differences"], crows)
    return [t1, t2, t3]


def _ci(ci) -> str:
    from experiments.report import fmt

    return "[-]" if not ci else f"[{fmt(ci[0])}, {fmt(ci[1])}]"


def write_index(out_dir: Path, settings: dict, summary: dict, controllers, figures, ranked) -> Path:
    from experiments.report import CSS, Table, _html_table, fmt

    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>Robustness campaign</title>"
             f"<style>{CSS}</style></head><body><h1>Robustness campaign: {html.escape(settings['scenario'])}</h1>",
             f"<p>{html.escape(describe(settings))}</p>"]
    parts += [_html_table(t) for t in summary_tables(summary, controllers)]
    parts.append(_html_table(Table("Most influential parameters", ["parameter", "|Spearman rho|"],
                                   [[p, fmt(r)] for p, r in ranked[:8]])))
    for src, cap in figures:
        parts.append(f"<figure><img src='{html.escape(src)}' alt='{html.escape(cap)}'>"
                     f"<figcaption>{html.escape(cap)}</figcaption></figure>")
    parts.append("<p class='note'>Every flight: <a href='flights.csv'>flights.csv</a>; statistics: "
                 "<a href='summary.json'>summary.json</a>. Replay one flight: <code>python -m experiments "
                 "campaign-replay DIR FLIGHT</code>.</p></body></html>")
    p = out_dir / "index.html"
    p.write_text("\n".join(parts))
    return p


def describe(settings: dict) -> str:
    return (f"{settings['flights']} flights per controller of the '{settings['scenario']}' scenario"
            + (f" (stopped at {settings['stop_time']:g} s)" if settings.get("stop_time") else "")
            + f", every uncertain truth-model parameter drawn uniformly within +-{settings['spread'] * 100:g} % of "
            f"its nominal value, campaign seed {settings['seed']}; each flight k flies the same plant for every "
            "controller. A flight that makes an FMU fail (a diverging plant), gives a NaN or touches a "
            "mechanical stop counts as failed; medians are over the flights that ran to their end (including those that touched a stop); intervals are 95 % "
            "percentile bootstrap intervals (claims: resampling plants, paired).")
