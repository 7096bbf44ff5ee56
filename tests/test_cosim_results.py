"""Results: variable selection by suffix, downsampling, CSV, the plot command,
and the CLI options of the algorithms."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim import Component, Connection, System, match_names, read_csv, simulate, write_ssd

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fmus(cosim_fixture_fmus) -> Path:
    """The master's test FMUs (tests/conftest.py)."""
    return cosim_fixture_fmus


def cli(*args) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "cosim", *map(str, args)], capture_output=True, text=True, env=env)


def oscillator(fmus, **m2) -> System:
    comps = [
        Component("m1", fmus / "CosimFxMass.fmu", {"m": 1.0, "k": 1.0, "kc": 0.5, "x0": 1.0}),
        Component("m2", fmus / "CosimFxMass.fmu", {"m": 2.0, "k": 2.0, "kc": 0.5, **m2}),
    ]
    conns = [Connection("m1", "x", "m2", "x_other"), Connection("m2", "x", "m1", "x_other")]
    return System("osc", comps, conns, stop_time=2.0, step_size=0.1)


def test_match_names_by_suffix():
    names = ["plant.pitch", "plant.roll", "ctl.Vf", "plant.pitch_true"]
    assert match_names(names, ["pitch", "roll"]) == ["plant.pitch", "plant.roll"]
    assert match_names(names, ["ctl.Vf", "Vf"]) == ["ctl.Vf"]
    with pytest.raises(KeyError, match=r"no recorded variable matches 'yaw', 'itch'"):
        match_names(names, ["yaw", "itch", "pitch"])


def test_select_downsample_and_csv(fmus, tmp_path):
    r = simulate(oscillator(fmus), output=tmp_path / "sel.csv", variables=["x"], every=3)
    sub = r.select(["x"], every=3)
    assert sub.names == ["m1.x", "m2.x"]
    np.testing.assert_array_equal(sub.time, r.time[[0, 3, 6, 9, 12, 15, 18, 20]])  # last row kept
    back = read_csv(tmp_path / "sel.csv")
    assert back.dtype.names == ("time", "m1.x", "m2.x")
    np.testing.assert_array_equal(back["m2.x"], sub["m2.x"])
    with pytest.raises(ValueError):
        r.select(every=0)


def test_plot_command(fmus, tmp_path):
    csv = simulate(oscillator(fmus), output=tmp_path / "r.csv") and tmp_path / "r.csv"
    p = cli("plot", csv, "x", "m2.v", "--out", tmp_path / "p.png")
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
    p = cli("plot", csv, "pitch")
    assert p.returncode == 2 and "no recorded variable matches 'pitch'" in p.stderr


def test_cli_algorithm_options(fmus, tmp_path):
    system = oscillator(fmus, discard_from=1.0, discard_to=1.3, max_step=0.05, corrupt=True)
    ssd = write_ssd(system, tmp_path / "osc.ssd")
    out = tmp_path / "o.csv"
    p = cli("run", ssd, "--out", out, "--algorithm", "jacobi")
    # pythonfmu's discard reads as a request to end (fmi2Terminated): exit 0, rows kept
    assert p.returncode == 0, p.stderr
    assert "component 'm2' asked to end the simulation at t = 1 " in p.stderr
    assert "ended early at t = 1 by 'm2'" in p.stdout
    assert len(read_csv(out)) == 11
    p = cli("run", ssd, "--out", out, "--algorithm", "jacobi", "--on-discard", "retry", "--every", 2, "--variables", "x")
    assert p.returncode == 0, p.stderr
    assert "3 rejected steps" in p.stdout
    retry = simulate(ssd, algorithm="jacobi", on_discard="retry")
    back = read_csv(out)
    np.testing.assert_array_equal(back["m1.x"], retry["m1.x"][::2])
    p = cli("run", ssd, "--out", out, "--atol", 1e-4, "--max-halvings", 6)
    assert p.returncode == 0, p.stderr
    assert len(read_csv(out)) > 21


def test_unknown_variable_selection_is_refused_before_the_run(fmu_dir, tmp_path):
    import cosim
    from helpers import ROOT, system_with_fmus

    system = system_with_fmus(ROOT / "systems" / "testbed_physical_lqr.ssd", fmu_dir)
    out = tmp_path / "r.csv"
    with pytest.raises(cosim.SystemValidationError, match="no recorded variable matches 'pitchh'"):
        cosim.simulate(system, stop_time=1.0, output=out, variables=["pitch", "pitchh"])
    assert not out.exists()
