"""FMI 3.0 co-simulation import (fmpy's FMU3Slave): FMI 3.0 FMUs alone,
chained and mixed with FMI 2.0 FMUs; every scalar type; SSP in and out;
terminateSimulation; clocks refused by name when connected.

Test FMUs (tests/fmu_fixtures/fmi3): CFx3Types, a C FMU compiled here
against fmpy's FMI 3.0 headers (every scalar type: y_T = u_T + 1), and
CosimFx3Counter, a pythonfmu3 FMU.
"""
from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim import (Component, Connection, System, read_csv, read_ssp, simulate,
                   unconnected_inputs, validate_system, write_ssd, write_ssp)
from helpers.fmi import FMI3_NUMERIC
from cosim.fmuinfo import fmu_info

ROOT = Path(__file__).resolve().parent.parent
HERE = Path(__file__).parent / "fmu_fixtures"
H = 0.1
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}


@pytest.fixture(scope="module")
def fmus(cosim_fixture_fmus) -> Path:
    return cosim_fixture_fmus


def counter(fmus) -> Path:
    import importlib.util

    if importlib.util.find_spec("pythonfmu3") is None:
        pytest.skip("pythonfmu3 is not installed (dev extra)")
    path = fmus / "CosimFx3Counter.fmu"
    assert path.is_file(), "pythonfmu3 is installed but the fixture build made no CosimFx3Counter.fmu"
    return path


INPUTS = {"u_Float32": 1.5, "u_Float64": -2.25, "u_Int8": -7, "u_UInt8": 200, "u_Int16": -300, "u_UInt16": 60000,
          "u_Int32": -70000, "u_UInt32": 4_000_000_000, "u_Int64": -2**40, "u_UInt64": 2**50,
          "u_Boolean": True, "u_String": "héllo, \"world\""}


def test_fmi3_fmu_alone_every_scalar_type(fmus):
    system = System("one", [Component("a", fmus / "CFx3Types.fmu", dict(INPUTS))], [], stop_time=0.3, step_size=H)
    r = simulate(system)
    np.testing.assert_allclose(r.time, np.arange(4) * H)
    np.testing.assert_allclose(r["a.t"], np.arange(4) * H)
    for t in FMI3_NUMERIC:
        assert np.all(r[f"a.y_{t}"] == INPUTS[f"u_{t}"] + 1), t
    assert np.all(r["a.y_Boolean"] == 0)
    assert list(r["a.y_String"]) == ['héllo, "world"!'] * 4
    # the same numbers as fmpy's own FMI 3.0 simulation
    from fmpy import simulate_fmu

    ref = simulate_fmu(str(fmus / "CFx3Types.fmu"), stop_time=0.3, output_interval=H, start_values=dict(INPUTS),
                       output=[f"y_{t}" for t in FMI3_NUMERIC])
    for t in FMI3_NUMERIC:
        np.testing.assert_array_equal(r[f"a.y_{t}"], ref[f"y_{t}"].astype(float))


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_fmi3_chain_every_scalar_type(fmus, algorithm):
    comps = [Component("a", fmus / "CFx3Types.fmu", dict(INPUTS)), Component("b", fmus / "CFx3Types.fmu")]
    conns = [Connection("a", f"y_{t}", "b", f"u_{t}") for t in [*FMI3_NUMERIC, "Boolean", "String"]]
    r = simulate(System("chain", comps, conns, stop_time=0.3, step_size=H), algorithm=algorithm)
    assert r.order == ["a", "b"]
    for t in FMI3_NUMERIC:
        assert np.all(r[f"b.y_{t}"] == INPUTS[f"u_{t}"] + 2), t  # exact: Int64/UInt64 below 2**53
    assert np.all(r["b.y_Boolean"] == 1)
    assert list(r["b.y_String"]) == ['héllo, "world"!!'] * 4


