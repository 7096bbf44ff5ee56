"""quadrotor-physical-lqr: the project's testbed plant with the PhysicalLQR controller.

The shipped system ``systems/testbed_physical_lqr.ssd`` (setpoints,
disturbance, plant QuadrotorTestbed with seed 3, controller PhysicalLQR;
h = 0.1 s), run for 20 s.  FMUs: ``fmus/native/`` when built (C, FMI 2.0),
else the pythonfmu ones in ``fmus/`` (then a C host such as libcosim needs
libpython preloaded, which the libcosim adapter does).

Reference: NOT a closed form.  It is this project's own master
(cosim, Gauss-Seidel) on the same FMUs, computed by the suite at run time,
so this case measures agreement with our trajectory, not correctness:
Gauss-Seidel masters should reproduce it to rounding; a Jacobi master
delays the plant -> controller connection by one step and lands within the
stated tolerance only if the loop is insensitive to that delay.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...case import Case, Part, Run, Score, incomplete

ROOT = Path(__file__).resolve().parents[3]
SYSTEM = ROOT / "systems" / "testbed_physical_lqr.ssd"
ANGLES = ("plant.pitch", "plant.roll", "plant.yaw")
TOLERANCE = 1e-9  # deg, against our Gauss-Seidel trajectory


def _parts_and_connections():
    from cosim.ssp import read_ssd

    system = read_ssd(SYSTEM)
    parts = [Part(c.name, None, dict(c.parameters), fmu=Path(c.source).stem) for c in system.components]
    conns = [(f"{k.start_element}.{k.start_connector}", f"{k.end_element}.{k.end_connector}") for k in system.connections]
    return parts, conns, system.step_size


def _score(case: Case, runs: list[Run]) -> Score:
    r = runs[0]
    ref = case.dynamic_reference
    if r.error is not None:
        return Score("fail", note=r.error)
    why = incomplete(case, r)
    if why:
        return Score("fail", note=why)
    if ref is None or ref.error is not None:
        return Score("fail", note="no reference trajectory (our Gauss-Seidel run failed: "
                                  f"{None if ref is None else ref.error})")
    n = min(len(r.time), len(ref.time))
    t, tr = r.time[-n:], ref.time[-n:]
    if np.max(np.abs(t - tr)) > 1e-9:
        return Score("fail", note="time grid differs from the reference")
    err = max(float(np.max(np.abs(r.column(a)[-n:] - ref.column(a)[-n:]))) for a in ANGLES)
    ok = err <= TOLERANCE
    return Score("pass" if ok else "fail", max_error=err,
                 note=f"max |angle - our Gauss-Seidel angle| = {err:.3g} deg over {n} rows")


_PARTS, _CONNS, _H = _parts_and_connections()

CASE = Case(
    name="quadrotor-physical-lqr",
    title="Quadrotor testbed + PhysicalLQR (our trajectory as reference)",
    description=" ".join(__doc__.split()),
    criterion=f"completes 20 s at h = {_H:g} s with pitch, roll, yaw within {TOLERANCE:g} deg of this "
              "project's Gauss-Seidel trajectory (computed at run time; not a closed form)",
    parts=_PARTS,
    connections=_CONNS,
    stop_time=20.0,
    steps=(_H,),
    outputs=ANGLES,
    score=_score,
    timeout=300.0,
    reference_note="our master's Gauss-Seidel run (at run time)",
    reference_master="cosim-gauss-seidel",
)
