"""Checks of the identified-model controller FMUs (GainScheduledARX, RBFARXLQR): the FMU in
closed loop equals its core, its FMU state replays, a damaged model resource fails
initialization with a message naming the file."""
from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from experiments.identification import HOME
from experiments.inprocess import run_loop
from helpers.fmi import open_fmu2
from plant_model.params import TestbedParams
from plant_model.testbed import TestbedPlant, trim
from signals.schedule import PulseSchedule, SetpointSchedule

#: trim voltages at the home posture (the controllers' u_start)
U_HOME = trim(TestbedParams(), HOME[0], HOME[1])[0]
SCHEDULE = "0 22 20 0; 2 33 28 5; 9 7 9 -5; 16 22 20 0"  # crosses several regions


def closed_loop_system(fmu_dir: Path, controller: str, params: dict, seed: int = 5):
    """Setpoints (SCHEDULE), disturbance, plant (``seed``) and ``controller`` from ``fmu_dir``."""
    import cosim

    comps = [cosim.Component("setpoints", fmu_dir / "Setpoints.fmu", {"schedule": SCHEDULE}),
             cosim.Component("disturbance", fmu_dir / "Disturbance.fmu", {}),
             cosim.Component("plant", fmu_dir / "QuadrotorTestbed.fmu", {"seed": seed}),
             cosim.Component("controller", fmu_dir / f"{controller}.fmu",
                             {**params, **{f"u_start_{n}": float(v) for n, v in zip(("Vf", "Vr", "Vl", "Vb"),
                                                                                   U_HOME)}})]
    return cosim.System(f"test_{controller}", comps, step_size=0.1).with_connections_by_name()


def assert_fmu_equals_core(fmu_dir: Path, name: str, core, params: dict, stop: float = 20.0) -> None:
    """The FMU in closed loop with the plant FMU (cosim master) equals the in-process core to 1e-9."""
    import cosim

    res = cosim.simulate(closed_loop_system(fmu_dir, name, params), stop_time=stop, step=0.1)
    ref = run_loop(TestbedPlant(TestbedParams(), seed=5), core, SetpointSchedule.parse(SCHEDULE),
                   PulseSchedule(), stop)
    for n in ("plant.pitch", "plant.roll", "plant.yaw", "controller.Vf", "controller.Vb"):
        assert np.max(np.abs(res[n] - ref[n])) <= 1e-9, n


def assert_fmu_state_replays(fmu_dir: Path, name: str) -> None:
    """get/set and serialized FMU state replay the identical outputs (driven by a fixed input path)."""
    fmu, vr, _ = open_fmu2(fmu_dir / f"{name}.fmu", f"{name.lower()}_state")
    ins = [vr[n] for n in ("pitch", "roll", "yaw", "pitch_ref", "roll_ref", "yaw_ref")]
    outs = [vr[n] for n in ("Vf", "Vr", "Vl", "Vb")]
    try:
        fmu.exitInitializationMode()

        def run(k0, n):
            got = []
            for k in range(k0, k0 + n):
                fmu.setReal(ins, [22.0 + 8 * math.sin(0.05 * k), 20.0 + 5 * math.cos(0.04 * k),
                                  0.3 * math.sin(0.1 * k), 30.0, 25.0, 0.0])
                fmu.doStep(k * 0.1, 0.1)
                got.append(fmu.getReal(outs))
            return got

        run(0, 30)
        st = fmu.getFMUstate()
        blob = fmu.serializeFMUstate(st)
        first = run(30, 40)
        fmu.setFMUstate(st)
        second = run(30, 40)
        fmu.setFMUstate(fmu.deSerializeFMUstate(blob))
        third = run(30, 40)
        assert first == second == third
        fmu.freeFMUstate(st)
    finally:
        fmu.terminate()
        fmu.freeInstance()


def assert_bad_resource_fails(fmu_dir: Path, tmp_path: Path, name: str, resource: str, damage: str,
                              match: str) -> None:
    """A copy of the FMU with its model resource missing/garbage/wrong fails exitInitializationMode
    with fmi2Error and a message naming the file and why."""
    src = fmu_dir / f"{name}.fmu"
    dst = tmp_path / f"{name}.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == f"resources/{resource}":
                if damage == "missing":
                    continue
                data = b"\x00{not json" if damage == "garbage" else json.dumps({"kind": "Other"}).encode()
            zout.writestr(item, data)
    fmu, _, log = open_fmu2(dst, f"{name.lower()}_{damage}")
    try:
        with pytest.raises(FMICallException) as exc:
            fmu.exitInitializationMode()
        assert exc.value.status == 3  # fmi2Error
        text = "\n".join(m for _, m in log)
        assert resource in text and match in text, text
    finally:
        fmu.freeInstance()