def mixed(fmus, **counter_params):
    """FMI 2.0 source -> FMI 3.0 C FMU -> FMI 2.0 lag; pythonfmu3 counter -> C FMU (Int, Boolean, String)."""
    comps = [
        Component("src", fmus / "CosimFxSource.fmu", {"v0": 0.0, "v1": 1.0, "t_step": 0.15}),
        Component("cnt", counter(fmus), counter_params),
        Component("c3", fmus / "CFx3Types.fmu"),
        Component("lag", fmus / "CosimFxLag.fmu", {"T": 0.5}),
    ]
    conns = [
        Connection("src", "y", "c3", "u_Float64"),  # FMI 2.0 Real -> FMI 3.0 Float64
        Connection("src", "y", "c3", "u_Float32"),  # Real -> Float32
        Connection("c3", "y_Float64", "lag", "u"),  # Float64 -> Real
        Connection("cnt", "count", "c3", "u_Int16"),  # Int32 -> Int16
        Connection("cnt", "big", "c3", "u_UInt64"),
        Connection("cnt", "mode", "c3", "u_Int8"),  # Enumeration -> Int8
        Connection("cnt", "even", "c3", "u_Boolean"),
        Connection("cnt", "label", "c3", "u_String"),
    ]
    return System("mixed", comps, conns, stop_time=0.5, step_size=H)


def test_mixed_fmi2_and_fmi3_system(fmus):
    r = simulate(mixed(fmus))
    n = np.arange(len(r))  # steps taken; Gauss-Seidel: c3 sees cnt and src after their step
    assert r.order == ["src", "cnt", "c3", "lag"]
    src = np.where(r.time >= 0.15 - 1e-12, 1.0, 0.0)
    np.testing.assert_array_equal(r["src.y"], src)
    np.testing.assert_array_equal(r["c3.y_Float64"], src + 1)
    np.testing.assert_array_equal(r["c3.y_Float32"], src + 1)
    np.testing.assert_array_equal(r["c3.y_Int16"], n + 1)
    np.testing.assert_array_equal(r["c3.y_UInt64"], 2**40 + n + 1)
    np.testing.assert_array_equal(r["c3.y_Int8"], np.where(n % 2 == 1, 2, 1) + 1)  # mode On = 2 after odd steps
    np.testing.assert_array_equal(r["c3.y_Boolean"], (n % 2 == 1).astype(float))  # not even
    assert list(r["c3.y_String"]) == [f"n={k}!" for k in n]
    # the FMI 2.0 lag integrates the FMI 3.0 output (y_Float64 = src + 1), held over each step
    y, T = 0.0, 0.5
    for k in range(1, len(r)):
        u = r["c3.y_Float64"][k]
        y = u + (y - u) * np.exp(-H / T)
        assert r["lag.y"][k] == pytest.approx(y, abs=1e-12)


