"""The foreign masters' pinned venvs (masterbench/masters/_venv.py), without PyPI.

``subprocess.run`` is replaced by a recorder that "installs" by writing the venv's Python, so the
tests check what would run: nothing when the stamp names the pin, a fresh venv and ``pip
install <pin>`` when the venv is missing or its stamp names another pin (cofmupy's venv used
to be kept on any stamp), the failed command and pip's last lines in the error.
"""
from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from masterbench.masters import _venv, cofmupy, ecos
from masterbench.masters._venv import PinnedVenv


class Recorder:
    """Stands in for subprocess.run: records the commands, makes ``bin/python``, can fail pip."""

    def __init__(self, pip_fails: bool = False) -> None:
        self.commands: list[list[str]] = []
        self.pip_fails = pip_fails

    def __call__(self, cmd, **kw):
        self.commands.append(list(cmd))
        if cmd[1:3] == ["-m", "venv"]:
            py = Path(cmd[-1]) / "bin" / "python"
            py.parent.mkdir(parents=True, exist_ok=True)
            py.write_text("")
            return subprocess.CompletedProcess(cmd, 0, "", "")
        if self.pip_fails:
            return subprocess.CompletedProcess(cmd, 1, "", "Collecting x\nERROR: No matching distribution\n")
        return subprocess.CompletedProcess(cmd, 0, "", "")


@pytest.fixture
def run(monkeypatch) -> Recorder:
    rec = Recorder()
    monkeypatch.setattr(_venv.subprocess, "run", rec)
    return rec


def test_a_missing_venv_is_made_and_stamped_with_its_pin(tmp_path, run):
    v = PinnedVenv(tmp_path / "x-venv", "x==1.0")
    lines = []
    assert v.ensure(log=lines.append) == tmp_path / "x-venv" / "bin" / "python"
    assert [c[1:3] for c in run.commands] == [["-m", "venv"], ["-m", "pip"]]
    assert run.commands[1][-1] == "x==1.0" and "--clear" in run.commands[0]
    assert v.stamp.read_text() == "x==1.0\n" and v.ready()
    assert lines == [f"creating {tmp_path / 'x-venv'} with x==1.0 ..."]


def test_a_ready_venv_runs_nothing(tmp_path, run):
    PinnedVenv(tmp_path / "x-venv", "x==1.0").ensure(log=lambda *a: None)
    run.commands.clear()
    PinnedVenv(tmp_path / "x-venv", "x==1.0").ensure(log=lambda *a: None)
    assert run.commands == []


def test_a_changed_pin_reinstalls(tmp_path, run):
    PinnedVenv(tmp_path / "x-venv", "x==1.0").ensure(log=lambda *a: None)
    run.commands.clear()
    newer = PinnedVenv(tmp_path / "x-venv", "x==2.0")
    assert not newer.ready()
    newer.ensure(log=lambda *a: None)
    assert run.commands[1][-1] == "x==2.0" and newer.stamp.read_text() == "x==2.0\n"


def test_a_failed_install_names_the_command_and_leaves_no_stamp(tmp_path, monkeypatch):
    monkeypatch.setattr(_venv.subprocess, "run", Recorder(pip_fails=True))
    v = PinnedVenv(tmp_path / "x-venv", "x==1.0")
    with pytest.raises(RuntimeError, match=r"-m pip install failed \(exit 1\): Collecting x \| "
                                           r"ERROR: No matching distribution"):
        v.ensure(log=lambda *a: None)
    assert not v.stamp.exists() and not v.ready()


@pytest.mark.parametrize("module, pin", [(cofmupy, "cofmupy==1.0.0"), (ecos, "ecospy==0.7.2")])
def test_the_masters_use_their_pin(tmp_path, run, module, pin):
    """cofmupy's and Ecos's ``ensure_venv``: the same helper with their own pin."""
    (tmp_path / "v" / "bin").mkdir(parents=True)
    (tmp_path / "v" / "bin" / "python").write_text("")
    (tmp_path / "v" / ".installed").write_text("other==0.1\n")  # an older pin: reinstall
    assert module.ensure_venv(tmp_path / "v", log=lambda *a: None) == module.venv_python(tmp_path / "v")
    assert run.commands[1][-1] == pin == module.REQUIREMENT


def test_the_runner_runs_isolated_from_a_copy_in_its_folder(tmp_path, monkeypatch, run):
    monkeypatch.setenv("PYTHONPATH", "/somewhere")
    calls = []
    monkeypatch.setattr(_venv.subprocess, "run", lambda cmd, **kw: calls.append((cmd, kw)))
    runner = tmp_path / "src" / "_r.py"
    runner.parent.mkdir()
    runner.write_text("print(1)\n")
    (tmp_path / "work").mkdir()
    _venv.run_runner(Path("/venv/bin/python"), runner, tmp_path / "work" / "job.json", tmp_path / "work")
    (cmd, kw), = calls
    assert cmd == ["/venv/bin/python", "-I", str(tmp_path / "work" / "_r.py"), str(tmp_path / "work" / "job.json")]
    assert (tmp_path / "work" / "_r.py").read_text() == "print(1)\n"
    assert kw["cwd"] == str(tmp_path / "work") and "PYTHONPATH" not in kw["env"]
