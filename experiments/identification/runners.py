"""Running the identification experiments: in process or as a co-simulation.

Each experiment is the closed loop ``setpoints, disturbance -> plant <->
PhysicalLQR`` and runs either as a co-simulation of the FMUs
(``runner="cosim"``, :func:`experiment_system` gives the
:class:`cosim.System`) or on the same pure cores in process
(``runner="inprocess"``, :func:`experiments.inprocess.run_loop`, which
reproduces the master's Gauss-Seidel co-simulation bit for bit; it is the
default because it needs no built FMUs and is 50x faster).
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

import cosim
from controller_fmu.physical_lqr import PhysicalLQRController, design_physical_lqr
from experiments.inprocess import run_loop
from plant_model.testbed import TestbedPlant, trim
from signals.schedule import SetpointSchedule, SineWave, SumSignal, WhiteNoise
from sysid.data import TS, IdData
from sysid.regions import region_of

from .definitions import GlobalExperiment, IdentificationConfig, LocalExperiment, default_config

ROOT = Path(__file__).resolve().parents[2]

# ---------------------------------------------------------------------- running
def _physical_design(config: IdentificationConfig):
    return design_physical_lqr(**config.physical_lqr)


def _signals(exp: LocalExperiment | GlobalExperiment):
    noise = WhiteNoise((exp.noise_std,) * 4, exp.noise_seed, TS)
    if isinstance(exp, LocalExperiment):
        return SetpointSchedule.from_rows([(0.0, *exp.setpoint)]), noise, exp.setpoint
    sched = SetpointSchedule.from_rows([(0.0, *exp.offset)])
    sine = SineWave(exp.amplitude, exp.period, exp.phase)
    start = tuple(o + v for o, v in zip(exp.offset, sine.value(0.0)))
    return SumSignal((sched, sine)), noise, start


#: grid of the start voltages [V]: the trim solve's last bits depend on the BLAS kernel
_U_START_GRID = 2.0 ** -30


def _start_voltages(params, pitch: float, roll: float) -> list[float]:
    """The trim voltages at (pitch, roll), on a grid of 2**-30 V (about 1e-9 V) so that they,
    and the experiments that start from them, are the same bits on every machine (issue 19)."""
    V, _ = trim(params, pitch, roll)
    return [float(np.round(v / _U_START_GRID) * _U_START_GRID) for v in V]


def run_experiment(exp: LocalExperiment | GlobalExperiment, config: IdentificationConfig | None = None,
                   runner: str = "inprocess", fmu_dir: Path | str | None = None) -> IdData:
    """Run one experiment and return its recorded data (after ``settle``).

    The plant starts at the first setpoint; the controller's integrators start
    at the plant's trim voltages there (bumpless start: the FMU's
    ``u_start_*`` parameters).

    Parameters
    ----------
    runner : {"inprocess", "cosim"}
        ``"cosim"`` runs :func:`experiment_system` with :func:`cosim.simulate`
        (needs Setpoints, Disturbance, QuadrotorTestbed and PhysicalLQR FMUs
        in ``fmu_dir``, default ``fmus/``); both give the same numbers.
    """
    config = config or default_config()
    params = config.plant_params()
    sched, noise, start = _signals(exp)
    u0 = _start_voltages(params, start[0], start[1])
    n_settle = int(round(exp.settle / TS))
    stop = (n_settle + exp.n_samples) * TS
    if runner == "inprocess":
        plant = TestbedPlant(params, seed=exp.plant_seed, initial_deg=start)
        ctrl = PhysicalLQRController(_physical_design(config), u_start=u0)
        d = run_loop(plant, ctrl, sched, noise, stop, TS)
        get = d.__getitem__
    elif runner == "cosim":
        if config.physical_lqr:
            raise ValueError("runner='cosim' uses the PhysicalLQR.fmu design as built; "
                             f"config.physical_lqr overrides {sorted(config.physical_lqr)} need runner='inprocess'")
        res = cosim.simulate(experiment_system(exp, config, fmu_dir), stop_time=stop, step=TS)
        get = res.__getitem__
    else:
        raise ValueError(f"runner must be 'inprocess' or 'cosim', got {runner!r}")
    # u(t) is what the plant holds from sample t to t+1: the controller output
    # recorded at t plus the disturbance of the step (t, t+Ts], recorded at t+1
    # (Gauss-Seidel: the disturbance FMU steps first and gives its value at t+Ts).
    k0, k1 = n_settle, n_settle + exp.n_samples
    u = np.column_stack([get("controller." + n)[k0:k1] + get("disturbance.d" + n)[k0 + 1:k1 + 1]
                         for n in ("Vf", "Vr", "Vl", "Vb")])
    y = np.column_stack([get("plant." + n)[k0:k1] for n in ("pitch", "roll", "yaw")])
    meta = {"experiment": exp.name, "definition": asdict(exp), "kind": type(exp).__name__,
            "runner": runner, "plant_params": params.to_dict(), "u_start": u0,
            "Ts": TS, "t_first_sample": n_settle * TS,
            "u_definition": "controller output at t plus the disturbance held on (t, t+Ts]",
            "y_definition": "measured plant angles at t (encoder degrees)"}
    if isinstance(exp, LocalExperiment):
        inside = np.array([region_of(p, r) == exp.region for p, r in y[:, :2]])
        meta["fraction_in_region"] = float(inside.mean())
    return IdData(u, y, TS, meta)


def experiment_system(exp: LocalExperiment | GlobalExperiment, config: IdentificationConfig | None = None,
                      fmu_dir: Path | str | None = None):
    """The experiment as a :class:`cosim.System` of FMUs (setpoints, disturbance, plant, controller).

    The plant's truth parameters travel in its ``params_json`` parameter.
    """
    config = config or default_config()
    params = config.plant_params()
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else ROOT / "fmus"
    sched, noise, start = _signals(exp)
    u0 = _start_voltages(params, start[0], start[1])
    if isinstance(exp, LocalExperiment):
        sp = {"schedule": f"0 {exp.setpoint[0]!r} {exp.setpoint[1]!r} {exp.setpoint[2]!r}"}
    else:
        sp = {"schedule": "0 " + " ".join(repr(float(v)) for v in exp.offset)}
        for i, axis in enumerate(("pitch", "roll", "yaw")):
            sp[axis + "_amplitude"] = float(exp.amplitude[i])
            sp[axis + "_period"] = float(exp.period[i])
            sp[axis + "_phase"] = float(exp.phase[i])
    comps = [
        cosim.Component("setpoints", fmu_dir / "Setpoints.fmu", sp),
        cosim.Component("disturbance", fmu_dir / "Disturbance.fmu",
                        {"noise_std": float(exp.noise_std), "noise_seed": int(exp.noise_seed),
                         "noise_period": TS}),
        cosim.Component("plant", fmu_dir / "QuadrotorTestbed.fmu",
                        {"seed": int(exp.plant_seed), "pitch0": float(start[0]), "roll0": float(start[1]),
                         "yaw0": float(start[2]), "params_json": json.dumps(params.to_dict())}),
        cosim.Component("controller", fmu_dir / "PhysicalLQR.fmu",
                        {f"u_start_{n}": float(v) for n, v in zip(("Vf", "Vr", "Vl", "Vb"), u0)}),
    ]
    system = cosim.System(f"identification_{exp.name}", comps, step_size=TS)
    return system.with_connections_by_name()
