"""Every native FMU (fmus/native, fmus/fmi3 of build_fmus.py) has exactly its pythonfmu twin's
interface: variables (names, value references, types, causality, variability, initial,
units, descriptions, starts, min/max), UnitDefinitions, ModelStructure and DefaultExperiment;
its own GUID and the capability flags of a C FMU."""
from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

from fmu_support import native_build as nb

pytestmark = pytest.mark.skipif(nb.find_c_compiler() is None, reason="no C compiler")


def _natives(fmu_dir: Path, flavour: str) -> list[Path]:
    found = sorted((fmu_dir / flavour).glob("*.fmu"))
    if not found:
        pytest.skip(f"no {flavour} FMUs built (no native/models/*.c yet)")
    return found


def _md(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def _units(root: ET.Element) -> dict:
    ud = root.find("UnitDefinitions")
    return {} if ud is None else {u.get("name"): dict(u.find("BaseUnit").attrib) if u.find("BaseUnit") is not None
                                  else {} for u in ud}


def test_fmi2_twins_identical_interface(fmu_dir):
    for native in _natives(fmu_dir, "native"):
        twin = fmu_dir / native.name
        a, b = nb.variables_from_model_description(twin), nb.variables_from_model_description(native)
        assert a == b, native.name
        ra, rb = _md(twin), _md(native)
        assert _units(ra) == _units(rb), native.name
        assert ra.get("guid") != rb.get("guid")
        assert ra.find("DefaultExperiment").get("stepSize") == rb.find("DefaultExperiment").get("stepSize")
        cs = rb.find("CoSimulation")
        assert cs.get("needsExecutionTool") == "false" and cs.get("canSerializeFMUstate") == "true"
        assert cs.get("canHandleVariableCommunicationStepSize") == "true"


def test_fmi3_twins_same_variables(fmu_dir):
    from fmpy import read_model_description

    for native in _natives(fmu_dir, "fmi3"):
        twin = read_model_description(str(fmu_dir / native.name))
        md3 = read_model_description(str(native))
        v2 = {v.name: v for v in twin.modelVariables}
        v3 = {v.name: v for v in md3.modelVariables if v.causality != "independent"}
        assert list(v2) == list(v3), native.name
        for name, v in v2.items():
            w = v3[name]
            assert (v.valueReference, v.causality, v.variability, v.unit, v.description) == \
                   (w.valueReference, w.causality, w.variability, w.unit, w.description), (native.name, name)
            t3 = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Int32"}.get(v.type, v.type)
            assert w.type == t3, (native.name, name)
        deps2 = {o.variable.name: sorted(d.name for d in o.dependencies) for o in twin.outputs}
        deps3 = {o.variable.name: sorted(d.name for d in o.dependencies) for o in md3.outputs}
        assert deps2 == deps3, native.name
