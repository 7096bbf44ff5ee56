"""A closed loop exported as one container FMU (fmu-manipulation-toolbox)
runs in fmpy with the same result as our master: parallel mode = Jacobi,
sequential mode = Gauss-Seidel, to within 1e-9."""
from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import pythonfmu.builder  # noqa: F401  (pin the installed pythonfmu: see test_cosim_libcosim.py)

from cosim import Component, Connection, System, UnconnectedInputWarning, simulate
from cosim.container import container_description, container_start_values, export_container

if os.environ.get("CI"):
    import fmu_manipulation_toolbox  # noqa: F401  (a dev dependency: CI must run these tests)
else:
    pytest.importorskip("fmu_manipulation_toolbox")
import fmpy  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TESTBED = ROOT / "systems" / "testbed_physical_lqr.ssd"


@pytest.fixture(scope="module")
def fmus(cosim_fixture_fmus) -> Path:
    """The master's test FMUs (tests/conftest.py)."""
    return cosim_fixture_fmus


def run_container(fmu: Path, stop: float, h: float) -> np.ndarray:
    return fmpy.simulate_fmu(str(fmu), stop_time=stop, output_interval=h,
                             start_values=container_start_values(fmu))


def assert_same(container_result, ours, what):
    assert len(container_result) == len(ours)
    np.testing.assert_allclose(container_result["time"], ours.time, atol=1e-12)
    worst = max(float(np.max(np.abs(container_result[n] - ours[n]))) for n in ours.names)
    print(f"\n{what}: {len(ours.names)} outputs x {len(ours)} rows, largest difference {worst:.3g}")
    for n in ours.names:
        np.testing.assert_allclose(container_result[n], ours[n], atol=1e-9, rtol=0, err_msg=f"{what}: {n}")


@pytest.mark.parametrize("sequential, algorithm", [(False, "jacobi"), (True, "gauss-seidel")])
def test_testbed_loop_as_container_equals_master(fmu_dir, tmp_path, sequential, algorithm):
    from helpers import system_with_fmus

    system = system_with_fmus(TESTBED, fmu_dir)
    # the shipped file sets the schedule in its numeric form; set it as the String form here
    # (a text with spaces: exposed as a container parameter, its value the start)
    sp = system.component("setpoints")
    text = "; ".join(" ".join(repr(float(sp.parameters[f"schedule_{c}_{i}"])) for c in ("t", "pitch", "roll", "yaw"))
                     for i in range(1, int(sp.parameters["schedule_rows"]) + 1))
    sp.parameters = {k: v for k, v in sp.parameters.items() if not k.startswith("schedule_")}
    sp.parameters["schedule"] = text
    fmu = export_container(system, tmp_path / "testbed_loop.fmu", sequential=sequential)
    assert validate_fmu(str(fmu)) == []
    assert container_start_values(fmu)["setpoints.schedule"] == text
    assert (tmp_path / "testbed_loop.json").is_file()
    stop = 4.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnconnectedInputWarning)
        # the container steps every FMU at the system's own step: so does our master with that
        # step given (the file's osp step hints are for libcosim)
        ours = simulate(system, stop_time=stop, algorithm=algorithm, step=system.step_size)
    assert_same(run_container(fmu, stop, system.step_size), ours, f"testbed container ({algorithm})")


def feedthrough_loop(fmus: Path) -> System:
    comps = [
        Component("lag", fmus / "CosimFxLag.fmu", {"T": 0.5}),
        Component("gain", fmus / "CosimFxGain.fmu", {"k": -2.0}),
        Component("src", fmus / "CosimFxSource.fmu", {"v0": 1.0, "v1": 3.0, "t_step": 0.5}),
        Component("plant", fmus / "CosimFxLag.fmu", {"T": 0.3, "y0": 1.0}),
        Component("ctl", fmus / "CosimFxSampledGain.fmu", {"k": 0.8, "r": 2.0, "u0": 0.5}),
    ]
    conns = [Connection("src", "y", "gain", "u"), Connection("gain", "y", "lag", "u"),
             Connection("ctl", "u", "plant", "u"), Connection("plant", "y", "ctl", "y")]
    return System("ft", comps, conns, stop_time=2.0, step_size=0.1)


def test_sequential_container_follows_the_gauss_seidel_order(fmus, tmp_path):
    system = feedthrough_loop(fmus)
    desc, exposed = container_description(system, sequential=True)
    assert [f.split("_", 1)[0] for f in desc["fmu"]] == ["src", "gain", "lag", "plant", "ctl"]
    assert exposed == {}
    for sequential, algorithm in ((True, "gauss-seidel"), (False, "jacobi")):
        fmu = export_container(system, tmp_path / f"ft_{algorithm}.fmu", sequential=sequential)
        ours = simulate(system, algorithm=algorithm)
        assert_same(run_container(fmu, 2.0, 0.1), ours, f"fixture container ({algorithm})")


def test_cli_container_command(fmus, tmp_path):
    from cosim import write_ssd

    ssd = write_ssd(feedthrough_loop(fmus), tmp_path / "ft.ssd")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = tmp_path / "c.fmu"
    p = subprocess.run([sys.executable, "-m", "cosim", "container", str(ssd), "--out", str(out), "--sequential"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr
    assert validate_fmu(str(out)) == []
    ours = simulate(ssd)
    assert_same(run_container(out, 2.0, 0.1), ours, "container from the CLI")
