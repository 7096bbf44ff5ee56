"""The testbed experiments of the report (Wu et al. Figs. 7, 10, 12, 18, 20, 22, 23).

Every controller runs the same four experiments, each one SSP system file
``systems/testbed_<controller>_<kind>.ssd``:

* ``one_by_one``: pitch, then roll, then yaw stepped to new values and held;
* ``simultaneous``: all three change at once to a posture whose pitch and
  roll lie several working regions away (region 11 -> 16), hold, return, hold;
* ``anti_disturbance``: +20 V then -20 V pulses of 1 s on each motor input in
  turn, at the horizontal posture;
* ``sweep``: the centre of every one of the 16 working regions in turn
  (serpentine order), to expose where each controller degrades.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from experiments.testbed import TestbedExperiment


@dataclass(frozen=True)
class ControllerEntry:
    """A controller in the comparison.

    ``source`` is the FMU file of a user's own controller (any FMI 2.0
    co-simulation FMU with inputs ``pitch, roll, yaw, pitch_ref, roll_ref,
    yaw_ref`` [deg] and outputs ``Vf, Vr, Vl, Vb`` [V]); ours live in the
    FMU folder as ``<fmu>.fmu``.
    """

    key: str  # name in tables and file names
    fmu: str  # FMU file stem
    label: str
    parameters: dict = field(default_factory=dict)
    source: Path | None = None


def user_controller(spec: str) -> ControllerEntry:
    """Parse ``KEY=PATH.fmu`` (command line ``--controller``) into an entry."""
    key, sep, path = spec.partition("=")
    if not sep or not key.isidentifier() or not path.endswith(".fmu"):
        raise ValueError(f"--controller {spec!r}: expected KEY=PATH.fmu with KEY an identifier")
    src = Path(path).resolve()
    if not src.is_file():
        raise ValueError(f"--controller {spec!r}: no FMU file {src}")
    return ControllerEntry(key, src.stem, f"{key} (user)", source=src)


CONTROLLERS = (
    ControllerEntry("PhysicalLQR", "PhysicalLQR", "physical-model LQR"),
    ControllerEntry("GainScheduledARX", "GainScheduledARX", "ARX model-set, gain-scheduled LQR"),
    ControllerEntry("RBFARXLQR", "RBFARXLQR", "MIMO RBF-ARX global LQR"),
    ControllerEntry("LQG1", "LQG", "LQG, 1-DOF", {"dof": 1}),
    ControllerEntry("LQG2", "LQG", "LQG, 2-DOF", {"dof": 2}),
)

#: region centres of eq. (15): pitch 7, 17, 27, 37; roll 8.75, 16.25, 23.75, 31.25
_P = (7.0, 17.0, 27.0, 37.0)
_R = (8.75, 16.25, 23.75, 31.25)


def _sweep_schedule(hold: float = 10.0, t0: float = 5.0) -> tuple[str, float]:
    rows = ["0 22 20 0"]
    t = t0
    for i, p in enumerate(_P):
        for r in (_R if i % 2 == 0 else tuple(reversed(_R))):
            rows.append(f"{t:g} {p:g} {r:g} 0")
            t += hold
    rows.append(f"{t:g} 22 20 0")
    return "; ".join(rows), t + hold


def _pulses(amplitude: float = 20.0, every: float = 8.0, t0: float = 5.0) -> tuple[str, float]:
    rows = []
    t = t0
    for sign in (1.0, -1.0):
        for i in range(4):
            dv = [0.0] * 4
            dv[i] = sign * amplitude
            rows.append(f"{t:g} 1 " + " ".join(f"{v:g}" for v in dv))
            t += every
    return "; ".join(rows), t + 2.0


SWEEP_SCHEDULE, SWEEP_STOP = _sweep_schedule()
PULSES, PULSES_STOP = _pulses()

KINDS = {
    "one_by_one": dict(schedule="0 22 20 0; 5 32 20 0; 20 32 28 0; 35 32 28 15", stop_time=50.0),
    "simultaneous": dict(schedule="0 22 20 0; 5 34 29 12; 25 22 20 0", stop_time=45.0),
    "anti_disturbance": dict(schedule="0 22 20 0", pulses=PULSES, stop_time=PULSES_STOP),
    "sweep": dict(schedule=SWEEP_SCHEDULE, stop_time=SWEEP_STOP),
}


def experiment(controller: ControllerEntry, kind: str, seed: int = 3) -> TestbedExperiment:
    """The experiment ``kind`` for ``controller``.

    A user's controller starts bumpless only if its FMU declares our
    ``u_start_*`` parameters.
    """
    spec = KINDS[kind]
    bumpless = True
    if controller.source is not None:
        from cosim.fmuinfo import fmu_info

        names = {v.name for v in fmu_info(controller.source).model_description.modelVariables}
        bumpless = all(f"u_start_{v}" in names for v in ("Vf", "Vr", "Vl", "Vb"))
    return TestbedExperiment(name=f"testbed_{controller.key.lower()}_{kind}", controller=controller.fmu,
                             schedule=spec["schedule"], pulses=spec.get("pulses", ""),
                             stop_time=spec["stop_time"], seed=seed, bumpless=bumpless,
                             controller_parameters=dict(controller.parameters),
                             controller_source=controller.source)


def all_experiments(controllers=CONTROLLERS) -> list[tuple[ControllerEntry, str, TestbedExperiment]]:
    return [(c, k, experiment(c, k)) for c in controllers for k in KINDS]
