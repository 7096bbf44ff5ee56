"""Shared fixtures: every artefact the tests need, built once (per session; the venvs per checkout), each in one place.

=====================  ==================================================================
fixture                artefact
=====================  ==================================================================
fmu_dir                every FMU of build_fmus.py (pythonfmu, native/, fmi3/)
cosim_fixture_fmus     the master's small test FMUs (tests/fmu_fixtures/cosim, fmi3)
qfgain_fmus            the native layer's test model QfGain (FMI 2.0 and 3.0)
fmi3_types_fmus        the C FMI 3.0 FMU with every kind of variable (tests/fmu_fixtures/fmi3_types)
masterbench_fmus       the master benchmark's FMUs and case SSPs (fmu_dir/masterbench)
ball_fmus              the bouncing ball MbBall, FMI 2.0 (masterbench_fmus) and FMI 3.0
c_hosts                the C hosts of benchmarks/c_host.py, by (FMI version, target)
cofmupy_python         cofmupy's venv (build/cofmupy-venv, from PyPI the first time)
fresh_python           a venv with only fmpy, numpy and scipy (build/fresh-venv-py3X)
main_job               one run of the main job (python -m experiments) on fmu_dir/native
=====================  ==================================================================

Helpers the tests share live in tests/helpers/ (``import helpers``).
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

# Every pythonfmu FMU carries its own copy of pythonfmu (without the export
# binaries) in resources/. Import the installed one before any FMU runs, or an
# FMU's copy lands in sys.modules and in-process builds lose their binaries.
import pythonfmu.builder  # noqa: F401

# Modules that still import these from conftest get the helpers' objects (one definition).
from helpers import ROOT, clean_env, system_with_fmus  # noqa: F401
from helpers.fmi import FMI3_NUMERIC, LOG_SINKS, fmi_callbacks  # noqa: F401

# The small FMUs the tests build for themselves carry x86-64 Linux binaries only (the cross
# builds triple a native build's time); the project's FMUs (fmu_dir) carry every platform
# this machine can build (fmu_support.cross), as build_fmus.py makes them.
os.environ.setdefault("QF_PLATFORMS", "host")


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """Every FMU of build_fmus.py, built into a temporary folder (validated by build_fmu),
    with the binaries of every platform the machine's compilers make. Read-only for tests:
    a test that needs a changed FMU copies it."""
    import build_fmus

    out = tmp_path_factory.mktemp("build") / "fmus"  # named fmus/, as in the repository
    saved = os.environ.pop("QF_PLATFORMS", None)
    try:
        build_fmus.build(out, quiet=True)
    finally:
        if saved is not None:
            os.environ["QF_PLATFORMS"] = saved
    return out


@pytest.fixture(scope="session")
def cosim_fixture_fmus(tmp_path_factory) -> Path:
    """The master's small test FMUs: FMI 2.0 (pythonfmu, tests/fmu_fixtures/cosim) and
    FMI 3.0 (tests/fmu_fixtures/fmi3), built once per session in fresh processes."""
    dest = tmp_path_factory.mktemp("cosim_fixture_fmus")
    here = Path(__file__).parent / "fmu_fixtures"
    for script in (here / "fmi3" / "build_fmi3_fixtures.py", here / "cosim" / "build_fixtures.py"):
        subprocess.run([sys.executable, str(script), str(dest)], check=True)
    return dest


@pytest.fixture(scope="session")
def qfgain_fmus(tmp_path_factory) -> dict[int, Path]:
    """{2: FMI 2.0, 3: FMI 3.0} of the native layer's test model (tests/native_fixtures/QfGain.c),
    with a resource file and a description; fails (not skips) without a C compiler."""
    from fmu_support import native_build as nb

    sys.path.insert(0, str(Path(__file__).parent / "native_fixtures"))
    from qfgain_vars import VARIABLES

    return {v: nb.build_native_fmu("QfGain", VARIABLES, [Path(__file__).parent / "native_fixtures" / "QfGain.c"],
                                   tmp_path_factory.mktemp(f"qfgain{v}"), fmi_version=v, step_size=0.1,
                                   resources={"data/x.json": b'{"a": 1}'}, description="layer test model")
            for v in (2, 3)}


@pytest.fixture(scope="session")
def fmi3_types_fmus(tmp_path_factory) -> dict[str, Path]:
    """{"all": Fmi3Types.fmu, "float64": Fmi3Float64Arrays.fmu}: the C FMI 3.0 FMU with arrays
    (1-D, 2-D, sized by a structural parameter), a Binary and clocks, and the same code behind
    its Float64 variables only; skips when there is no C compiler."""
    sys.path.insert(0, str(Path(__file__).parent / "fmu_fixtures" / "fmi3_types"))
    import build_fmi3_types as b

    if b.compiler() is None:
        pytest.skip("no C compiler (cc or gcc): the FMI 3.0 test FMU cannot be built")
    dest = tmp_path_factory.mktemp("fmi3_types")
    return {"all": b.build(dest),
            "float64": b.build(dest, "Fmi3Float64Arrays", {"time", "x_in", "x_out", "u_vec", "y_vec", "u_mat", "y_mat"})}


@pytest.fixture(scope="session")
def masterbench_fmus(fmu_dir) -> Path:
    """The master benchmark's FMUs and case SSPs beside the project's FMUs (its quadrotor
    case takes them from there): ``fmu_dir/masterbench``, as ``python build_fmus.py`` makes it."""
    from masterbench.build import build

    dest = fmu_dir / "masterbench"
    build(dest, quiet=True)
    return dest


@pytest.fixture(scope="session")
def ball_fmus(masterbench_fmus, tmp_path_factory) -> dict[int, Path]:
    """{2: FMI 2.0, 3: FMI 3.0} of the bouncing ball MbBall (Model Exchange and Co-Simulation):
    FMI 2.0 the masterbench's own build, FMI 3.0 the same declaration built here
    (``masterbench.cases.state_event.ball.build_ball``)."""
    from masterbench.cases.state_event.ball import build_ball

    return {2: masterbench_fmus / "MbBall.fmu", 3: build_ball(tmp_path_factory.mktemp("ball_fmi3"), 3)}


@pytest.fixture(scope="session")
def c_hosts(tmp_path_factory):
    """``c_hosts(fmi_version, target="native")``: the C host of benchmarks/c_host.py, compiled
    on first use. Raises RuntimeError naming the package when the target's compiler is missing."""
    from benchmarks.c_host import build_host

    built: dict[tuple[int, str], Path] = {}
    folder = tmp_path_factory.mktemp("c_hosts")

    def get(fmi_version: int = 2, target: str = "native") -> Path:
        if (fmi_version, target) not in built:
            built[fmi_version, target] = build_host(folder / f"fmi{fmi_version}_host_{target}", fmi_version, target)
        return built[fmi_version, target]

    return get


