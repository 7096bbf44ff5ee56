"""Every native FMU (fmus/native, fmus/fmi3 of build_fmus.py) has exactly its pythonfmu twin's
interface: variables (names, value references, types, causality, variability, initial,
units, descriptions, starts, min/max), UnitDefinitions, ModelStructure and DefaultExperiment;
its own GUID and the capability flags of a C FMU. The plants add, after the twin's, exactly
the Model Exchange variables of fmu_support.me_variables (states, derivatives, indicators)."""
from __future__ import annotations

import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

from dataclasses import replace

from fmu_support import native_build as nb
from fmu_support.me_variables import me_variables

pytestmark = pytest.mark.skipif(nb.find_c_compiler() is None, reason="no C compiler")


def _natives(fmu_dir: Path, flavour: str) -> list[Path]:
    """The session's native FMUs of ``flavour``: one per native/models/*.c (a missing one fails)."""
    models = sorted(p.stem for p in (Path(__file__).resolve().parents[1] / "native" / "models").glob("*.c"))
    assert models, "no native/models/*.c"
    found = sorted((fmu_dir / flavour).glob("*.fmu"))
    assert [f.stem for f in found] == models, f"{flavour}: built {[f.stem for f in found]}, models {models}"
    return found


def _md(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def _units(root: ET.Element) -> dict:
    ud = root.find("UnitDefinitions")
    return {} if ud is None else {u.get("name"): dict(u.find("BaseUnit").attrib) if u.find("BaseUnit") is not None
                                  else {} for u in ud}


def _me_extras(name: str, twin_vars: list) -> list:
    """The ME variables as read back from a modelDescription (no C field, no ME flags)."""
    return [replace(v, field=None, derivative_of=None, event_indicator=False)
            for v in me_variables(name, twin_vars) or []]


def test_fmi2_twins_identical_interface(fmu_dir):
    for native in _natives(fmu_dir, "native"):
        twin = fmu_dir / native.name
        a, b = nb.variables_from_model_description(twin), nb.variables_from_model_description(native)
        assert a + _me_extras(native.stem, a) == b, native.name
        ra, rb = _md(twin), _md(native)
        ua, ub = _units(ra), _units(rb)  # the ME variables may bring units of their own
        assert {k: ub.get(k) for k in ua} == ua, native.name
        assert set(ub) - set(ua) <= {v.unit for v in _me_extras(native.stem, a)}, native.name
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
        extras = [v.name for v in _me_extras(native.stem, nb.variables_from_model_description(fmu_dir / native.name))]
        assert list(v2) + extras == list(v3), native.name
        for name, v in v2.items():
            w = v3[name]
            assert (v.valueReference, v.causality, v.variability, v.unit, v.description) == \
                   (w.valueReference, w.causality, w.variability, w.unit, w.description), (native.name, name)
            t3 = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Int32"}.get(v.type, v.type)
            assert w.type == t3, (native.name, name)
        # the dependencies on inputs (a Model Exchange plant also lists its continuous states)
        deps2 = {o.variable.name: sorted(d.name for d in o.dependencies) for o in twin.outputs}
        deps3 = {o.variable.name: sorted(d.name for d in o.dependencies if d.causality == "input")
                 for o in md3.outputs}
        assert deps2 == deps3, native.name
        states = {v.derivative.name for v in md3.modelVariables if v.derivative is not None}
        for o in md3.outputs:
            assert {d.name for d in o.dependencies if d.causality != "input"} <= states, (native.name, o.variable.name)
