"""Benchmark: a robustness campaign on Dask, 1 and 2 worker processes.

500 flights of the simultaneous scenario (the five testbed controllers x 100
plants, +-20 %, full 45 s flights) on an embedded LocalCluster with 1 and
then 2 single-threaded worker processes. Prints flights per second (cluster
start excluded, reported apart), the parallel efficiency
``rate(2) / (2 rate(1))``, the time 10,000 flights would take at the 2-worker
rate, and every worker's resident memory at the start (cluster up, nothing
loaded), after a warm-up flight of every controller on every worker (FMUs loaded) and at the end.
Also checks that both runs gave the same rows.

Then the time of one flight, in one process without Dask, split into its
parts: ``setup`` (the instances from the process's pool, reset, the plant's
parameters, initialization: :attr:`cosim.Simulation.wall_times`),
``simulation`` (the 450 macro steps), ``metrics`` (the main job's analysis
of the rows) and ``other`` (drawing the plant, the result's copy, closing
the run); the median over 20 flights per controller, after one warm-up
flight that loads the FMUs.

Goal of issue 10 with the native FMUs: efficiency >= 0.8 and >= 40 flights/s
on a 2-core machine. ``python -m benchmarks.bench_campaign [--fmus DIR]
[--flights N]``.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _mib(rss: dict) -> str:
    return ", ".join(f"{v / 2**20:.0f}" for _, v in sorted(rss.items()))


def run(fmu_dir: Path, workers: int, flights_total: int, controllers=None) -> dict:
    from experiments.campaign import engine
    from experiments.campaign.cli import default_fmus, make_campaign, run_campaign

    camp = make_campaign(controllers, [], "simultaneous", 1, 0.2, 1, fmu_dir or default_fmus(controllers))
    per = max(1, flights_total // len(camp.controllers))
    t0 = time.perf_counter()
    client = engine.connect(workers)
    client.wait_for_workers(workers, timeout=120)
    t_up = time.perf_counter() - t0
    try:
        rss0 = engine.worker_rss(client)
        from experiments.campaign.flights import run_batch

        warm = [client.submit(run_batch, job, [10**6], workers=[addr], pure=False)  # every worker loads every FMU
                for addr in client.scheduler_info()["workers"] for job in camp.jobs()]
        client.gather(warm)
        rss1 = engine.worker_rss(client)
        full = replace(camp, flights=per)
        t1 = time.perf_counter()
        rows = run_campaign(full, client)
        el = time.perf_counter() - t1
        rss2 = engine.worker_rss(client)
    finally:
        engine.close(client)
    return dict(workers=workers, flights=len(rows), seconds=el, rate=len(rows) / el, startup=t_up,
                rss_start=rss0, rss_warm=rss1, rss_end=rss2, rows=rows, fmus=camp.fmus)


def flight_split(fmu_dir: Path | None, per: int = 20, controllers=None) -> dict:
    """Median seconds of one flight's parts (see the module docstring), one process."""
    import numpy as np

    from experiments.campaign.cli import default_fmus, make_campaign
    from experiments.campaign.flights import FlightRunner, flight_metrics
    from experiments.campaign.plants import draw

    camp = make_campaign(controllers, [], "simultaneous", 1, 0.2, 1, fmu_dir or default_fmus(controllers))
    parts: dict[str, list[float]] = {k: [] for k in ("setup", "simulation", "metrics", "other", "total")}
    with FlightRunner() as runner:
        for job in camp.jobs():
            runner.run(job.system, {"plant": draw(job.seed, 10**6, job.spread).fmu_parameters()})  # loads
            for k in range(per):
                t0 = time.perf_counter()
                plant = draw(job.seed, k, job.spread)
                res = runner.run(job.system, {"plant": plant.fmu_parameters()})
                t1 = time.perf_counter()
                flight_metrics(res.data, job.pulses)
                t2 = time.perf_counter()
                wall = runner.simulation(job.system).wall_times
                parts["setup"].append(wall["setup"])
                parts["simulation"].append(wall["steps"])
                parts["metrics"].append(t2 - t1)
                parts["other"].append(t1 - t0 - wall["setup"] - wall["steps"])
                parts["total"].append(t2 - t0)
    return {k: float(np.median(v)) for k, v in parts.items()} | {"flights": len(parts["total"]),
                                                                 "fmus": camp.fmus}


def _split_line(split: dict) -> str:
    ms = {k: split[k] * 1e3 for k in ("total", "setup", "simulation", "metrics", "other")}
    return (f"one flight (45 s, 450 steps; median of {split['flights']} in one process, no Dask; {split['fmus']}): "
            f"{ms['total']:.2f} ms = setup {ms['setup']:.2f} + simulation {ms['simulation']:.2f} + metrics "
            f"{ms['metrics']:.2f} + other {ms['other']:.2f} ms ({1 / split['total']:.0f} flights/s in one process)")


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmus", type=Path, default=None, help="FMU folder (default fmus/native if complete, else fmus)")
    ap.add_argument("--flights", type=int, default=500, help="flights in all (default 500)")
    ap.add_argument("--split-only", action="store_true", help="only the split of one flight (no Dask)")
    a = ap.parse_args(argv)
    if a.split_only:
        split = flight_split(a.fmus)
        print(_split_line(split))
        return dict(split=split)
    res = {w: run(a.fmus, w, a.flights) for w in (1, 2)}
    r1, r2 = res[1], res[2]
    eff = r2["rate"] / (2 * r1["rate"])
    same = r1["rows"] == r2["rows"]
    print(f"campaign benchmark: {r1['flights']} flights of the simultaneous scenario (45 s each, "
          f"5 controllers x {r1['flights'] // 5} plants), FMUs {r1['fmus']}")
    print(f"{'workers':>8s} {'wall [s]':>9s} {'flights/s':>10s} {'cluster up [s]':>15s} "
          f"{'RSS start / warm / end [MiB per worker]':>42s}")
    for r in (r1, r2):
        print(f"{r['workers']:8d} {r['seconds']:9.1f} {r['rate']:10.2f} {r['startup']:15.1f}   "
              f"{_mib(r['rss_start'])} / {_mib(r['rss_warm'])} / {_mib(r['rss_end'])}")
    print(f"parallel efficiency (2 workers): {eff:.2f}; 10,000 flights at the 2-worker rate: "
          f"{10000 / r2['rate'] / 60:.1f} min; same rows with 1 and 2 workers: {'yes' if same else 'NO'}")
    split = flight_split(a.fmus)
    print(_split_line(split))
    return dict(rate_1=r1["rate"], rate_2=r2["rate"], efficiency=eff, minutes_10k=10000 / r2["rate"] / 60,
                same_rows=same, rss={w: (r["rss_start"], r["rss_warm"], r["rss_end"]) for w, r in res.items()},
                split=split)


if __name__ == "__main__":
    main()
