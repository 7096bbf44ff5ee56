"""Master conformance, FMI 2.0 (DESIGN section 9): requested termination,
String connections (master, CSV, SSP), loops that exist only through
undeclared dependencies (plain pythonfmu FMUs)."""
from __future__ import annotations

import math
import os
import subprocess
import sys
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from cosim import (Component, Connection, Simulation, System, SystemValidationError, read_csv, read_ssd, simulate,
                   write_ssd)
from cosim.errors import UndeclaredDependencyWarning

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = Path(__file__).parent / "fmu_fixtures" / "cosim"
H = 0.1


@pytest.fixture(scope="module")
def fmus(cosim_fixture_fmus) -> Path:
    """The master's test FMUs (tests/conftest.py)."""
    return cosim_fixture_fmus


def cli(*args) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "cosim", *map(str, args)], capture_output=True, text=True, env=env)


# ----------------------------------------------------------------------------- requested termination


def ending(fmus, end=0.5):
    comps = [Component("src", fmus / "CosimFxSource.fmu"),
             Component("ender", fmus / "CosimFxFail.fmu", {"fail_time": end, "mode": 4})]
    return System("ending", comps, [Connection("src", "y", "ender", "u")], stop_time=1.0, step_size=H)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_requested_termination_ends_the_run_with_every_row(fmus, tmp_path, algorithm):
    # fmi2DoStep returns fmi2Discard and fmi2GetBooleanStatus(fmi2Terminated) is true
    out = tmp_path / "r.csv"
    r = simulate(ending(fmus), algorithm=algorithm, output=out)
    assert r.complete and r.ended_early
    assert (r.termination.component, r.termination.time) == ("ender", pytest.approx(0.5))
    assert "component 'ender' asked to end the simulation at t = 0.5" in r.termination.message
    np.testing.assert_allclose(r.time, np.arange(6) * H)  # t = 0 .. 0.5: every completed point
    np.testing.assert_allclose(r["ender.y"], np.arange(6) * H)
    assert len(read_csv(out)) == 6


def test_requested_termination_from_the_cli_exits_0(fmus, tmp_path):
    ssd = write_ssd(ending(fmus, end=0.3), tmp_path / "ending.ssd")
    out = tmp_path / "r.csv"
    p = cli("run", ssd, "--out", out)
    assert p.returncode == 0, p.stderr
    assert "note: component 'ender' asked to end the simulation at t = 0.3" in p.stderr
    assert len(read_csv(out)) == 4


def test_termination_in_manual_stepping(fmus):
    with Simulation(ending(fmus, end=0.2)) as sim:
        sim.initialize()
        assert sim.step(5) == pytest.approx(0.2)  # stopped where the FMU asked
        assert sim.termination.component == "ender"
        with pytest.raises(RuntimeError, match="the simulation has ended: component 'ender' asked"):
            sim.step()
        assert len(sim.result) == 3


def test_discard_with_an_error_message_is_still_a_failure(fmus):
    from cosim import FmuCallError

    system = ending(fmus)
    system.component("ender").parameters["mode"] = 1  # return False after an error message
    with pytest.raises(FmuCallError, match="returned fmi2Discard"):
        simulate(system)


# ----------------------------------------------------------------------------- String connections


def text_chain(fmus):
    comps = [Component("a", fmus / "CosimFxText.fmu", {"prefix": 'say "hi", n='}),
             Component("b", fmus / "CosimFxText.fmu")]
    return System("text", comps, [Connection("a", "text", "b", "text_in")], stop_time=0.3, step_size=H)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_string_connection(fmus, tmp_path, algorithm):
    r = simulate(text_chain(fmus), algorithm=algorithm, output=tmp_path / "t.csv")
    assert r.data["a.text"].dtype == object
    assert list(r["a.text"]) == [f'say "hi", n={n}' for n in range(4)]
    # Gauss-Seidel: b sees a's text after a's step; Jacobi: before
    lag = 0 if algorithm == "gauss-seidel" else 1
    assert list(r["b.echo"][1:]) == [f'say "hi", n={n + 1 - lag}' for n in range(3)]
    assert list(r["b.length"][1:]) == [len(s) for s in r["b.echo"][1:]]
    back = read_csv(tmp_path / "t.csv")  # quoted, commas and quotes inside survive
    assert list(back["a.text"]) == list(r["a.text"]) and list(back["b.echo"]) == list(r["b.echo"])
    np.testing.assert_array_equal(back["b.length"], r["b.length"])
    line = (tmp_path / "t.csv").read_text().splitlines()[1]
    assert line == '0,0,"say ""hi"", n=0","",0,"n=0",""'  # time, a.length, a.text, a.echo, b...
    assert r.select(["echo"]).data["b.echo"].dtype == object


