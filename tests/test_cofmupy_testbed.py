"""The testbed loop in a host that sets only numbers: cofmupy (PyPI, its own venv) runs the shipped
``systems/testbed_physicallqr_one_by_one.ssd`` on the native FMI 3.0 FMUs and follows the setpoints.

The shipped files configure every FMU with numbers only (the schedules in their numeric form,
see signals/numeric.py), so cofmupy, which cannot set Strings, gets the whole experiment. It
steps on the files' libcosim base step (0.01 s, single-rate Jacobi; the controller samples
every 0.1 s). FMI 3.0 because cofmupy's FMI 2.0 handler sets every value with fmi2SetReal,
which an FMU refuses for an Integer (the seed, the schedule's row count).
"""
from __future__ import annotations

import warnings

import numpy as np

import cosim
from helpers import ROOT

SYSTEM = ROOT / "systems" / "testbed_physicallqr_one_by_one.ssd"


def test_cofmupy_follows_the_setpoints_with_numbers_only(fmu_dir, cofmupy_python, tmp_path):
    from masterbench.masters.cofmupy import run_config, system_config

    system = cosim.load_system(SYSTEM).with_fmu_dir(fmu_dir / "fmi3")
    assert not any(isinstance(v, str) for c in system.components for v in c.parameters.values())
    h, stop = system.osp_base_step, 60.0
    outputs = [f"plant.{a}_true" for a in ("pitch", "roll", "yaw")] + ["plant.stop_contact"] + \
              [f"setpoints.{a}_ref" for a in ("pitch", "roll", "yaw")]
    d = run_config(system_config(system), h, int(round(stop / h)), outputs, tmp_path)
    assert d["error"] is None, d["error"]
    v = {k: np.asarray(x) for k, x in d["values"].items()}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cosim.UnconnectedInputWarning)
        ours = cosim.simulate(system, stop_time=stop)
    rms = {}
    for who, get in (("cofmupy", lambda n: v[n]), ("cosim", lambda n: np.asarray(ours[n]))):
        err = np.concatenate([get(f"plant.{a}_true") - get(f"setpoints.{a}_ref") for a in ("pitch", "roll", "yaw")])
        rms[who] = float(np.sqrt(np.mean(err ** 2)))
    print(f"\ncofmupy (FMI 3.0, Jacobi at {h} s, numbers only): RMS tracking error {rms['cofmupy']:.3f} deg "
          f"(cosim Gauss-Seidel {rms['cosim']:.3f} deg), rows at a stop {int(np.sum(v['plant.stop_contact'] > 0))}")
    assert len(d["time"]) == int(round(stop / h))
    assert np.all(v["plant.stop_contact"] == 0)
    assert rms["cofmupy"] <= 1.25 * rms["cosim"] + 0.2
