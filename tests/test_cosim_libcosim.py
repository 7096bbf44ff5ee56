"""Our Jacobi equals libcosim's on the SSP files we write.

libcosimpy is a dev dependency (extra ``interop``), so CI runs these tests;
outside CI they are skipped without it.  They run where the current
interpreter has it, or where ``COSIM_LIBCOSIM_PYTHON`` names an interpreter
that has it (e.g. a separate venv).  libcosim runs in a subprocess with
libpython preloaded (pythonfmu FMUs need it in a C host).
"""
from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import sysconfig
import warnings
from pathlib import Path

import numpy as np
import pytest

# Pin the installed pythonfmu in sys.modules before any FMU runs in-process:
# every pythonfmu FMU bundles a copy in its resources/ (without the binaries),
# and the copy imported first would make the fmu_dir fixture's in-process
# build write FMUs without binaries.
import pythonfmu.builder  # noqa: F401,E402

from cosim import Component, Connection, FmuCallError, System, UnconnectedInputWarning, simulate, write_ssp

FIXTURES = Path(__file__).parent / "fmu_fixtures" / "cosim"


def _libcosim_python() -> str | None:
    if importlib.util.find_spec("libcosimpy") is not None:
        return sys.executable
    return os.environ.get("COSIM_LIBCOSIM_PYTHON")


LIBCOSIM_PYTHON = _libcosim_python()
if LIBCOSIM_PYTHON is None and os.environ.get("CI"):
    raise RuntimeError("CI must run the libcosim tests: install the dev extra (libcosimpy)")
pytestmark = pytest.mark.skipif(LIBCOSIM_PYTHON is None, reason="libcosimpy not available")
ROOT = Path(__file__).resolve().parents[1]
SYSTEMS = sorted((ROOT / "systems").glob("*.ssd"))
N_STEPS = 50  # of each shipped system, compared step by step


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
    theirs = run_libcosim(ssp, 20, tmp_path / "libcosim.csv")
    assert len(theirs) == 20
    np.testing.assert_allclose(theirs["time"], ours.time[1:], atol=1e-9)
    for name in ours.names:
        np.testing.assert_allclose(theirs[name], ours[name][1:], atol=1e-12, rtol=0, err_msg=name)


def run_libcosim(ssp: Path, n_steps: int, out: Path) -> np.ndarray:
    return run_libcosim_many([(ssp, n_steps, out)])[0]


def run_libcosim_many(jobs) -> list[np.ndarray]:
    """Run several (ssp, n_steps, out csv) in ONE libcosim process."""
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    env = dict(os.environ, LD_PRELOAD=str(libpython), PYTHONPATH=sysconfig.get_paths()["purelib"])
    args = [str(x) for ssp, n, out in jobs for x in (ssp, out, n)]
    p = subprocess.run([LIBCOSIM_PYTHON, str(FIXTURES / "run_libcosim.py"), *args],
                       env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return [np.genfromtxt(out, delimiter=",", names=True, deletechars="") for _, _, out in jobs]


@pytest.fixture(scope="module")
def libcosim_runs(fmu_dir, tmp_path_factory):
    """Every shipped system (FMUs from the fmu_dir fixture) written as an SSP
    by cosim, all run in one libcosim process: {(stem, mode): (ours, theirs)}.
    Parameters inline for every system, external .ssv files for the first."""
    from conftest import system_with_fmus

    tmp = tmp_path_factory.mktemp("libcosim")
    jobs, ours = [], {}
    for i, ssd in enumerate(SYSTEMS):
        system = system_with_fmus(ssd, fmu_dir)
        stop = system.start_time + N_STEPS * system.step_size
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnconnectedInputWarning)
            try:
                result = simulate(system, stop_time=stop, algorithm="jacobi")
            except FmuCallError as err:
                # a loop that Jacobi's extra step of delay destabilises until an
                # FMU gives up: compare the steps before the failure
                print(f"\n{ssd.name}: jacobi run stopped early: {str(err).splitlines()[0]}")
                result = err.result
        n = len(result) - 1
        for mode in ("inline", "external") if i == 0 else ("inline",):
            ssp = write_ssp(system, tmp / f"{ssd.stem}_{mode}.ssp", parameters=mode)
            jobs.append((ssp, n, tmp / f"{ssd.stem}_{mode}.csv"))
            ours[(ssd.stem, mode)] = result
    theirs = run_libcosim_many(jobs)
    return {key: (ours[key], th) for key, th in zip(ours, theirs)}


@pytest.mark.parametrize("ssd", SYSTEMS, ids=[p.stem for p in SYSTEMS])
def test_shipped_system_runs_the_same_in_libcosim(ssd, libcosim_runs):
    """The SSP cosim writes for a shipped system runs unchanged in libcosim;
    every output within 1e-9 of our Jacobi master at every step."""
    for (stem, mode), (ours, theirs) in libcosim_runs.items():
        if stem != ssd.stem:
            continue
        n_steps = len(ours) - 1
        assert n_steps >= 5, f"{ssd.name}: fewer than 5 steps to compare"
        assert len(theirs) == n_steps
        np.testing.assert_allclose(theirs["time"], ours.time[1:], atol=1e-9)
        worst = max(float(np.max(np.abs(theirs[n] - ours[n][1:]))) for n in ours.names)
        print(f"\n{ssd.name} ({mode} parameters): {len(ours.names)} outputs x {n_steps} steps, "
              f"largest |libcosim - cosim jacobi| = {worst:.3g}")
        for name in ours.names:
            np.testing.assert_allclose(theirs[name], ours[name][1:], atol=1e-9, rtol=0,
                                       err_msg=f"{ssd.name} ({mode} parameters): {name}")
