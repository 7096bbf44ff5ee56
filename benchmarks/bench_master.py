"""Benchmark of the cosim master: cost per macro step against a hand-written
minimal fmpy loop over the same FMUs and against libcosim on the same SSP
file; the cost of the master's options; 1,000 instantiate/run/free cycles
(RSS and open file descriptors before and after).

Experiment: ``systems/testbed_physical_lqr.ssd`` (plant + PhysicalLQR +
setpoints + disturbance), 60 s = 600 macro steps of 0.1 s, best of
``repeat``.  Target (issue 3): the master within 1.3x of the minimal loop.
The cosim rows run the compiled hot loop (:mod:`cosim.executor`, the default
where it applies); "Python plan" is the same loop with ``executor="python"``.

``python -m benchmarks.bench_master [--fmus DIR] [--cycles N]``
"""
from __future__ import annotations

import argparse
import gc
import os
import subprocess
import sys
import sysconfig
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SYSTEM = ROOT / "systems" / "testbed_physical_lqr.ssd"
STOP = 60.0
H = 0.1

_LIBCOSIM = r"""
import sys, time
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
log_output_level(CosimLogLevel.WARNING)
from libcosimpy.CosimExecution import CosimExecution
ex = CosimExecution.from_ssp_file(sys.argv[1])
n = int(sys.argv[2])
t0 = time.perf_counter()
ex.step(n)
print(time.perf_counter() - t0)
"""


def _system(fmu_dir: Path):
    from benchmarks.minimal_loop import load_system

    return load_system(SYSTEM, fmu_dir)


def run_minimal(fmu_dir: Path) -> float:
    """The floor: a hand-written Gauss-Seidel fmpy loop over the same four FMUs
    (:func:`benchmarks.minimal_loop.run_minimal_loop`), no recording; seconds of the 600 steps."""
    from benchmarks.minimal_loop import run_minimal_loop

    return run_minimal_loop(_system(fmu_dir), STOP, H)


def run_master(fmu_dir: Path, algorithm: str, **options) -> float:
    """Seconds for the 600 macro steps (initialization excluded, as in the others)."""
    import cosim

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cosim.UnconnectedInputWarning)
        sim = cosim.Simulation(_system(fmu_dir), stop_time=STOP, step=H, algorithm=algorithm, **options)
    with sim:
        sim.initialize()
        t0 = time.perf_counter()
        sim.step(int(round(STOP / H)))
        return time.perf_counter() - t0


def run_libcosim(fmu_dir: Path) -> float | None:
    """Seconds for the 600 steps in libcosim on the SSP cosim writes; None without libcosimpy."""
    import cosim

    try:
        import libcosimpy  # noqa: F401
    except ImportError:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        ssp = cosim.write_ssp(_system(fmu_dir), Path(tmp) / "loop.ssp")
        libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
        env = dict(os.environ, LD_PRELOAD=str(libpython), PYTHONPATH=sysconfig.get_paths()["purelib"])
        p = subprocess.run([sys.executable, "-c", _LIBCOSIM, str(ssp), str(int(round(STOP / H)))],
                           capture_output=True, text=True, env=env, timeout=600)
        if p.returncode != 0:
            print(f"libcosim failed: {p.stderr[-500:]}")
            return None
        return float(p.stdout.strip().splitlines()[-1])


def cycles(fmu_dir: Path, n: int = 1000) -> dict[str, float]:
    """n instantiate/run(1 s)/free cycles of the closed loop in this process."""
    import cosim

    def rss_mb() -> float:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20

    def fds() -> int:
        return len(os.listdir("/proc/self/fd"))

    system = _system(fmu_dir)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cosim.UnconnectedInputWarning)
        for _ in range(10):
            cosim.Simulation(system, stop_time=1.0).run()
        gc.collect()
        r0, f0, t0 = rss_mb(), fds(), time.perf_counter()
        for _ in range(n):
            cosim.Simulation(system, stop_time=1.0).run()
        gc.collect()
    return {"cycles": n, "seconds": time.perf_counter() - t0, "rss_before": r0, "rss_after": rss_mb(),
            "fds_before": f0, "fds_after": fds()}


def main(fmu_dir: Path = ROOT / "fmus", repeat: int = 5, n_cycles: int = 1000) -> list[tuple[str, float]]:
    n = int(round(STOP / H))
    rows: list[tuple[str, float | None]] = [
        ("minimal fmpy loop (Gauss-Seidel)", min(run_minimal(fmu_dir) for _ in range(repeat))),
        ("cosim gauss-seidel", min(run_master(fmu_dir, "gauss-seidel") for _ in range(repeat))),
        ("cosim gauss-seidel, Python plan", min(run_master(fmu_dir, "gauss-seidel", executor="python")
                                                for _ in range(repeat))),
        ("cosim jacobi", min(run_master(fmu_dir, "jacobi") for _ in range(repeat))),
        ("libcosim (same SSP, Jacobi)", min((run_libcosim(fmu_dir) for _ in range(min(repeat, 3))),
                                           key=lambda v: float("inf") if v is None else v)),
        ("cosim jacobi + call timeout", min(run_master(fmu_dir, "jacobi", call_timeout=10.0) for _ in range(repeat))),
        ("cosim jacobi + on_discard=retry", min(run_master(fmu_dir, "jacobi", on_discard="retry") for _ in range(2))),
    ]
    floor = rows[0][1]
    print(f"testbed closed loop, {n} macro steps of {H} s (best of {repeat}; initialization excluded)")
    print(f"{'run':36s} {'wall [s]':>9s} {'us/step':>9s} {'vs minimal':>11s}")
    for name, el in rows:
        if el is None:
            print(f"{name:36s} {'n/a':>9s}")
            continue
        print(f"{name:36s} {el:9.3f} {el / n * 1e6:9.0f} {el / floor:10.2f}x")
    gs = rows[1][1] / floor
    print(f"target: cosim within 1.3x of the minimal loop -> gauss-seidel {gs:.2f}x: {'met' if gs <= 1.3 else 'MISSED'}")
    if n_cycles:
        c = cycles(fmu_dir, n_cycles)
        grown = c["rss_after"] - c["rss_before"]
        print(f"\n{c['cycles']} instantiate/run(1 s)/free cycles in one process: {c['seconds']:.1f} s; "
              f"RSS {c['rss_before']:.1f} -> {c['rss_after']:.1f} MB (+{grown:.1f} MB, "
              f"{grown * 1024 / c['cycles']:.1f} kB/cycle); open fds {c['fds_before']} -> {c['fds_after']}")
        print("  (pythonfmu 0.7 keeps ~7-20 kB per fmi2Instantiate/fmi2FreeInstance: a class object per "
              "instance; a plain fmpy loop shows the same growth)")
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--fmus", type=Path, default=ROOT / "fmus")
    ap.add_argument("--cycles", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    main(a.fmus, a.repeat, a.cycles)
