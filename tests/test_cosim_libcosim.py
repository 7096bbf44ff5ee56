"""Our Jacobi equals libcosim's on an SSP we write (skipped without libcosimpy).

libcosimpy is not a dependency of the project.  The test runs where the
current interpreter has it, or where ``COSIM_LIBCOSIM_PYTHON`` names an
interpreter that has it (e.g. a separate venv).
"""
from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest

from cosim import Component, Connection, System, simulate, write_ssp

FIXTURES = Path(__file__).parent / "fmu_fixtures" / "cosim"


def _libcosim_python() -> str | None:
    if importlib.util.find_spec("libcosimpy") is not None:
        return sys.executable
    return os.environ.get("COSIM_LIBCOSIM_PYTHON")


LIBCOSIM_PYTHON = _libcosim_python()
pytestmark = pytest.mark.skipif(LIBCOSIM_PYTHON is None, reason="libcosimpy not available")


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> Path:
    dest = tmp_path_factory.mktemp("cosim_fmus")
    subprocess.run([sys.executable, str(FIXTURES / "build_fixtures.py"), str(dest)], check=True)
    return dest


def test_jacobi_matches_libcosim(fmus, tmp_path):
    comps = [
        Component("src", fmus / "CosimFxSource.fmu", {"v0": 1.0, "v1": 1.5, "t_step": 0.3}),
        Component("plant", fmus / "CosimFxLag.fmu", {"T": 0.5, "y0": 1.0}),
        Component("ctl", fmus / "CosimFxSampledGain.fmu", {"k": 0.8, "r": 2.0, "u0": 0.25}),
        Component("gain", fmus / "CosimFxGain.fmu", {"k": -2.0}),
    ]
    conns = [
        Connection("ctl", "u", "plant", "u"),
        Connection("plant", "y", "ctl", "y"),
        Connection("src", "y", "gain", "u"),
    ]
    conns.append(Connection("src", "y", "lag", "u"))
    comps.append(Component("lag", fmus / "CosimFxLag.fmu", {"T": 0.5}))
    # src.y changes from its start value 0 to v0 = 1 in exitInitializationMode:
    # both masters must hand lag the value after initialization.
    system = System("lc", comps, conns, stop_time=2.0, step_size=0.1)
    ssp = write_ssp(system, tmp_path / "lc.ssp")
    ours = simulate(ssp, algorithm="jacobi")
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    env = dict(os.environ, LD_PRELOAD=str(libpython), PYTHONPATH=sysconfig.get_paths()["purelib"])
    out = tmp_path / "libcosim.csv"
    p = subprocess.run([LIBCOSIM_PYTHON, str(FIXTURES / "run_libcosim.py"), str(ssp), str(out), "20"],
                       env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    theirs = np.genfromtxt(out, delimiter=",", names=True, deletechars="")
    assert len(theirs) == 20
    np.testing.assert_allclose(theirs["time"], ours.time[1:], atol=1e-9)
    for name in ours.names:
        np.testing.assert_allclose(theirs[name], ours[name][1:], atol=1e-12, rtol=0, err_msg=name)
