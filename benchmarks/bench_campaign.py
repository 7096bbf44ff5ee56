"""Benchmark: a robustness campaign on Dask, 1 and 2 worker processes.

500 flights of the simultaneous scenario (the five testbed controllers x 100
plants, +-20 %, full 45 s flights) on an embedded LocalCluster with 1 and
then 2 single-threaded worker processes. Prints flights per second (cluster
start excluded, reported apart), the parallel efficiency
``rate(2) / (2 rate(1))``, the time 10,000 flights would take at the 2-worker
rate, and every worker's resident memory at the start (cluster up, nothing
loaded), after a warm-up flight of every controller on every worker (FMUs loaded) and at the end.
Also checks that both runs gave the same rows.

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


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmus", type=Path, default=None, help="FMU folder (default fmus/native if complete, else fmus)")
    ap.add_argument("--flights", type=int, default=500, help="flights in all (default 500)")
    a = ap.parse_args(argv)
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
    return dict(rate_1=r1["rate"], rate_2=r2["rate"], efficiency=eff, minutes_10k=10000 / r2["rate"] / 60,
                same_rows=same, rss={w: (r["rss_start"], r["rss_warm"], r["rss_end"]) for w, r in res.items()})


if __name__ == "__main__":
    main()
