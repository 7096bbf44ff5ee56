"""The testbed closed loop run in process on the pure cores (no FMUs).

Reference semantics for the FMU runs: it reproduces exactly what the master
does with the system ``setpoints, disturbance -> plant <-> controller``
(component names as in ``systems/testbed_*.ssd``), so FMU results can be
checked against it to 1e-9, and it is the baseline of the benchmark.

Gauss-Seidel (the master's default, sources first, then plant, then
controller): during the step ``t_k -> t_k+1`` the plant holds the
controller's output ``u_k`` and the disturbance value at ``t_k+1``; the
controller then samples ``y_k+1`` and ``ref(t_k+1)`` and holds ``u_k+1``.
Jacobi: every component steps on the values read at ``t_k``.
"""
from __future__ import annotations

from typing import Protocol, Sequence

import numpy as np

from plant_model.testbed import TestbedPlant
from signals.schedule import PulseSchedule, SetpointSchedule

OUTPUT_FIELDS = (
    ["plant." + n for n in ("pitch", "roll", "yaw", "pitch_true", "roll_true", "yaw_true", "stop_contact")]
    + ["controller." + n for n in ("Vf", "Vr", "Vl", "Vb")]
    + ["setpoints." + n for n in ("pitch_ref", "roll_ref", "yaw_ref")]
    + ["disturbance." + n for n in ("dVf", "dVr", "dVl", "dVb")]
)


class Controller(Protocol):
    u: list[float]

    def step(self, y_deg: Sequence[float], ref_deg: Sequence[float]) -> list[float]: ...


def run_loop(plant: TestbedPlant, controller: Controller, setpoints: SetpointSchedule,
             pulses: PulseSchedule, stop_time: float, step: float = 0.1, start_time: float = 0.0,
             algorithm: str = "gauss-seidel") -> np.ndarray:
    """Run the closed loop and return a structured array (``time`` + OUTPUT_FIELDS)."""
    if algorithm not in ("gauss-seidel", "jacobi"):
        raise ValueError(f"algorithm must be 'gauss-seidel' or 'jacobi', got {algorithm!r}")
    n = int(round((stop_time - start_time) / step))
    data = np.zeros(n + 1, dtype=[("time", "f8")] + [(f, "f8") for f in OUTPUT_FIELDS])
    ref = setpoints.value(start_time)
    dv = pulses.value(start_time)
    y = list(plant.y_meas)
    u = list(controller.u)

    def record(k: int, t: float) -> None:
        data[k] = (t, *y, *plant.angles_deg, 1.0 if plant.stop_contact() else 0.0, *u, *ref, *dv)

    record(0, start_time)
    for k in range(n):
        t1 = start_time + (k + 1) * step
        if algorithm == "gauss-seidel":
            ref = setpoints.value(t1)
            dv = pulses.value(t1)
            y = plant.step(u, dv, step)
            u = controller.step(y, ref)
        else:
            u_new = controller.step(y, ref)
            y = plant.step(u, dv, step)
            u = u_new
            ref = setpoints.value(t1)
            dv = pulses.value(t1)
        record(k + 1, t1)
    return data
