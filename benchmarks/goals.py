"""The four speed goals of issue 18 (item 6), measured in one run, side by side.

``python -m benchmarks.goals [--masterbench DIR] [--repeat N] [--skip GOAL ...]``
(``make bench`` runs it last, on the master benchmark it has just run):

1. ``testbed``: the 60 s and 600 s testbed flights (plant + PhysicalLQR + two
   signal FMUs, native FMI 2.0) through ``cosim.simulate`` against the C host
   (``benchmarks/fmi2_host.c``) flying the same plan, both as a user runs
   them: the C host as a whole process (exec, loading the four libraries,
   instantiation, parameters, stepping, printing its rows) on the unzipped
   FMUs, ``cosim.simulate`` as one call from a Python session (reading the
   FMU files, validation, loading, instantiation, initialization, stepping,
   the result). The ratio is taken against the host run with ``--time`` (no
   rows printed: the stricter figure); the host printing its rows is shown too. The ``cosim`` figure is a repeated call (the process has
   extracted the FMU files and built its executor once); the first call of
   the process is printed beside it. Goal: cosim <= 1.5 x C host.
2. ``masterbench``: our master (its best passing variant) the cheapest per
   macro step of every master on every case it passes, read from the master
   benchmark's ``summary.json`` (``--masterbench DIR``; without it the suite
   is run into ``out/masterbench``).
3. ``campaign``: the simultaneous scenario (45 s flights, native FMUs) on 2
   Dask workers, >= 200 flights/s (:func:`benchmarks.bench_campaign.run`),
   with one flight split into setup / simulation / metrics / other, native
   and pythonfmu.
4. ``main``: the main job on the native FMUs
   (``python -m experiments --fmus fmus/native``) <= 10 s wall, its output
   compared byte for byte with the committed ``report/``.

Timings are wall clock, best of ``--repeat`` where repeated (the machine is a
shared 2-core VM: other jobs only make figures larger).
"""
from __future__ import annotations

import argparse
import filecmp
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
NATIVE = ROOT / "fmus" / "native"
MAIN_OUTPUTS = ("results.json", "tables.md", "campaign/flights.csv")


def _c_host_wall(system, stop: float, repeat: int) -> dict:
    """Best of ``repeat`` C-host processes: ``rows`` (wall seconds, the rows printed as CSV),
    ``quiet`` (wall seconds with ``--time``: no rows), and the host's own clock of the quiet
    run, ``init`` (loading and initialization) and ``step`` (stepping)."""
    from benchmarks.c_host import build_host, run_host, write_plan

    n = int(round(stop / system.step_size))
    with tempfile.TemporaryDirectory() as tmp:
        exe = build_host(Path(tmp) / "fmi2_host")
        plan, _ = write_plan(system, NATIVE, Path(tmp), n)
        rows, quiet, cpu = [], [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            out = run_host(exe, plan, check=True)
            rows.append(time.perf_counter() - t0)
            if out.stdout.count("\n") != n + 1:
                raise RuntimeError(f"C host: {out.stdout.count(chr(10))} rows, expected {n + 1}")
            c0 = _children_cpu()
            t0 = time.perf_counter()
            out = run_host(exe, plan, args=("--time",), check=True)
            quiet.append((time.perf_counter() - t0, float(out.stdout.split()[1]), float(out.stdout.split()[3])))
            cpu.append(_children_cpu() - c0)
    best = min(quiet)
    return dict(rows=min(rows), quiet=best[0], init=best[1], step=best[2], cpu=min(cpu))


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def goal_testbed(repeat: int) -> list[dict]:
    """Goal 1 for the 60 s and 600 s flights: rows of (flight, C host, cosim first, cosim best, ratio)."""
    import cosim
    from benchmarks.testbed_flight import _system

    system = _system(NATIVE)
    rows = []
    for stop in (60.0, 600.0):
        t0 = time.perf_counter()
        cosim.simulate(system, stop_time=stop, step=system.step_size)
        first = time.perf_counter() - t0
        best, cpu = [], []
        for _ in range(repeat):
            c0, t0 = time.process_time(), time.perf_counter()
            cosim.simulate(system, stop_time=stop, step=system.step_size)
            best.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        host = _c_host_wall(system, stop, repeat)
        rows.append(dict(stop=stop, host=host["quiet"], host_rows=host["rows"], host_init=host["init"],
                         host_step=host["step"], first=first, cosim=min(best), ratio=min(best) / host["quiet"],
                         cpu=min(cpu), host_cpu=host["cpu"]))
    return rows


def goal_masterbench(summary: Path) -> dict:
    """Goal 2: per case, our cheapest passing variant against the cheapest other passing master."""
    cases = json.loads(summary.read_text())["cases"]
    out = []
    for case in cases:
        passed = {m: s["us_per_step"] for m, s in case["masters"].items()
                  if s["status"] == "pass" and s.get("us_per_step") is not None}
        ours = {m: v for m, v in passed.items() if m.startswith("cosim")}
        others = {m: v for m, v in passed.items() if not m.startswith("cosim")}
        if not ours:
            continue
        mine = min(ours, key=ours.get)
        rival = min(others, key=others.get) if others else None
        out.append(dict(case=case["name"], ours=mine, ours_us=ours[mine], rival=rival,
                        rival_us=others.get(rival), cheapest=rival is None or ours[mine] <= others[rival]))
    return dict(cases=out, met=all(c["cheapest"] for c in out))


def goal_campaign(flights: int) -> dict:
    """Goal 3: 2-worker flights/s on the native FMUs, and one flight's split (native, pythonfmu)."""
    from benchmarks.bench_campaign import flight_split, run

    r2 = run(NATIVE, 2, flights)
    return dict(rate=r2["rate"], flights=r2["flights"], split=flight_split(NATIVE),
                split_py=flight_split(ROOT / "fmus", per=3))


def goal_main() -> dict:
    """Goal 4: the main job in a subprocess: wall and CPU seconds, and whether its outputs equal report/'s."""
    with tempfile.TemporaryDirectory() as tmp:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "experiments", "--out", tmp, "--fmus", str(NATIVE)], cwd=ROOT,
                       check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        same = {f: filecmp.cmp(Path(tmp) / f, ROOT / "report" / f, shallow=False) for f in MAIN_OUTPUTS}
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return dict(wall=wall, cpu=cpu, same=same)


