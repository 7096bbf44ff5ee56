"""``python -m cosim run``: CSV output, exit code 2 on failure or invalid system."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim import Component, Connection, System, write_ssd, write_ssp

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fmus(cosim_fixture_fmus) -> Path:
    """The master's test FMUs (tests/conftest.py)."""
    return cosim_fixture_fmus


def cli(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "cosim", *map(str, args)], capture_output=True, text=True, env=env)


def system(fmus: Path, fail_time: float) -> System:
    comps = [
        Component("src", fmus / "CosimFxSource.fmu", {"v0": 1.0, "v1": 1.0}),
        Component("bad", fmus / "CosimFxFail.fmu", {"fail_time": fail_time, "mode": 0}),
        Component("lag", fmus / "CosimFxLag.fmu", {"T": 0.5}),
    ]
    conns = [Connection("src", "y", "bad", "u"), Connection("src", "y", "lag", "u")]
    return System("cli", comps, conns, stop_time=1.0, step_size=0.1)


def test_run_writes_csv_and_plot(fmus, tmp_path):
    ssp = write_ssp(system(fmus, fail_time=99.0), tmp_path / "ok.ssp")
    out, png = tmp_path / "r.csv", tmp_path / "r.png"
    p = cli("run", ssp, "--stop-time", 2.0, "--step", 0.05, "--out", out, "--plot", png, "--algorithm", "jacobi")
    assert p.returncode == 0, p.stderr
    lines = out.read_text().splitlines()
    assert lines[0] == "time,src.y,bad.y,lag.y"
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (41, 4)
    np.testing.assert_allclose(data[:, 0], np.arange(41) * 0.05)
    assert png.stat().st_size > 1000
    assert "jacobi" in p.stdout


def test_run_failure_writes_partial_csv_and_exits_2(fmus, tmp_path):
    ssd = write_ssd(system(fmus, fail_time=0.3), tmp_path / "fail.ssd")
    out = tmp_path / "partial.csv"
    p = cli("run", ssd, "--out", out)
    assert p.returncode == 2
    assert "fmi2DoStep failed for component 'bad'" in p.stderr
    assert "CosimFxFail.fmu" in p.stderr and "t = 0.3" in p.stderr
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 0], [0.0, 0.1, 0.2, 0.3])


def test_invalid_system_lists_problems_and_exits_2(fmus, tmp_path):
    s = system(fmus, fail_time=99.0)
    s.connections.append(Connection("lag", "y", "src", "nothing"))
    ssd = write_ssd(s, tmp_path / "bad.ssd")
    out = tmp_path / "never.csv"
    p = cli("run", ssd, "--step", -1, "--out", out)
    assert p.returncode == 2
    assert "step size -1.0 is not positive" in p.stderr
    assert "element 'src' has no connector 'nothing'" in p.stderr
    assert not out.exists()


def test_validate_command(fmus, tmp_path):
    good = write_ssd(system(fmus, fail_time=99.0), tmp_path / "good.ssd")
    p = cli("validate", good)
    assert p.returncode == 0 and "ok" in p.stdout
    broken = tmp_path / "broken.ssd"
    broken.write_text("<ssd:SystemStructureDescription")
    p = cli("validate", broken)
    assert p.returncode == 2 and "broken.ssd: malformed XML" in p.stderr
