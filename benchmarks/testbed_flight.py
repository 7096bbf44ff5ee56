"""Benchmark: a 60 s closed-loop flight of the testbed (plant + PhysicalLQR + signals).

Three ways, same experiment (``systems/testbed_physical_lqr.ssd``):

* pure cores in process (``experiments.inprocess.run_loop``);
* a minimal hand-written fmpy loop over the four FMUs (the floor for any
  master built on fmpy);
* the ``cosim`` master (Gauss-Seidel and Jacobi), on the pythonfmu FMUs and on
  the native FMI 2.0 and FMI 3.0 ones;
* the Python-free C host (``benchmarks/fmi2_host.c``) on the native FMUs.

Prints wall time, microseconds per macro step and the real-time factor,
best of ``repeat`` runs. Targets: the pythonfmu flight at least 200x faster
than real time (under 0.3 s for 60 s); the native flavour at least 5x faster than
the pythonfmu one through our master, and under 2 ms in the C host.
"""
from __future__ import annotations

import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STOP = 60.0
H = 0.1


def _experiment():
    from experiments.systems import PHYSICAL_LQR_STEPS

    return PHYSICAL_LQR_STEPS


def run_cores() -> None:
    from controller_fmu.physical_lqr import PhysicalLQRController, design_physical_lqr
    from experiments.inprocess import run_loop
    from plant_model.params import TestbedParams
    from plant_model.testbed import TestbedPlant
    from signals.schedule import PulseSchedule, SetpointSchedule

    e = _experiment()
    u0 = [e.system().component("controller").parameters[f"u_start_{v}"] for v in ("Vf", "Vr", "Vl", "Vb")]
    design = design_physical_lqr()
    t0 = time.perf_counter()
    run_loop(TestbedPlant(TestbedParams(), seed=e.seed), PhysicalLQRController(design, u0),
             SetpointSchedule.parse(e.schedule), PulseSchedule.parse(e.pulses), STOP)
    return time.perf_counter() - t0


def _system(fmu_dir: Path):
    from benchmarks.minimal_loop import load_system

    return load_system(ROOT / "systems" / f"{_experiment().name}.ssd", fmu_dir)


def run_minimal_fmpy(fmu_dir: Path) -> float:
    """Minimal Gauss-Seidel loop (:func:`benchmarks.minimal_loop.run_minimal_loop`):
    no recording beyond reading the values it passes on; instantiation and
    initialization included in the time."""
    from benchmarks.minimal_loop import run_minimal_loop

    return run_minimal_loop(_system(fmu_dir), STOP, H, include_init=True)


def run_master(fmu_dir: Path, algorithm: str) -> float:
    import cosim

    system = _system(fmu_dir)
    t0 = time.perf_counter()
    cosim.simulate(system, stop_time=STOP, step=H, algorithm=algorithm)
    return time.perf_counter() - t0


def run_c_host(fmu_dir: Path, repeat: int) -> tuple[float, float]:
    """(initialization, stepping) seconds of the best of ``repeat`` C-host runs."""
    import tempfile

    from benchmarks.c_host import build_host, time_host, write_plan

    with tempfile.TemporaryDirectory() as tmp:
        exe = build_host(Path(tmp) / "fmi2_host")
        plan, _ = write_plan(_system(fmu_dir), fmu_dir, Path(tmp), int(round(STOP / H)))
        return min((time_host(exe, plan) for _ in range(repeat)), key=lambda r: r[1])


def main(fmu_dir: Path = ROOT / "fmus", repeat: int = 5) -> list[tuple[str, float]]:
    rows = [
        ("pure cores in process", min(run_cores() for _ in range(repeat))),
        ("minimal fmpy loop, 4 FMUs", min(run_minimal_fmpy(fmu_dir) for _ in range(repeat))),
        ("cosim master, gauss-seidel", min(run_master(fmu_dir, "gauss-seidel") for _ in range(repeat))),
        ("cosim master, jacobi", min(run_master(fmu_dir, "jacobi") for _ in range(repeat))),
    ]
    native, fmi3 = fmu_dir / "native", fmu_dir / "fmi3"
    if (native / "QuadrotorTestbed.fmu").exists():
        rows += [
            ("native: minimal fmpy loop", min(run_minimal_fmpy(native) for _ in range(repeat))),
            ("native: cosim gauss-seidel", min(run_master(native, "gauss-seidel") for _ in range(repeat))),
            ("native: cosim jacobi", min(run_master(native, "jacobi") for _ in range(repeat))),
        ]
        if (fmi3 / "QuadrotorTestbed.fmu").exists():
            rows.append(("fmi3: cosim gauss-seidel", min(run_master(fmi3, "gauss-seidel") for _ in range(repeat))))
        init, stepping = run_c_host(native, repeat)
        rows.append(("native: C host, stepping only", stepping))
    n = int(round(STOP / H))
    print(f"testbed closed loop, {STOP:.0f} s flight = {n} macro steps of {H} s (best of {repeat}; "
          "initialization included except for the C host)")
    print(f"{'run':30s} {'wall [s]':>9s} {'us/step':>9s} {'x real time':>12s}")
    for name, el in rows:
        print(f"{name:30s} {el:9.4f} {el / n * 1e6:9.1f} {STOP / el:12.0f}")
    by = dict(rows)
    if "native: cosim gauss-seidel" in by:
        print(f"native vs pythonfmu through cosim gauss-seidel: "
              f"{by['cosim master, gauss-seidel'] / by['native: cosim gauss-seidel']:.1f}x faster (goal >= 5x); "
              f"C host: {by['native: C host, stepping only'] * 1e3:.2f} ms stepping + {init * 1e3:.1f} ms "
              "loading and initialization (goal <= 2 ms)")
    return rows


if __name__ == "__main__":
    main()