@pytest.fixture(scope="session")
def cofmupy_python() -> Path:
    """The interpreter of cofmupy's venv (build/cofmupy-venv, made from PyPI when missing);
    skips when it cannot be made (no network to PyPI: nothing to compare with)."""
    from masterbench.masters.cofmupy import ensure_venv

    try:
        return ensure_venv(log=lambda *a: None)
    except (RuntimeError, OSError) as exc:
        pytest.skip(f"cofmupy venv unavailable: {exc}")


#: what the fresh venv holds (and the project does not)
FRESH_PACKAGES = ("fmpy", "numpy", "scipy")


@pytest.fixture(scope="session")
def fresh_python() -> Path:
    """Interpreter of a venv with only fmpy, numpy and scipy (the project not installed).

    Made from nothing (``python -m venv``, ``pip install``: half a minute) once per checkout and
    Python in ``build/fresh-venv-py3X`` (a lock keeps parallel sessions from making it twice);
    every session checks again that none of the project's packages imports there."""
    import fcntl
    import shutil

    venv = ROOT / "build" / f"fresh-venv-py{sys.version_info[0]}{sys.version_info[1]}"
    py = venv / "bin" / "python"
    stamp = venv / ".installed"
    venv.parent.mkdir(parents=True, exist_ok=True)
    with open(venv.parent / f"{venv.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (py.is_file() and stamp.is_file() and stamp.read_text() == " ".join(FRESH_PACKAGES)):
            shutil.rmtree(venv, ignore_errors=True)
            subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
            pip = subprocess.run([str(py), "-m", "pip", "install", "-q", *FRESH_PACKAGES],
                                 capture_output=True, text=True, timeout=900, env=clean_env())
            assert pip.returncode == 0, f"pip install in the fresh venv failed:\n{pip.stdout}\n{pip.stderr}"
            stamp.write_text(" ".join(FRESH_PACKAGES))
    for mod in ("pythonfmu", "control", "plant_model", "fmu_support", "cosim"):
        r = subprocess.run([str(py), "-c", f"import {mod}"], capture_output=True, env=clean_env(),
                           cwd=venv.parent)
        assert r.returncode != 0, f"the fresh venv must not have {mod}"
    return py


#: the main job of the main_job fixture: every experiment, section and controller, one plant
#: seed instead of three and a short campaign (the report's structure, not its statistics)
MAIN_JOB_ARGS = ("--seeds", "3", "--campaign-flights", "3", "--workers", "1")


@pytest.fixture(scope="session")
def main_job(fmu_dir, tmp_path_factory) -> Path:
    """The report folder of one main-job run (``python -m experiments``) on the native FMUs
    (as ``make demo`` runs it), with :data:`MAIN_JOB_ARGS`."""
    from experiments.main import main

    out = tmp_path_factory.mktemp("main_job") / "report"
    assert main(["--out", str(out), "--fmus", str(fmu_dir / "native"), *MAIN_JOB_ARGS]) == 0
    return out