def _yes(flag: bool) -> str:
    return "yes" if flag else "NO"


def _row(goal: str, measured: str, met: bool) -> str:
    return f"{goal:58s} | {measured:46s} | {_yes(met)}"


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.1f} ms"


def report(res: dict) -> list[str]:  # long: one table, four goals, each with its figures
    """The side-by-side table (goal / measured / met) and the detail lines below it."""
    lines = [f"{'goal':58s} | {'measured':46s} | met", "-" * 112]
    detail = []
    for r in res.get("testbed", []):
        lines.append(_row(f"testbed {r['stop']:.0f} s flight: cosim.simulate <= 1.5 x C host",
                          f"{_ms(r['cosim'])} vs {_ms(r['host'])} = {r['ratio']:.2f}x", r["ratio"] <= 1.5))
        detail.append(f"  testbed {r['stop']:.0f} s: C host process {_ms(r['host'])} without rows (its own clock: "
                      f"load+init {r['host_init'] * 1e3:.2f} ms, stepping {r['host_step'] * 1e3:.2f} ms), "
                      f"{_ms(r['host_rows'])} printing its rows; cosim.simulate first call of the process "
                      f"{_ms(r['first'])} (unzip, model descriptions, executor load), repeated {_ms(r['cosim'])}; "
                      f"CPU time: cosim {_ms(r['cpu'])}, C host process {_ms(r['host_cpu'])} "
                      f"({r['cpu'] / max(r['host_cpu'], 1e-9):.2f}x)")
    if "masterbench" in res:
        mb = res["masterbench"]
        worst = [c for c in mb["cases"] if not c["cheapest"]]
        lines.append(_row("masterbench: ours cheapest per macro step where it passes",
                          f"{len(mb['cases']) - len(worst)} of {len(mb['cases'])} cases", mb["met"]))
        for c in mb["cases"]:
            rival = f"{c['rival']} {c['rival_us']:.2f}" if c["rival"] else "no other master passes"
            detail.append(f"  {c['case']:24s} {c['ours']} {c['ours_us']:.2f} us/step vs {rival}"
                          f"{'' if c['cheapest'] else '   <- not cheapest'}")
    if "campaign" in res:
        cp = res["campaign"]
        lines.append(_row("campaign, simultaneous 45 s, native, 2 workers >= 200/s",
                          f"{cp['rate']:.0f} flights/s ({cp['flights']} flights)", cp["rate"] >= 200))
        for name, s in (("native", cp["split"]), ("pythonfmu", cp["split_py"])):
            detail.append(f"  one flight, {name}: {s['total'] * 1e3:.2f} ms = setup {s['setup'] * 1e3:.2f} + "
                          f"simulation {s['simulation'] * 1e3:.2f} + metrics {s['metrics'] * 1e3:.2f} + other "
                          f"{s['other'] * 1e3:.2f} ms (median of {s['flights']})")
    if "main" in res:
        m = res["main"]
        lines.append(_row("main job on the native FMUs <= 10 s wall", f"{m['wall']:.1f} s wall, {m['cpu']:.1f} s CPU",
                          m["wall"] <= 10))
        detail.append("  main job outputs equal to report/: "
                      + ", ".join(f"{f} {_yes(v)}" for f, v in m["same"].items()))
    return lines + [""] + detail


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--masterbench", type=Path, default=None,
                    help="folder of a master benchmark run (summary.json); default: run it into out/masterbench")
    ap.add_argument("--repeat", type=int, default=7, help="best of N for the testbed flights (default 7)")
    ap.add_argument("--flights", type=int, default=500, help="campaign flights (default 500)")
    ap.add_argument("--skip", nargs="*", default=[], choices=["testbed", "masterbench", "campaign", "main"])
    a = ap.parse_args(argv)
    res: dict = {}
    if "testbed" not in a.skip:
        res["testbed"] = goal_testbed(a.repeat)
    if "masterbench" not in a.skip:
        mb = a.masterbench
        if mb is None:
            mb = ROOT / "out" / "masterbench"
            subprocess.run([sys.executable, "-m", "masterbench", "--out", str(mb)], cwd=ROOT, check=True)
        res["masterbench"] = goal_masterbench(mb / "summary.json")
    if "campaign" not in a.skip:
        res["campaign"] = goal_campaign(a.flights)
    if "main" not in a.skip:
        res["main"] = goal_main()
    print("speed goals of issue 18 (item 6); wall clock, best of N where repeated, on a shared machine")
    print("\n".join(report(res)))
    return res


if __name__ == "__main__":
    main()