def test_string_connection_through_ssp(fmus, tmp_path):
    ssd = write_ssd(text_chain(fmus), tmp_path / "text.ssd")
    root = ET.parse(ssd).getroot()
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}
    conn = root.find(".//ssd:Component[@name='b']/ssd:Connectors/ssd:Connector[@name='text_in']", ns)
    assert conn.get("kind") == "input" and conn.find("ssc:String", ns) is not None
    assert list(simulate(read_ssd(ssd))["b.echo"]) == list(simulate(text_chain(fmus))["b.echo"])


def test_string_to_real_is_a_type_mismatch(fmus):
    comps = [Component("a", fmus / "CosimFxText.fmu"), Component("lag", fmus / "CosimFxLag.fmu")]
    system = System("bad", comps, [Connection("a", "text", "lag", "u")], stop_time=0.3, step_size=H)
    with pytest.raises(SystemValidationError, match="type mismatch, String output to Real input"):
        simulate(system)


# ----------------------------------------------------------------------------- undeclared dependencies

M1, M2, K1, K2, KC, X10 = 1.0, 2.0, 1.0, 2.0, 0.5, 1.0
A = np.array([
    [0.0, 1.0, 0.0, 0.0],
    [-(K1 + KC) / M1, 0.0, KC / M1, 0.0],
    [0.0, 0.0, 0.0, 1.0],
    [KC / M2, 0.0, -(K2 + KC) / M2, 0.0],
])


def plain_oscillator(fmus, h, fmu="CosimFxPlainMass.fmu"):
    comps = [Component("m1", fmus / fmu, {"m": M1, "k": K1, "kc": KC, "x0": X10}),
             Component("m2", fmus / fmu, {"m": M2, "k": K2, "kc": KC})]
    conns = [Connection("m1", "x", "m2", "x_other"), Connection("m2", "x", "m1", "x_other")]
    return System("oscillator", comps, conns, stop_time=4.0, step_size=h)


def test_plain_pythonfmu_oscillator_converges_at_first_order_under_default_gauss_seidel(fmus):
    hs = [0.04, 0.02, 0.01, 0.005]
    errors = []
    for h in hs:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            r = simulate(plain_oscillator(fmus, h))  # no option
        loop_warnings = [w for w in caught if issubclass(w.category, UndeclaredDependencyWarning)]
        assert len(loop_warnings) == 1, [str(w.message) for w in caught]
        assert "m1 -> m2 -> m1 exists only through undeclared output dependencies" in str(loop_warnings[0].message)
        # the same numbers as the FMUs that declare no feedthrough
        declared = simulate(plain_oscillator(fmus, h, "CosimFxMass.fmu"))
        np.testing.assert_array_equal(r["m1.x"], declared["m1.x"])
        np.testing.assert_array_equal(r["m2.x"], declared["m2.x"])
        z = np.array([expm(A * t) @ np.array([X10, 0.0, 0.0, 0.0]) for t in r.time])
        errors.append(max(np.max(np.abs(r["m1.x"] - z[:, 0])), np.max(np.abs(r["m2.x"] - z[:, 2]))))
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(len(errors) - 1)]
    assert all(0.97 < p < 1.03 for p in orders), orders


def test_declared_feedthrough_loop_is_still_refused(fmus):
    # two gains that declare their feedthrough: a real algebraic loop, refused as before
    comps = [Component("g1", fmus / "CosimFxGain.fmu", {"k": 0.5}),
             Component("g2", fmus / "CosimFxGain.fmu", {"k": 0.5})]
    conns = [Connection("g1", "y", "g2", "u"), Connection("g2", "y", "g1", "u")]
    with pytest.raises(SystemValidationError, match="algebraic loop through direct-feedthrough components g1 -> g2 -> g1"):
        Simulation(System("gains", comps, conns, stop_time=1.0, step_size=H))


# ----------------------------------------------------------------------------- in the main job


def test_a_controller_that_asks_to_end_counts_as_a_completed_run_in_the_main_job(fmu_dir, tmp_path):
    import json

    from pythonfmu.builder import FmuBuilder

    from experiments.main import main

    fmu = Path(FmuBuilder.build_FMU(FIXTURES.parent / "user_controller" / "UserEnds.py", dest=tmp_path))
    out = tmp_path / "rep"
    argv = ["--out", str(out), "--fmus", str(fmu_dir), "--only", "simultaneous", "--no-extra",
            "--controllers", "PhysicalLQR", "--seeds", "3", "--controller", f"UserEnds={fmu}"]
    assert main(argv) == 0
    res = json.loads((out / "results.json").read_text())
    assert "UserEnds" in res["testbed"] and "PhysicalLQR" in res["testbed"]  # a result, not a failure
    assert not res.get("failed_runs")
    rows = (out / "runs" / "testbed_userends_simultaneous_seed3.csv").read_text().splitlines()
    assert 15 <= len(rows) - 1 <= 25  # every row until t = 2 s, where it asked to end
