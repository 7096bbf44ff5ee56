"""Third-party hosts with no Python configuration run the native FMUs (issue 9 item 5).

* a small C host (benchmarks/fmi2_host.c, compiled here: dlopen + the FMI 2.0
  calls, Gauss-Seidel) runs plant + each testbed controller and equals our master;
* libcosim (libcosimpy, a C++ master) runs the native SSP files with neither
  LD_PRELOAD nor PYTHONPATH, and equals our Jacobi;
* an fmu-manipulation-toolbox container of native FMUs, run by fmpy, equals our
  master.
"""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import cosim
from benchmarks.c_host import find_cc, write_plan

ROOT = Path(__file__).resolve().parents[1]
SYSTEMS = ROOT / "systems"
pytestmark = pytest.mark.skipif(find_cc() is None, reason="no C compiler: the native flavours are not built")

TESTBED_LOOPS = ["testbed_physicallqr_simultaneous", "testbed_gainscheduledarx_simultaneous",
                 "testbed_rbfarxlqr_simultaneous", "testbed_lqg1_simultaneous", "testbed_lqg2_simultaneous"]


def _no_python_env() -> dict[str, str]:
    drop = ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")
    return {k: v for k, v in os.environ.items() if k not in drop}


@pytest.fixture(scope="module")
def native_dir(fmu_dir) -> Path:
    d = fmu_dir / "native"
    missing = [n for n in ("QuadrotorTestbed", "PhysicalLQR", "Setpoints", "Disturbance")
               if not (d / f"{n}.fmu").exists()]
    assert not missing, f"native FMUs missing from {d}: {missing}"
    return d


@pytest.fixture(scope="module")
def c_host(c_hosts) -> Path:
    """The FMI 2.0 C host for this machine (tests/conftest.py c_hosts)."""
    return c_hosts(2)


@pytest.mark.parametrize("name", TESTBED_LOOPS)
def test_c_host_runs_every_testbed_controller_equal_to_our_master(name, native_dir, c_host, tmp_path):
    system = cosim.load_system(SYSTEMS / f"{name}.ssd")
    n = 200  # 20 s: both transitions' first part, every controller active
    plan, names = write_plan(system, native_dir, tmp_path, n)
    run = subprocess.run([str(c_host), str(plan)], capture_output=True, text=True, timeout=120,
                         env=_no_python_env(), cwd=tmp_path)
    assert run.returncode == 0, f"C host failed ({run.returncode}):\n{run.stderr[-3000:]}"
    rows = np.array([[float(x) for x in line.split(",")] for line in run.stdout.splitlines()])
    assert rows.shape == (n + 1, len(names) + 1)
    ours = cosim.simulate(system, stop_time=n * system.step_size, fmu_dir=native_dir, algorithm="gauss-seidel")
    worst = 0.0
    for j, col in enumerate(names):
        diff = np.max(np.abs(rows[:, j + 1] - ours[col]))
        worst = max(worst, diff)
    assert np.allclose(rows[:, 0], ours["time"], rtol=0, atol=1e-12)
    print(f"{name}: C host vs cosim, largest difference {worst:.3g}")
    assert worst <= 1e-9


LIBCOSIM_SCRIPT = r"""
import sys, json
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
log_output_level(CosimLogLevel.WARNING)
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimObserver import CosimObserver
ex = CosimExecution.from_ssp_file(sys.argv[1])
obs = CosimObserver.create_last_value()
ex.add_observer(obs)
names = json.loads(sys.argv[2])
slaves = {s.name.decode(): s.index for s in ex.slave_infos()}
refs = {}
for comp, var in names:
    idx = slaves[comp]
    refs.setdefault(idx, {v.name.decode(): v.reference for v in ex.slave_variables(idx)})
rows = []
for k in range(int(sys.argv[3])):
    ex.step(1)
    rows.append([obs.last_real_values(slaves[c], [refs[slaves[c]][v]])[0] for c, v in names])
print(json.dumps(rows))
"""


def test_libcosim_runs_native_ssp_without_python_setup(native_dir, tmp_path):
    pytest.importorskip("libcosimpy")
    import json

    system = cosim.load_system(SYSTEMS / "testbed_physicallqr_simultaneous.ssd")
    ssp = tmp_path / "loop.ssp"
    subprocess.run([sys.executable, "-m", "cosim", "ssp", str(SYSTEMS / "testbed_physicallqr_simultaneous.ssd"),
                    "--out", str(ssp), "--fmu-dir", str(native_dir)], check=True, cwd=ROOT)
    with zipfile.ZipFile(ssp) as z:
        for info in z.infolist():
            if info.filename.endswith(".fmu"):
                with z.open(info) as f, zipfile.ZipFile(f) as fmu:
                    assert not any(n.startswith("resources/") and n.endswith(".py") for n in fmu.namelist()), \
                        f"{info.filename} in the SSP is not the native flavour"
    names = [("plant", "pitch"), ("plant", "roll"), ("plant", "yaw"), ("controller", "Vf"), ("controller", "Vb")]
    n = 1000  # libcosim's base steps (the file's osp:FixedStepAlgorithm, 0.01 s): 10 s
    run = subprocess.run([sys.executable, "-c", LIBCOSIM_SCRIPT, str(ssp), json.dumps(names), str(n)],
                         capture_output=True, text=True, timeout=300, env=_no_python_env())
    assert run.returncode == 0, f"libcosim failed:\n{run.stderr[-3000:]}"
    rows = np.array(json.loads(run.stdout))
    assert system.osp_base_step == 0.01
    # our Jacobi follows the same step hints (cosim.System.libcosim_plan)
    ours = cosim.simulate(system, stop_time=n * system.osp_base_step, fmu_dir=native_dir, algorithm="jacobi")
    assert len(ours) == n + 1
    worst = max(float(np.max(np.abs(rows[:, j] - ours[f"{c}.{v}"][1:]))) for j, (c, v) in enumerate(names))
    print(f"libcosim (no LD_PRELOAD, no PYTHONPATH) vs cosim jacobi on native FMUs: {worst:.3g}")
    assert worst <= 1e-9


@pytest.mark.parametrize("sequential, algorithm", [(False, "jacobi"), (True, "gauss-seidel")])
def test_container_of_native_fmus_equals_our_master(native_dir, tmp_path, sequential, algorithm):
    pytest.importorskip("fmu_manipulation_toolbox")
    import warnings

    import fmpy

    from cosim.container import container_start_values, export_container

    system = cosim.load_system(SYSTEMS / "testbed_rbfarxlqr_simultaneous.ssd", fmu_dir=native_dir)
    fmu = export_container(system, tmp_path / "native_loop.fmu", sequential=sequential)
    stop = 10.0
    got = fmpy.simulate_fmu(str(fmu), stop_time=stop, output_interval=system.step_size,
                            start_values=container_start_values(fmu))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cosim.UnconnectedInputWarning)
        # the container steps every FMU at the system's own step (single rate): so does our master
        # with that step given (the file's osp step hints are libcosim's)
        ours = cosim.simulate(system, stop_time=stop, algorithm=algorithm, step=system.step_size)
    assert len(got) == len(ours)
    worst = max(float(np.max(np.abs(got[n] - ours[n]))) for n in ours.names)
    print(f"container of native FMUs ({algorithm}): {len(ours.names)} outputs x {len(ours)} rows, "
          f"largest difference {worst:.3g}")
    assert worst <= 1e-9
