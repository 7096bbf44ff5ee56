"""System model, SSP files and validation."""
from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim import (
    Component,
    Connection,
    System,
    SystemValidationError,
    connect_by_name,
    load_system,
    read_ssd,
    simulate,
    validate_system,
    write_ssd,
    write_ssp,
)
from cosim.fmuinfo import fmu_info



@pytest.fixture(scope="module")
def fmus(cosim_fixture_fmus) -> Path:
    """The master's test FMUs (tests/conftest.py)."""
    return cosim_fixture_fmus


def test_output_dependencies_are_read(fmus):
    assert fmu_info(fmus / "CosimFxLag.fmu").output_dependencies == {"y": frozenset()}
    assert fmu_info(fmus / "CosimFxGain.fmu").output_dependencies == {"y": frozenset({"u"})}
    assert fmu_info(fmus / "CosimFxGain.fmu").feedthrough_inputs() == {"u"}
    assert fmu_info(fmus / "CosimFxLag.fmu").feedthrough_inputs() == frozenset()


def test_connect_by_name(fmus):
    comps = [
        Component("plant", fmus / "CosimFxLag.fmu"),  # u -> y
        Component("ctl", fmus / "CosimFxSampledGain.fmu"),  # y -> u
        Component("src", fmus / "CosimFxSource.fmu"),  # -> y (also feeds ctl.y: ambiguous)
    ]
    with pytest.raises(SystemValidationError, match=r"input ctl\.y could be fed by several components: plant\.y, src\.y"):
        connect_by_name(comps)
    assert connect_by_name(comps[:2]) == [
        Connection("ctl", "u", "plant", "u"),
        Connection("plant", "y", "ctl", "y"),
    ]
    assert connect_by_name(comps, exclude=["ctl.y"]) == [Connection("ctl", "u", "plant", "u")]


def full_system(fmus: Path) -> System:
    comps = [
        Component("src", Path("CosimFxSource.fmu"),
                  {"v0": 0.5, "v1": 2.0, "t_step": 0.3, "enabled": True, "label": "step <&> 'x'"}),
        Component("plant", Path("CosimFxLag.fmu"), {"T": 0.5, "y0": 1e-17}),
        Component("ctl", Path("CosimFxSampledGain.fmu"), {"k": 0.8, "r": 2.0}),
        Component("bad", Path("CosimFxFail.fmu"), {"mode": 2, "fail_time": 100.0}),
    ]
    conns = [
        Connection("ctl", "u", "plant", "u"),
        Connection("plant", "y", "ctl", "y"),
        Connection("src", "y", "bad", "u"),
    ]
    return System("full", comps, conns, start_time=0.0, stop_time=1.5, step_size=0.1, base_dir=fmus)


def test_ssd_round_trip(fmus):
    system = full_system(fmus)
    path = write_ssd(system, fmus / "full.ssd")
    back = read_ssd(path)
    assert back == system
    assert type(back.components[0].parameters["enabled"]) is bool
    assert type(back.components[3].parameters["mode"]) is int
    assert back.source_file == path
    text = path.read_text()
    # the form libcosim's parser needs
    for literal in ("<ssd:SystemStructureDescription", "xmlns:ssc=", "xmlns:ssv=", "xmlns:osp=",
                    '<ssd:Connector name="u" kind="input">', "<ssc:Real />", "<ssc:Boolean />",
                    "<ssc:String />", "<ssc:Integer />", '<osp:FixedStepAlgorithm baseStepSize="0.1" />',
                    '<ssv:Integer value="2" />', '<ssv:Boolean value="true" />'):
        assert literal in text, literal


def test_ssd_written_elsewhere_keeps_the_fmus(fmus, tmp_path):
    system = full_system(fmus)
    back = read_ssd(write_ssd(system, tmp_path / "sub" / "x.ssd"))
    assert back.resolved() == system.resolved()


