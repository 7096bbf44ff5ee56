"""Shared fixtures: the project's FMUs built once per session, and a fresh venv."""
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

ROOT = Path(__file__).resolve().parent.parent

# The small FMUs the tests build for themselves carry x86-64 Linux binaries only (the cross
# builds triple a native build's time); the project's FMUs (fmu_dir) carry every platform
# this machine can build (fmu_support.cross), as build_fmus.py makes them.
os.environ.setdefault("QF_PLATFORMS", "host")


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """Every FMU of build_fmus.py, built into a temporary folder (validated by build_fmu),
    with the binaries of every platform the machine's compilers make."""
    import build_fmus

    out = tmp_path_factory.mktemp("build") / "fmus"  # named fmus/, as in the repository
    saved = os.environ.pop("QF_PLATFORMS", None)
    try:
        build_fmus.build(out, quiet=True)
    finally:
        if saved is not None:
            os.environ["QF_PLATFORMS"] = saved
    return out


#: FMI 3.0 numeric scalar types of the CFx3Types test FMU (tests/fmu_fixtures/fmi3)
FMI3_NUMERIC = ["Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64"]


@pytest.fixture(scope="session")
def cosim_fixture_fmus(tmp_path_factory) -> Path:
    """The master's small test FMUs: FMI 2.0 (pythonfmu, tests/fmu_fixtures/cosim) and
    FMI 3.0 (tests/fmu_fixtures/fmi3), built once per session in fresh processes."""
    dest = tmp_path_factory.mktemp("cosim_fixture_fmus")
    here = Path(__file__).parent / "fmu_fixtures"
    for script in (here / "fmi3" / "build_fmi3_fixtures.py", here / "cosim" / "build_fixtures.py"):
        subprocess.run([sys.executable, str(script), str(dest)], check=True)
    return dest


def clean_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}


@pytest.fixture(scope="session")
def fresh_python(tmp_path_factory) -> Path:
    """Interpreter of a new venv with only fmpy, numpy and scipy (the project not installed)."""
    venv = tmp_path_factory.mktemp("fresh") / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    pip = subprocess.run([str(py), "-m", "pip", "install", "-q", "fmpy", "numpy", "scipy"],
                         capture_output=True, text=True, timeout=900, env=clean_env())
    assert pip.returncode == 0, f"pip install in the fresh venv failed:\n{pip.stdout}\n{pip.stderr}"
    for mod in ("pythonfmu", "control", "plant_model", "fmu_support", "cosim"):
        r = subprocess.run([str(py), "-c", f"import {mod}"], capture_output=True, env=clean_env(),
                           cwd=venv.parent)
        assert r.returncode != 0, f"the fresh venv must not have {mod}"
    return py


def system_with_fmus(path: Path, fmu_dir: Path):
    """Load a shipped system file with its FMU sources pointed at ``fmu_dir``."""
    import cosim

    system = cosim.load_system(path)
    for c in system.components:
        c.source = fmu_dir / c.source.name
    return system


# One process-wide logger routes FMU messages by instance (cosim.fmilog);
# tests register a list per instance name here.
LOG_SINKS: dict[str, list] = {}


def fmi_callbacks(instance_name: str):
    """Callbacks for one instance whose (status, message) pairs go to LOG_SINKS[instance_name]."""
    from cosim.fmilog import make_callbacks

    sink = LOG_SINKS.setdefault(instance_name, [])
    cb, _ = make_callbacks(lambda status, inst, cat, msg: sink.append((status, msg)))
    return cb
