"""Benchmark: a 60 s closed-loop flight of the testbed (plant + PhysicalLQR + signals).

Three ways, same experiment (``systems/testbed_physical_lqr.ssd``):

* pure cores in process (``experiments.inprocess.run_loop``);
* a minimal hand-written fmpy loop over the four FMUs (the floor for any
  master built on fmpy);
* the ``cosim`` master (Gauss-Seidel and Jacobi).

Prints wall time, microseconds per macro step and the real-time factor,
best of ``repeat`` runs. Target (issue 2): the FMU flight at least 200x
faster than real time (under 0.3 s for 60 s).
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


def main(fmu_dir: Path = ROOT / "fmus", repeat: int = 5) -> list[tuple[str, float]]:
    rows = [
        ("pure cores in process", min(run_cores() for _ in range(repeat))),
        ("minimal fmpy loop, 4 FMUs", min(run_minimal_fmpy(fmu_dir) for _ in range(repeat))),
        ("cosim master, gauss-seidel", min(run_master(fmu_dir, "gauss-seidel") for _ in range(repeat))),
        ("cosim master, jacobi", min(run_master(fmu_dir, "jacobi") for _ in range(repeat))),
    ]
    n = int(round(STOP / H))
    print(f"testbed closed loop, {STOP:.0f} s flight = {n} macro steps of {H} s (best of {repeat})")
    print(f"{'run':30s} {'wall [s]':>9s} {'us/step':>9s} {'x real time':>12s}")
    for name, el in rows:
        print(f"{name:30s} {el:9.3f} {el / n * 1e6:9.0f} {STOP / el:12.0f}")
    return rows


if __name__ == "__main__":
    main()