def test_ssp_round_trip_and_run(fmus, tmp_path):
    system = full_system(fmus)
    ssp = write_ssp(system, tmp_path / "full.ssp")
    with zipfile.ZipFile(ssp) as z:
        assert sorted(z.namelist()) == [
            "SystemStructure.ssd",
            "resources/CosimFxFail.fmu",
            "resources/CosimFxLag.fmu",
            "resources/CosimFxSampledGain.fmu",
            "resources/CosimFxSource.fmu",
        ]
    back = load_system(ssp)
    assert back.source_file == ssp
    assert [c.source.as_posix() for c in back.components] == [
        f"resources/{c.source.name}" for c in system.components
    ]
    for a, b in zip(back.components, system.components):
        assert (a.name, a.parameters) == (b.name, b.parameters)
    assert (back.connections, back.start_time, back.stop_time, back.step_size) == (
        system.connections, system.start_time, system.stop_time, system.step_size)
    r1, r2 = simulate(system), simulate(ssp)
    np.testing.assert_array_equal(r1.data, r2.data)


def test_external_ssv_and_inline_values(fmus, tmp_path):
    (tmp_path / "params").mkdir()
    (tmp_path / "params" / "lag.ssv").write_text(
        """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="p">
  <ssv:Parameters>
    <ssv:Parameter name="T"><ssv:Real value="0.25"/></ssv:Parameter>
    <ssv:Parameter name="y0"><ssv:Real value="3"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>""")
    (tmp_path / "s.ssd").write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" name="s" version="1.0">
  <ssd:System name="s">
    <ssd:Elements>
      <ssd:Component name="lag" source="{fmus / 'CosimFxLag.fmu'}">
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="params/lag.ssv"/>
          <ssd:ParameterBinding>
            <ssd:ParameterValues><ssv:ParameterSet version="1.0" name="inline"><ssv:Parameters>
              <ssv:Parameter name="y0"><ssv:Real value="4.5"/></ssv:Parameter>
            </ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
  </ssd:System>
  <ssd:DefaultExperiment startTime="1" stopTime="2">
    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm>
      <osp:FixedStepAlgorithm baseStepSize="0.05"/></osp:Algorithm></ssc:Annotation></ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>""")
    s = load_system(tmp_path / "s.ssd")
    assert s.components[0].parameters == {"T": 0.25, "y0": 4.5}
    assert (s.start_time, s.stop_time, s.step_size) == (1.0, 2.0, 0.05)
    r = simulate(s)
    assert r.time[0] == 1.0 and r["lag.y"][0] == 4.5 and len(r) == 21


def test_malformed_xml_names_the_file(tmp_path):
    bad = tmp_path / "broken.ssd"
    bad.write_text("<ssd:SystemStructureDescription xmlns:ssd='x'><unclosed>")
    with pytest.raises(SystemValidationError, match=r"broken\.ssd: malformed XML"):
        load_system(bad)
    with pytest.raises(SystemValidationError, match=r"nothing\.ssd: file not found"):
        load_system(tmp_path / "nothing.ssd")


def _me_only_fmu(path: Path) -> Path:
    md = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="MEOnly" guid="{1}">
  <ModelExchange modelIdentifier="MEOnly"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="output"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="1"/></Outputs></ModelStructure>
</fmiModelDescription>"""
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", md)
    return path


