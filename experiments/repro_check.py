"""``python -m experiments.repro_check [--out out/repro]``: the whole pipeline under two BLAS kernels (issue 19).

For the default OpenBLAS kernel (with 2 threads) and for ``OPENBLAS_CORETYPE=
Prescott`` (SSE only, 1 thread) - what another x86-64 machine would run -
this does, each in its own folder under ``--out`` and in its own processes
(the two kernels side by side):

1. the whole identification, forced into a fresh cache
   (``experiments.identification.repro full``);
2. the native FMUs from it (``build_fmus.py --flavour native``: the
   controller designs are solved at build time, through LAPACK);
3. the main job on them (``python -m experiments``: every experiment, the
   6-DOF study and the 200-flight campaign).

Then it compares: the identification (orders, AICs to 1e-9 relative, model
parameters to 1e-8), ``tables.md`` and the campaign's ``index.html`` byte for
byte, ``results.json``, ``campaign/flights.csv`` and ``campaign/summary.json``
number for number (1e-9 relative), and says which written files are even the
same bytes. Exit status 0 when everything agrees. ``make repro-check`` runs it
(about 10 minutes on 2 cores: not part of ``make test``; see
docs/reproducibility.md).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from experiments.numbers import RTOL, numbers_close
from experiments.systems import ROOT

KERNELS = {"default": {"OPENBLAS_NUM_THREADS": "2"},
           "prescott": {"OPENBLAS_CORETYPE": "Prescott", "OPENBLAS_NUM_THREADS": "1"}}


def _pipeline(out: Path) -> list[list[str]]:
    py = sys.executable
    return [[py, "-m", "experiments.identification.repro", "full", "--out", str(out / "identification.json"),
             "--cache", str(out / "identification")],
            [py, str(ROOT / "build_fmus.py"), "--dest", str(out / "fmus"), "--flavour", "native"],
            [py, "-m", "experiments", "--out", str(out / "report"), "--fmus", str(out / "fmus" / "native")]]


def _run_all(base: Path) -> dict[str, float]:
    """Both kernels' pipelines side by side; returns the wall time of each."""
    procs = {}
    for name, extra in KERNELS.items():
        out = base / name
        out.mkdir(parents=True, exist_ok=True)
        env = {k: v for k, v in os.environ.items() if not k.startswith(("OPENBLAS_", "OMP_"))}
        env.update(extra, SYSID_CACHE=str(out / "identification"), QF_PLATFORMS="host", PYTHONPATH=str(ROOT))
        script = " && ".join(" ".join(f"'{a}'" for a in cmd) for cmd in _pipeline(out))
        log = open(out / "log.txt", "w")
        proc = subprocess.Popen(["bash", "-c", script], cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
        procs[name] = (proc, time.perf_counter(), log)
    took = {}
    for name, (p, t0, log) in procs.items():
        rc = p.wait()
        log.close()
        took[name] = time.perf_counter() - t0
        if rc != 0:
            raise SystemExit(f"{name}: the pipeline failed (exit {rc}), see {base / name / 'log.txt'}")
    return took


def _csv_rows(path: Path) -> list[dict]:
    from experiments.campaign.report import read_csv

    return read_csv(path)


def compare_runs(a: Path, b: Path) -> list[str]:
    """Every difference between two pipeline folders beyond the tolerances (empty: the same)."""
    from experiments.identification.repro import compare

    problems = []
    ia, ib = (json.loads((d / "identification.json").read_text()) for d in (a, b))
    p, worst = compare(ia, ib)
    problems += [f"identification: {x}" for x in p]
    print(f"identification: largest relative difference AIC {worst['aic']:.2e}, parameters {worst['params']:.2e}")
    ra, rb = a / "report", b / "report"
    for rel in ("tables.md", "campaign/index.html"):
        if (ra / rel).read_bytes() != (rb / rel).read_bytes():
            problems.append(f"{rel}: not the same bytes")
    for rel, load in (("results.json", lambda p: json.loads(p.read_text())),
                      ("campaign/summary.json", lambda p: json.loads(p.read_text())),
                      ("campaign/flights.csv", _csv_rows)):
        problems += [f"{rel}{x}" for x in numbers_close(load(ra / rel), load(rb / rel), RTOL)]
    same = sorted(str(f.relative_to(ra)) for f in ra.rglob("*") if f.is_file()
                  and (rb / f.relative_to(ra)).is_file() and f.read_bytes() == (rb / f.relative_to(ra)).read_bytes())
    differ = sorted(str(f.relative_to(ra)) for f in ra.rglob("*") if f.is_file() and str(f.relative_to(ra)) not in same)
    shown = f": {', '.join(differ[:20])}" if differ else ""
    print(f"written files: {len(same)} the same bytes, {len(differ)} not{shown}")
    return problems


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "repro")
    ap.add_argument("--compare-only", action="store_true", help="compare the folders of an earlier run")
    a = ap.parse_args(argv)
    if not a.compare_only:
        took = _run_all(a.out)
        print("wall time: " + ", ".join(f"{k} {v:.0f} s" for k, v in took.items()) + " (side by side)")
    problems = compare_runs(a.out / "default", a.out / "prescott")
    for p in problems[:50]:
        print("  " + p)
    print("the same numbers under both kernels" if not problems else f"{len(problems)} differences")
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
