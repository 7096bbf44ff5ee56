"""Validation before running: every problem at once, each naming the system
file, the element and the connector; unconnected inputs as warnings."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim import (
    Component,
    Connection,
    System,
    SystemValidationError,
    load_system,
    unconnected_inputs,
    validate_system,
    write_ssd,
)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fmus(cosim_fixture_fmus) -> Path:
    """The master's test FMUs (tests/conftest.py)."""
    return cosim_fixture_fmus


def fake_fmu(path: Path, md: str) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", md)
    return path


FMI3 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Three" instantiationToken="{1}">
  <CoSimulation modelIdentifier="Three"/>
  <ModelVariables><Float64 name="y" valueReference="1" causality="output"><Dimension start="3"/></Float64></ModelVariables>
  <ModelStructure><Output valueReference="1"/></ModelStructure>
</fmiModelDescription>"""


def test_every_problem_of_a_system_file_at_once(fmus, tmp_path):
    (tmp_path / "Corrupt.fmu").write_text("not a zip")
    fake_fmu(tmp_path / "BadXml.fmu", "<fmiModelDescription fmiVersion='2.0'")
    fake_fmu(tmp_path / "Three.fmu", FMI3)
    comps = [
        Component("src", fmus / "CosimFxSource.fmu"),
        Component("lag", fmus / "CosimFxLag.fmu", {"T": 0.5}),
        Component("cnt", fmus / "CosimFxCounter.fmu"),
        Component("gain", fmus / "CosimFxGain.fmu"),
        Component("corrupt", tmp_path / "Corrupt.fmu"),
        Component("badxml", tmp_path / "BadXml.fmu"),
        Component("three", tmp_path / "Three.fmu"),
        Component("missing", tmp_path / "Missing.fmu"),
    ]
    conns = [
        Connection("cnt", "count", "lag", "u"),  # Integer -> Real
        Connection("src", "y", "lag", "u"),  # second source of lag.u
        Connection("lag", "y", "src", "y"),  # src.y is an output
        Connection("lag", "yy", "gain", "u"),  # unknown variable
    ]
    system = System("all", comps, conns, stop_time=1.0, step_size=0.3)
    ssd = write_ssd(System("all", comps[:4], conns, stop_time=1.0, step_size=0.3), tmp_path / "all.ssd")
    system = load_system(ssd)
    system.components += comps[4:]
    problems = validate_system(system)
    text = "\n".join(problems)
    expected = [
        r"all\.ssd: step size 0\.3 does not divide the interval \[0, 1\] \(3\.33333 steps\)",
        r"all\.ssd: component 'corrupt': .*Corrupt\.fmu is not an FMU \(not a zip file\)",
        r"all\.ssd: component 'badxml': cannot read the model description of .*BadXml\.fmu",
        r"all\.ssd: component 'missing': FMU file .*Missing\.fmu not found",
        r"all\.ssd: connection cnt\.count -> lag\.u: type mismatch, Integer output to Real input",
        r"all\.ssd: input lag\.u is fed by 2 sources: cnt\.count, src\.y",
        r"all\.ssd: connection lag\.y -> src\.y: causality mismatch, src\.y is 'output'",
        r"all\.ssd: connection lag\.yy -> gain\.u: element 'lag' has no connector 'yy'",
    ]
    for pattern in expected:
        assert any(re.search(pattern, p) for p in problems), (pattern, text)
    assert len(problems) == len(expected), text
    assert "three" not in text  # an FMI 3.0 array output is recorded, not a problem
    warnings = unconnected_inputs(system)
    assert any("component 'cnt', input 'inc' is not connected: it keeps 1 (start value of the FMU)" in w
               for w in warnings), warnings


def test_stop_before_start_and_bad_step_from_run_time_overrides(fmus):
    system = System("s", [Component("src", fmus / "CosimFxSource.fmu")], stop_time=1.0, step_size=0.1)
    assert validate_system(system) == []
    assert validate_system(system, stop_time=-1.0) == ["system 's': stop time -1.0 is before start time 0.0"]
    assert validate_system(system, step=0.0) == ["system 's': step size 0.0 is not positive"]
    assert validate_system(system, step=0.15) == [
        "system 's': step size 0.15 does not divide the interval [0, 1] (6.66667 steps)"]
    with pytest.raises(SystemValidationError, match="problem in the system"):
        from cosim import Simulation

        Simulation(system, step=0.15)


def test_cli_validate_prints_warnings(fmus, tmp_path):
    comps = [Component("lag", fmus / "CosimFxLag.fmu", {"T": 0.5})]
    ssd = write_ssd(System("w", comps, stop_time=1.0, step_size=0.1), tmp_path / "w.ssd")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.run([sys.executable, "-m", "cosim", "validate", str(ssd)], capture_output=True, text=True, env=env)
    assert p.returncode == 0 and "ok" in p.stdout
    assert "warning: " in p.stderr and "w.ssd: component 'lag', input 'u' is not connected: it keeps 0" in p.stderr