def test_validation_lists_every_problem(fmus, tmp_path):
    _me_only_fmu(tmp_path / "MEOnly.fmu")
    ssd = tmp_path / "bad.ssd"
    ssd.write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" name="bad" version="1.0">
  <ssd:System name="bad">
    <ssd:Elements>
      <ssd:Component name="lag" source="{fmus / 'CosimFxLag.fmu'}">
        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>
            <ssv:Parameter name="Tau"><ssv:Real value="1"/></ssv:Parameter>
          </ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="lag2" source="{fmus / 'CosimFxLag.fmu'}"/>
      <ssd:Component name="src" source="{fmus / 'CosimFxSource.fmu'}"/>
      <ssd:Component name="ghost" source="missing/Ghost.fmu"/>
      <ssd:Component name="me" source="MEOnly.fmu"/>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="src" startConnector="yy" endElement="lag" endConnector="u"/>
      <ssd:Connection startElement="lag" startConnector="u" endElement="lag2" endConnector="u"/>
      <ssd:Connection startElement="src" startConnector="y" endElement="lag2" endConnector="u"/>
      <ssd:Connection startElement="nobody" startConnector="y" endElement="lag" endConnector="u"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="2" stopTime="1">
    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm>
      <osp:FixedStepAlgorithm baseStepSize="-0.1"/></osp:Algorithm></ssc:Annotation></ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>""")
    system = load_system(ssd)  # reading succeeds; the problems are semantic
    problems = validate_system(system)
    text = "\n".join(problems)
    expected = [
        r"bad\.ssd: stop time 1\.0 is before start time 2\.0",
        r"bad\.ssd: step size -0\.1 is not positive",
        r"bad\.ssd: component 'ghost': FMU file .*missing/Ghost\.fmu not found",
        r"bad\.ssd: component 'me': FMU MEOnly\.fmu does not support co-simulation",
        r"bad\.ssd: parameter binding of component 'lag', parameter 'Tau': FMU CosimFxLag\.fmu has no variable 'Tau'",
        r"bad\.ssd: connection src\.yy -> lag\.u: element 'src' has no connector 'yy'",
        r"bad\.ssd: connection lag\.u -> lag2\.u: causality mismatch, lag\.u is 'input'",
        r"bad\.ssd: connection nobody\.y -> lag\.u: startElement 'nobody' is not a component",
        r"bad\.ssd: input lag2\.u is fed by 2 sources: lag\.u, src\.y",
        r"bad\.ssd: input lag\.u is fed by 2 sources: src\.yy, nobody\.y",
    ]
    for pattern in expected:
        assert any(__import__("re").search(pattern, p) for p in problems), (pattern, text)
    assert len(problems) == len(expected), text
    with pytest.raises(SystemValidationError) as info:
        simulate(system)
    assert isinstance(info.value, ValueError)
    assert info.value.problems == problems
    assert str(info.value).startswith("10 problems in the system:")


def test_bad_numbers_in_the_file_are_all_reported(tmp_path):
    ssd = tmp_path / "nums.ssd"
    ssd.write_text("""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" name="n" version="1.0">
  <ssd:System name="n"><ssd:Elements>
    <ssd:Component name="a" source="a.fmu">
      <ssd:ParameterBindings><ssd:ParameterBinding source="none.ssv"><ssd:ParameterValues>
        <ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>
          <ssv:Parameter name="k"><ssv:Integer value="1.5"/></ssv:Parameter>
          <ssv:Parameter name="b"><ssv:Boolean value="maybe"/></ssv:Parameter>
        </ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
    </ssd:Component>
  </ssd:Elements></ssd:System>
  <ssd:DefaultExperiment startTime="zero"/>
</ssd:SystemStructureDescription>""")
    with pytest.raises(SystemValidationError) as info:
        load_system(ssd)
    msg = str(info.value)
    for part in ("parameter file", "none.ssv not found", "'1.5' is not a valid Integer",
                 "'maybe' is not a valid Boolean", "startTime='zero' is not a number"):
        assert part in msg, msg


def test_external_parameter_files_round_trip(fmus, tmp_path):
    system = full_system(fmus)
    ssd = write_ssd(system, tmp_path / "ext.ssd", parameters="external")
    assert sorted(p.name for p in tmp_path.glob("*.ssv")) == ["ext_bad.ssv", "ext_ctl.ssv", "ext_plant.ssv", "ext_src.ssv"]
    text = ssd.read_text()
    assert 'source="ext_src.ssv"' in text and "ssv:Real" not in text
    back = read_ssd(ssd)
    assert back.resolved() == system.resolved()
    assert type(back.components[0].parameters["enabled"]) is bool
    ssp = write_ssp(system, tmp_path / "ext.ssp", parameters="external")
    with zipfile.ZipFile(ssp) as z:
        assert "resources/src.ssv" in z.namelist()
    assert load_system(ssp).resolved().components[0].parameters == system.components[0].parameters
    with pytest.raises(ValueError, match="parameters must be 'inline' or 'external'"):
        write_ssd(system, tmp_path / "x.ssd", parameters="both")