def test_fmi3_terminate_simulation_ends_the_run(fmus, tmp_path):
    # the step reaching end_time sets terminateSimulation (fmi3OK): that step is kept
    system = System("end", [Component("a", fmus / "CFx3Types.fmu", {"end_time": 0.25})], [], stop_time=1.0,
                    step_size=H)
    r = simulate(system)
    assert r.ended_early and r.termination.component == "a"
    assert r.termination.time == pytest.approx(0.3)
    np.testing.assert_allclose(r.time, np.arange(4) * H)
    # with fmi3Discard the step is not done: the run ends at its start
    system.components[0].parameters["end_discard"] = True
    r = simulate(system)
    assert r.termination.time == pytest.approx(0.2) and "fmi3Discard" in r.termination.reason
    np.testing.assert_allclose(r.time, np.arange(3) * H)
    # the command line: exit 0, a note, every row
    ssd = write_ssd(system, tmp_path / "end.ssd")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.run([sys.executable, "-m", "cosim", "run", str(ssd), "--out", str(tmp_path / "r.csv")],
                       capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr
    assert "note: component 'a' asked to end the simulation at t = 0.2" in p.stderr
    assert len(read_csv(tmp_path / "r.csv")) == 3


def test_pythonfmu3_terminate_simulation(fmus):
    system = System("cnt", [Component("cnt", counter(fmus), {"end_time": 0.3})], [], stop_time=1.0, step_size=H)
    r = simulate(system)
    assert r.termination.component == "cnt" and r.termination.time == pytest.approx(0.3)
    np.testing.assert_array_equal(r["cnt.count"], [0, 1, 2, 3])
    assert list(r["cnt.label"]) == ["n=0", "n=1", "n=2", "n=3"]
    np.testing.assert_array_equal(r["cnt.mode"], [1, 2, 1, 2])


def test_fmi3_system_through_ssp(fmus, tmp_path):
    system = mixed(fmus)
    ssp = write_ssp(system, tmp_path / "mixed.ssp")
    with zipfile.ZipFile(ssp) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    def connector(comp, name):
        return root.find(f".//ssd:Component[@name='{comp}']/ssd:Connectors/ssd:Connector[@name='{name}']", NS)
    assert connector("c3", "u_Float32").find("ssc:Real", NS) is not None
    assert connector("c3", "u_UInt64").find("ssc:Integer", NS) is not None
    assert connector("c3", "u_String").find("ssc:String", NS) is not None
    assert connector("cnt", "mode").find("ssc:Enumeration", NS).get("name") == "Mode"
    items = root.findall("ssc:Enumerations/ssc:Enumeration[@name='Mode']/ssc:Item", NS)
    assert [(i.get("name"), i.get("value")) for i in items] == [("Off", "1"), ("On", "2")]
    back = simulate(read_ssp(ssp))
    direct = simulate(system)
    for name in direct.names:
        assert list(back[name]) == list(direct[name]), name


def fake_fmi3(path: Path, variables: str) -> Path:
    xml = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Fake" instantiationToken="{{1}}">
  <CoSimulation modelIdentifier="Fake"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
{variables}
  </ModelVariables>
  <ModelStructure/>
</fmiModelDescription>"""
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", xml)
    return path


def test_clocks_and_clocked_variables_are_refused_by_name_only_when_connected(tmp_path):
    # arrays and Binary connect (tests/test_cosim_fmi3_types.py); clocks are left alone unless connected
    fmu = fake_fmi3(tmp_path / "Fake.fmu", """
    <Float64 name="vec" valueReference="1" causality="output"><Dimension start="3"/></Float64>
    <Clock name="tick" valueReference="2" causality="input" intervalVariability="constant" intervalDecimal="0.1"/>
    <Float64 name="sampled" valueReference="3" causality="output" variability="discrete" clocks="2"/>
    <Binary name="blob" valueReference="4" causality="input"/>
    <Float64 name="ok" valueReference="5" causality="output"/>""")
    info = fmu_info(fmu)
    assert info.variables["ok"].unsupported is None and info.variables["blob"].unsupported is None
    assert info.variables["vec"].unsupported is None and info.variables["vec"].shape == (3,)
    alone = System("fake", [Component("f", fmu)], [], stop_time=1.0, step_size=H)
    assert validate_system(alone) == []
    note = unconnected_inputs(alone)[-1]  # one warning naming what the master leaves alone
    assert "f.tick (input Clock), f.sampled (output Float64, clocked)" in note and "'vec'" not in note
    both = System("fake", [Component("f", fmu), Component("g", fmu)], [Connection("f", "sampled", "g", "tick")],
                  stop_time=1.0, step_size=H)
    text = "\n".join(validate_system(both))
    assert "startElement f.sampled (FMU Fake.fmu) is clocked" in text
    assert "endElement g.tick (FMU Fake.fmu) is a Clock" in text
    assert "'ok'" not in text and "vec" not in text


def test_testbed_loop_mixed_fmi2_and_fmi3_equals_the_pythonfmu_loop(fmu_dir):
    """The shipped testbed loop with the native FMI 3.0 plant and controller
    (fmus/fmi3, helper "infra"'s layer) among FMI 2.0 FMUs gives the numbers
    of the all-pythonfmu loop."""
    from helpers import system_with_fmus

    from fmu_support.native_build import find_c_compiler

    if find_c_compiler() is None:
        pytest.skip("no C compiler: the native FMI 3.0 flavour is not built")
    fmi3 = fmu_dir / "fmi3"
    for name in ("QuadrotorTestbed", "PhysicalLQR"):
        assert (fmi3 / f"{name}.fmu").is_file(), f"the build made no fmi3/{name}.fmu"
    ref = simulate(system_with_fmus(ROOT / "systems" / "testbed_physical_lqr.ssd", fmu_dir), stop_time=10.0)
    system = system_with_fmus(ROOT / "systems" / "testbed_physical_lqr.ssd", fmu_dir)
    for name in ("plant", "controller"):
        system.component(name).source = fmi3 / system.component(name).source.name
        assert fmu_info(system.resolve(system.component(name))).fmi_major == 3
    assert fmu_info(system.resolve(system.component("setpoints"))).fmi_major == 2
    mixed = simulate(system, stop_time=10.0)
    assert mixed.names == ref.names and len(mixed) == len(ref) == 101
    for name in ref.names:
        np.testing.assert_allclose(mixed[name], ref[name], rtol=0, atol=1e-9, err_msg=name)
