"""A closed-loop testbed experiment and the co-simulation system it is.

A testbed experiment is four FMUs connected by name -- ``setpoints`` and
``disturbance`` feed ``plant`` and ``controller``, which close the loop --
plus its schedules as FMU parameters. The experiments themselves are in
:mod:`experiments.catalog`; :mod:`experiments.systems` writes their SSP files.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from cosim.system import Component, Connection, System
from plant_model.params import ENCODER_ZERO_DEG, TestbedParams
from plant_model.testbed import trim

ROOT = Path(__file__).resolve().parent.parent
SYSTEMS_DIR = ROOT / "systems"
FMU_REL = Path("..") / "fmus"  # FMU folder as seen from systems/

ANGLES = ("pitch", "roll", "yaw")
REFS = ("pitch_ref", "roll_ref", "yaw_ref")
VOLTS = ("Vf", "Vr", "Vl", "Vb")


@dataclass(frozen=True)
class TestbedExperiment:
    """One closed-loop experiment on the testbed.

    Attributes
    ----------
    name : str
        File stem, e.g. ``testbed_physical_lqr``.
    controller : str
        Controller FMU name (``PhysicalLQR``, ``GainScheduledARX``, ...).
    schedule : str
        Setpoint rows ``"t pitch roll yaw; ..."``.
    pulses : str
        Disturbance rows ``"t_start duration dVf dVr dVl dVb; ..."``.
    stop_time, step : float
        Default experiment.
    seed : int
        Plant noise/turbulence seed.
    bumpless : bool
        Start the controller's integrators at the trim voltages of the start
        posture (as if the rig had been hovering there), see
        :class:`controller_fmu.physical_lqr.PhysicalLQRController`.
    controller_parameters : dict
        Extra parameters of the controller FMU.
    controller_source : Path or None
        FMU file of a controller that is not one of ours (a user's own);
        default ``<fmu_dir>/<controller>.fmu``.
    """

    name: str
    controller: str
    schedule: str
    pulses: str = ""
    stop_time: float = 55.0
    step: float = 0.1
    seed: int = 3
    bumpless: bool = True
    controller_parameters: dict = field(default_factory=dict)
    controller_source: Path | None = None

    def system(self, fmu_dir: Path = FMU_REL, base_dir: Path | None = SYSTEMS_DIR) -> System:
        from signals.schedule import SetpointSchedule

        start = SetpointSchedule.parse(self.schedule).value(0.0)
        ctrl_params: dict = {}
        if self.bumpless:
            Vt, _ = trim(TestbedParams(), start[0], start[1])
            ctrl_params.update({f"u_start_{v}": round(float(x), 6) for v, x in zip(VOLTS, Vt)})
        ctrl_params.update(self.controller_parameters)
        plant_params = {"seed": int(self.seed)}
        if tuple(start) != ENCODER_ZERO_DEG:
            plant_params.update(pitch0=float(start[0]), roll0=float(start[1]), yaw0=float(start[2]))
        # libcosim (a single-rate Jacobi master) runs the loop on a 0.01 s base step: plant and
        # controller every base step (the controller still samples every Ts = 0.1 s, on the
        # plant's newest angles), the signal sources at 0.1 s. Our Gauss-Seidel keeps the 0.1 s
        # step; our Jacobi follows the hints (cosim.System.libcosim_plan).
        fine, coarse = LIBCOSIM_BASE_STEP, self.step
        comps = [
            Component("setpoints", fmu_dir / "Setpoints.fmu", {"schedule": self.schedule}, step_hint=coarse),
            Component("disturbance", fmu_dir / "Disturbance.fmu", {"pulses": self.pulses}, step_hint=coarse),
            Component("plant", fmu_dir / "QuadrotorTestbed.fmu", plant_params, step_hint=fine),
            Component("controller", self.controller_source or fmu_dir / f"{self.controller}.fmu", ctrl_params,
                      step_hint=fine),
        ]
        conns = (
            [Connection("plant", a, "controller", a) for a in ANGLES]
            + [Connection("setpoints", r, "controller", r) for r in REFS]
            + [Connection("controller", v, "plant", v) for v in VOLTS]
            + [Connection("disturbance", "d" + v, "plant", "d" + v) for v in VOLTS]
        )
        return System(name=self.name, components=comps, connections=conns, start_time=0.0,
                      stop_time=self.stop_time, step_size=self.step, base_dir=base_dir,
                      osp_base_step=LIBCOSIM_BASE_STEP)


#: The base step the testbed system files give libcosim and other single-rate Jacobi masters
#: (osp:FixedStepAlgorithm baseStepSize): one tenth of the controllers' sample period.
LIBCOSIM_BASE_STEP = 0.01


#: The foundation experiment: from horizontal to (30, 25, 10) and back.
PHYSICAL_LQR_STEPS = TestbedExperiment(
    name="testbed_physical_lqr", controller="PhysicalLQR",
    schedule="0 22 20 0; 5 30 25 10; 30 22 20 0", stop_time=55.0)
