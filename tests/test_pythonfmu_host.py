"""The master's work-arounds for pythonfmu FMUs (cosim.pythonfmu_host): a clean exit.

pythonfmu 0.7 releases its interpreter state twice at process exit; valgrind
shows the invalid read in ``finalizePythonInterpreter`` at every exit of a
Python host that ran a plain pythonfmu FMU, glibc aborts only now and then.
The valgrind test fails without the fix (the plain fmpy run is the control).
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from helpers import clean_env
from cosim.pythonfmu_host import local_function

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or sys.maxsize <= 2**32,
                                reason="the fix is for linux64 (ELF, glibc exit handlers)")

_HOST = """
import sys
sys.path.insert(0, {root!r})
fmu, how = sys.argv[1], sys.argv[2]
if how == "master":
    import cosim
    system = cosim.System("exit", [cosim.Component("a", fmu)], stop_time=0.05, step_size=0.01)
    res = cosim.simulate(system)
    print(len(res.data))
else:  # plain fmpy, as a user would write it
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(fmu)
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="a")
    f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
    for k in range(5):
        f.doStep(0.01 * k, 0.01)
    f.terminate(); f.freeInstance()
    print(6)
"""


@pytest.fixture(scope="module")
def plain_fmu(tmp_path_factory) -> Path:
    from pythonfmu.builder import FmuBuilder

    dest = tmp_path_factory.mktemp("exit")
    return Path(FmuBuilder.build_FMU(HERE / "fmu_fixtures" / "heap_exit" / "heap_min_numpy.py", dest=dest))


def _library(fmu: Path, tmp: Path) -> str:
    with zipfile.ZipFile(fmu) as z:
        ident = fmu.stem
        out = tmp / f"{ident}.so"
        out.write_bytes(z.read(f"binaries/linux64/{ident}.so"))
    return str(out)


def test_the_symbol_is_found_in_pythonfmu_libraries_only(plain_fmu, fmu_dir, tmp_path):
    assert local_function(_library(plain_fmu, tmp_path), b"finalizePythonInterpreter")
    # our FMUs: the shim stands in front of pythonfmu's library and fixes the exit itself
    shimmed = tmp_path / "shimmed"
    shimmed.mkdir()
    assert local_function(_library(fmu_dir / "Setpoints.fmu", shimmed), b"finalizePythonInterpreter") is None
    native = fmu_dir / "native" / "Setpoints.fmu"
    if native.is_file():
        (tmp_path / "native").mkdir()
        assert local_function(_library(native, tmp_path / "native"), b"finalizePythonInterpreter") is None
    assert local_function(str(tmp_path / "missing.so"), b"x") is None
    (tmp_path / "text.so").write_text("not an ELF file")
    assert local_function(str(tmp_path / "text.so"), b"x") is None


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
def test_no_invalid_read_at_exit_after_the_master_ran_a_plain_pythonfmu_fmu(plain_fmu, tmp_path):
    host = tmp_path / "host.py"
    host.write_text(_HOST.format(root=str(ROOT)))

    def run(how: str) -> str:
        r = subprocess.run(["valgrind", "-q", sys.executable, str(host), str(plain_fmu), how], capture_output=True,
                           text=True, timeout=600, env=clean_env(), cwd=tmp_path)
        assert r.returncode == 0 and r.stdout.strip() == "6", r.stderr[-3000:]
        return r.stderr

    control = run("fmpy")
    assert "finalizePythonInterpreter" in control  # the bug is there: the test can fail
    fixed = run("master")
    assert "finalizePythonInterpreter" not in fixed, fixed[-3000:]


def test_sys_path_duplicates_go_first_occurrence_kept(monkeypatch):
    from cosim.pythonfmu_host import dedupe_sys_path

    monkeypatch.setattr(sys, "path", ["a", "b", "a", "c", "b", "a"])
    dedupe_sys_path()
    assert sys.path == ["a", "b", "c"]


def test_sys_path_stays_flat_over_many_runs_of_a_pythonfmu_fmu(plain_fmu):
    """pythonfmu adds the resources folder at every fmi2Instantiate; the master removes the repeats."""
    import cosim

    system = cosim.System("exit", [cosim.Component("a", plain_fmu)], stop_time=0.02, step_size=0.01)
    cosim.simulate(system)
    n = len(sys.path)
    for _ in range(5):
        cosim.simulate(system)
    assert len(sys.path) == n and len(set(sys.path)) == n
