"""``python -m experiments``: run the shipped experiments through the FMUs and report.

Writes ``out/<experiment>.csv`` and ``.png`` and prints, per transition and
axis, the step-response metrics of DESIGN.md section 6.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from experiments.systems import ROOT, SHIPPED, SYSTEMS_DIR
from metrics.step_response import schedule_metrics


def run(out_dir: Path, fmu_dir: Path) -> int:
    import cosim

    out_dir.mkdir(parents=True, exist_ok=True)
    total = time.perf_counter()
    for i, e in enumerate(SHIPPED, 1):
        t0 = time.perf_counter()
        system = cosim.load_system(SYSTEMS_DIR / f"{e.name}.ssd")
        for c in system.components:
            c.source = fmu_dir / c.source.name
        res = cosim.simulate(system, output=out_dir / f"{e.name}.csv", plot=out_dir / f"{e.name}.png")
        d = res.data
        ms = schedule_metrics(d["time"], {a: d[f"plant.{a}"] for a in ("pitch", "roll", "yaw")},
                              {a: d[f"setpoints.{a}_ref"] for a in ("pitch", "roll", "yaw")})
        print(f"[{i}/{len(SHIPPED)}] {e.name} ({e.controller}): {len(d)} rows, "
              f"{time.perf_counter() - t0:.2f} s -> {out_dir / (e.name + '.csv')}")
        print(f"  {'axis':5s} {'t [s]':>6s} {'step [deg]':>14s} {'overshoot':>9s} {'transient':>9s} "
              f"{'ss std':>7s} {'band':>5s}")
        for m in ms:
            if m.y0 == m.y1:
                continue
            print(f"  {m.axis:5s} {m.t_switch:6.1f} {m.y0:6.1f} -> {m.y1:5.1f} {m.overshoot:9.2f} "
                  f"{m.transient_time:9.1f} {m.ss_std:7.3f} {m.band:5.2f}")
    print(f"done in {time.perf_counter() - total:.1f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "out")
    ap.add_argument("--fmus", type=Path, default=ROOT / "fmus")
    a = ap.parse_args(argv)
    return run(a.out, a.fmus)


if __name__ == "__main__":
    raise SystemExit(main())
