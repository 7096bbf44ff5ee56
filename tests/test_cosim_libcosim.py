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
from cosim import load_system as cosim_load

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


@pytest.fixture(scope="module")
def fmus(cosim_fixture_fmus) -> Path:
    """The master's test FMUs (tests/conftest.py)."""
    return cosim_fixture_fmus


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
    return start_libcosim_many([(ssp, n_steps, out)])()[0]


def start_libcosim_many(jobs, processes: int = 1):
    """Start libcosim on several (ssp, n_steps, out csv), the jobs shared among ``processes``
    processes by step count (one start-up each); returns ``wait()`` -> the results in job order.
    Our own runs can go on meanwhile: the machine's other cores take libcosim."""
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    env = dict(os.environ, LD_PRELOAD=str(libpython), PYTHONPATH=sysconfig.get_paths()["purelib"])
    shares: list[list] = [[] for _ in range(processes)]
    for job in sorted(jobs, key=lambda j: -j[1]):  # longest first, to the least loaded process
        min(shares, key=lambda sh: sum(j[1] for j in sh)).append(job)
    procs = []
    for share in shares:
        if share:
            args = [str(x) for ssp, n, out in share for x in (ssp, out, n)]
            procs.append(subprocess.Popen([LIBCOSIM_PYTHON, str(FIXTURES / "run_libcosim.py"), *args], env=env,
                                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))

    def wait() -> list[np.ndarray]:
        errors = []
        try:
            for p in procs:
                _, err = p.communicate(timeout=600)
                errors.append(err)
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
                    p.wait()
        for p, err in zip(procs, errors):
            assert p.returncode == 0, err
        return [np.genfromtxt(out, delimiter=",", names=True, deletechars="") for _, _, out in jobs]

    return wait


@pytest.fixture(scope="module")
def libcosim_runs(fmu_dir, tmp_path_factory):
    """Every shipped system (FMUs from the fmu_dir fixture) written as an SSP
    by cosim, run in two libcosim processes: {(stem, mode): (ours, theirs)}.
    Parameters inline for every system, external .ssv files for the first."""
    from helpers import system_with_fmus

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
    theirs = start_libcosim_many(jobs, processes=2)()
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


TESTBED_SYSTEMS = [p for p in SYSTEMS if p.stem.startswith("testbed_")]


@pytest.fixture(scope="module")
def libcosim_full_testbed_runs(fmu_dir, tmp_path_factory):
    """Every shipped testbed system on the native FMUs, whole experiment: libcosim's run of
    the SSP cosim writes, and our default Gauss-Seidel run: {stem: (ours_gs, theirs)}."""
    tmp = tmp_path_factory.mktemp("libcosim_full")
    systems = {ssd.stem: cosim_load(ssd).with_fmu_dir(fmu_dir / "native") for ssd in TESTBED_SYSTEMS}
    jobs = []
    for stem, system in systems.items():
        assert system.osp_base_step == 0.01, f"{stem}: no libcosim base step"
        n = int(round((system.stop_time - system.start_time) / system.osp_base_step))
        jobs.append((write_ssp(system, tmp / f"{stem}.ssp"), n, tmp / f"{stem}.csv"))
    wait = start_libcosim_many(jobs, processes=2)
    ours = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnconnectedInputWarning)
        for stem, system in systems.items():
            ours[stem] = simulate(system)
    return {stem: (ours[stem], th) for stem, th in zip(ours, wait())}


def _tracking(res) -> tuple[float, float]:
    """RMS error of the three true angles against their setpoints [deg], fraction of rows at a stop."""
    err = np.concatenate([np.asarray(res[f"plant.{a}_true"]) - np.asarray(res[f"setpoints.{a}_ref"])
                          for a in ("pitch", "roll", "yaw")])
    return float(np.sqrt(np.mean(err ** 2))), float(np.mean(np.asarray(res["plant.stop_contact"]) > 0))


@pytest.mark.parametrize("ssd", TESTBED_SYSTEMS, ids=[p.stem for p in TESTBED_SYSTEMS])
def test_libcosim_runs_the_testbed_loop_multi_rate_off_the_stops(ssd, libcosim_full_testbed_runs):
    """With the step hints of the shipped files (base 0.01 s; plant and controller every base
    step, signals every 0.1 s) libcosim's Jacobi follows the setpoints like our Gauss-Seidel:
    no stop contact where ours has none, the tracking error within 25 % + 0.2 deg of ours.
    (A single-rate Jacobi at 0.1 s drives these loops into the stops: about 11 deg RMS.)"""
    ours, theirs = libcosim_full_testbed_runs[ssd.stem]
    rms_gs, stop_gs = _tracking(ours)
    rms_lc, stop_lc = _tracking(theirs)
    print(f"\n{ssd.stem}: RMS tracking error libcosim {rms_lc:.3f} deg vs cosim Gauss-Seidel {rms_gs:.3f} deg; "
          f"rows at a stop {100 * stop_lc:.1f} % vs {100 * stop_gs:.1f} %")
    if stop_gs == 0.0:
        assert stop_lc == 0.0
    else:
        assert stop_lc <= stop_gs + 0.01
    assert rms_lc <= 1.25 * rms_gs + 0.2
