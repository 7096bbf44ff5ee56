"""The main job's campaign section: every controller over sampled plants on the simultaneous scenario.

``python -m experiments`` runs :func:`run` after the three-seed experiments:
:data:`FLIGHTS` flights per controller (seeded, :data:`SEED`), +-20 %
spread, on an embedded LocalCluster (one worker per core). To keep
``make demo`` under 5 minutes on a 2-core machine with the pythonfmu FMUs the
flights stop at :data:`STOP_TIME` = 25 s: the first switch of the
simultaneous experiment (region 11 -> 16) and its full 20 s hold; the return
to horizontal is left out. The full campaign is one command away
(``python -m experiments campaign --flights N``).
"""
from __future__ import annotations

from pathlib import Path

from experiments.report import Section

FLIGHTS = 200
SEED = 1
SPREAD = 0.2
STOP_TIME = 25.0
SCENARIO = "simultaneous"


def run(out_dir: Path, fmu_dir: Path, controllers, flights: int = FLIGHTS, workers: int | None = None):
    """Run the campaign into ``out_dir / "campaign"``; returns (Section, summary)."""
    from experiments.campaign import engine, report
    from experiments.campaign.cli import Campaign, run_campaign, write_outputs

    camp = Campaign(tuple(controllers), SCENARIO, int(flights), SPREAD, SEED, Path(fmu_dir).resolve(), STOP_TIME)
    client = engine.connect(workers)
    try:
        rows = run_campaign(camp, client)
    finally:
        try:
            engine.close(client)
        except Exception:  # closing only
            pass
    sub = out_dir / "campaign"
    summ = write_outputs(camp, rows, sub)
    sec = Section("Robustness campaign: every controller over sampled plants", paragraphs=[
        report.describe(camp.settings()) + " The flights stop at 25 s to keep <code>make demo</code> short "
        "(the first switch, region 11 to 16, and its whole 20 s hold). Every flight: "
        "<a href='campaign/flights.csv'>campaign/flights.csv</a>; statistics: "
        "<a href='campaign/summary.json'>campaign/summary.json</a>; the campaign's own page: "
        "<a href='campaign/index.html'>campaign/index.html</a>."],
        tables=report.summary_tables(summ, camp.keys))
    for name, cap in (("distributions.png", "distribution of every metric per controller"),
                      ("transient_cdf.png", "CDF of the transient time"),
                      ("success_vs_parameters.png", "success rate against the most influential parameters")):
        if (sub / name).is_file():
            sec.figures.append((f"campaign/{name}", cap))
    return sec, summ
