"""modelDescription.xml of the native FMUs: reading a pythonfmu twin's (FMI 2.0) into
`NativeVar` s, and writing the FMI 2.0 and FMI 3.0 ones (Co-Simulation, and Model Exchange in
the same FMU when asked) plus the FMI 3.0 ``sources/buildDescription.xml``.

The writers are deterministic (same variables, token and options give the same bytes), so a
rebuild of an unchanged model gives the same modelDescription. Build-time only.
"""
from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Iterable, Mapping, Optional, Sequence
from xml.etree import ElementTree as ET

from fmu_support.native_codegen import TYPES, NativeBuildError, NativeVar, me_indicators, me_states, time_vr

__all__ = ["GENERATION_TOOL", "variables_from_model_description", "model_description_fmi2",
           "model_description_fmi3", "build_description"]

GENERATION_TOOL = "quadrotor-fmus native_build (C model + shared FMI layer, no Python)"
_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


# ---------------------------------------------------------------------- reading a twin


def _read_xml(fmu_or_xml: Path) -> ET.Element:
    p = Path(fmu_or_xml)
    if p.is_dir():
        p = p / "modelDescription.xml"
    if p.suffix.lower() == ".fmu":
        with zipfile.ZipFile(p) as z:
            return ET.fromstring(z.read("modelDescription.xml"))
    return ET.parse(p).getroot()


def _num(s: Optional[str], type_: str) -> Optional[float]:
    if s is None:
        return None
    return int(s) if type_ == "Integer" else float(s)


def _output_dependencies(root: ET.Element, svs: list[ET.Element]) -> dict[str, Optional[tuple[str, ...]]]:
    """``{output name: the input names it depends on}`` from ``ModelStructure/Outputs`` (None where
    the twin declares no dependencies)."""
    names = [sv.get("name") for sv in svs]
    inputs = {i for i, sv in enumerate(svs) if sv.get("causality") == "input"}
    deps: dict[str, Optional[tuple[str, ...]]] = {}
    ms = root.find("ModelStructure")
    outs = ms.find("Outputs") if ms is not None else None
    for u in (outs if outs is not None else []):
        name = names[int(u.get("index")) - 1]
        d = u.get("dependencies")
        # the inputs only (NativeVar.depends_on); a Model Exchange FMU also lists continuous states
        deps[name] = None if d is None else tuple(names[int(i) - 1] for i in d.split() if int(i) - 1 in inputs)
    return deps


def _start(typed: ET.Element, tag: str) -> object:
    start = typed.get("start")
    if start is not None:
        if tag == "Real":
            start = float(start)
        elif tag == "Integer":
            start = int(start)
        elif tag == "Boolean":
            start = start in ("true", "1")
    return start


def variables_from_model_description(fmu_or_xml: Path) -> list[NativeVar]:
    """The variables of an FMI 2.0 FMU (``.fmu``, extracted folder or ``modelDescription.xml``).

    Order, value references, types, causality, variability, initial, description,
    start, unit, min/max and the declared output dependencies on inputs are kept exactly, so a
    native FMU built from the list has the same interface as its pythonfmu twin.
    Enumeration variables are read as Integer.
    """
    root = _read_xml(Path(fmu_or_xml))
    if not (root.get("fmiVersion") or "").startswith("2."):
        raise NativeBuildError(f"{fmu_or_xml}: fmiVersion {root.get('fmiVersion')!r}, expected an FMI 2.0 twin")
    svs = list(root.find("ModelVariables") or [])
    deps = _output_dependencies(root, svs)
    out = []
    for sv in svs:
        typed = sv[0]
        tag = "Integer" if typed.tag == "Enumeration" else typed.tag
        if tag not in TYPES:
            raise NativeBuildError(f"{fmu_or_xml}: variable {sv.get('name')!r} has type {typed.tag}, "
                                   f"not one of {TYPES}")
        causality = sv.get("causality", "local")
        out.append(NativeVar(
            name=sv.get("name"), vr=int(sv.get("valueReference")), type=tag, causality=causality,
            variability=sv.get("variability", "continuous"), description=sv.get("description") or "",
            start=_start(typed, tag), unit=typed.get("unit"), initial=sv.get("initial"),
            lo=_num(typed.get("min"), tag), hi=_num(typed.get("max"), tag),
            depends_on=deps.get(sv.get("name")) if causality == "output" else None))
    return out


# ---------------------------------------------------------------------- parts shared by FMI 2.0 and 3.0


def _fmt_start(v: NativeVar) -> Optional[str]:
    if v.start is None:
        return None
    if v.type == "Real":
        return repr(float(v.start))
    if v.type == "Integer":
        return str(int(v.start))
    if v.type == "Boolean":
        return "true" if v.start in (True, "true", 1, "1") else "false"
    return str(v.start)


def _fmt_bound(x: Optional[float], type_: str) -> Optional[str]:
    """min / max text: 16 digits when they read back as the same double, else repr (pi / 2), as
    the pythonfmu shell writes them (fmu_support/shell.py ``_xml_real``), so the twins agree."""
    if x is None:
        return None
    if type_ != "Real":
        return str(int(x))
    text = f"{float(x):.16g}"
    return text if float(text) == float(x) else repr(float(x))


def _bounds(v: NativeVar) -> dict[str, str]:
    """``min`` / ``max`` attributes of a Real or Integer variable (those that are declared)."""
    out = {}
    if v.type in ("Real", "Integer"):
        for key, x in (("min", v.lo), ("max", v.hi)):
            s = _fmt_bound(x, v.type)
            if s is not None:
                out[key] = s
    return out


def _variable_attributes(v: NativeVar) -> dict[str, str]:
    """name, valueReference, description, causality, variability, initial (in this order)."""
    attrib = {"name": v.name, "valueReference": str(v.vr)}
    if v.description:
        attrib["description"] = v.description
    attrib["causality"] = v.causality
    attrib["variability"] = v.variability
    if v.initial:
        attrib["initial"] = v.initial
    return attrib


def _unit_definitions(units: Iterable[str], unit_definitions: Optional[Mapping[str, Mapping[str, float]]],
                      fmi_version: int) -> Optional[ET.Element]:
    units = sorted(set(units))
    if not units:
        return None
    if unit_definitions is None:
        from fmu_support.shell import UNIT_DEFINITIONS as unit_definitions  # noqa: N811
    ud = ET.Element("UnitDefinitions")
    for u in units:
        el = ET.SubElement(ud, "Unit", {"name": u})
        base = unit_definitions.get(u)
        if base:
            ET.SubElement(el, "BaseUnit", {k: (repr(float(val)) if k == "factor" else str(int(val)))
                                           for k, val in base.items()})
    return ud


def _add_log_categories_and_default_experiment(root: ET.Element, step_size: float | None) -> None:
    """The LogCategories and DefaultExperiment elements, the same in FMI 2.0 and 3.0."""
    lc = ET.SubElement(root, "LogCategories")
    for name, what in (("logStatusWarning", "warnings"), ("logStatusDiscard", "rejected steps"),
                       ("logStatusError", "errors (always reported)"), ("logStatusFatal", "fatal errors"),
                       ("logAll", "information messages")):
        ET.SubElement(lc, "Category", {"name": name, "description": what})
    de = {"startTime": "0.0"}
    if step_size is not None:
        de["stepSize"] = repr(float(step_size))
    ET.SubElement(root, "DefaultExperiment", de)


def _me_dependencies(v: NativeVar, ref: Mapping[str, int], states: Sequence[NativeVar]) -> Optional[str]:
    """``dependencies`` of an output: the declared inputs, plus (Model Exchange) every continuous
    state, conservatively (an output may depend on any state; the declaration only names inputs)."""
    if v.depends_on is None:
        return None
    deps = [ref[d] for d in v.depends_on] + [ref[s.name] for s in states]
    return " ".join(str(i) for i in sorted(set(deps)))


def _finish(root: ET.Element) -> bytes:
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


# ---------------------------------------------------------------------- FMI 2.0


def _fmi2_interfaces(root: ET.Element, model_identifier: str, source_names: Sequence[str],
                     model_exchange: bool) -> None:
    """<ModelExchange> (if asked) and <CoSimulation>, each with its SourceFiles (the C files)."""
    interfaces = []
    if model_exchange:
        interfaces.append(ET.SubElement(root, "ModelExchange", {
            "modelIdentifier": model_identifier, "needsExecutionTool": "false",
            "completedIntegratorStepNotNeeded": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
            "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "true",
            "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"}))
    interfaces.append(ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": model_identifier, "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "false"}))
    for el in interfaces:
        sf = ET.SubElement(el, "SourceFiles")
        for n in source_names:
            if n.endswith(".c"):
                ET.SubElement(sf, "File", {"name": n})


def _value_attributes(v: NativeVar, ref_of: Mapping[str, int], model_exchange: bool,
                      start: bool = True) -> dict[str, str]:
    """A variable's value attributes, in this order: start (when ``start``), unit, bounds and,
    in Model Exchange, the derivative's reference ``ref_of[state]`` (FMI 2.0 index, FMI 3.0 vr)."""
    attrib = {}
    text = _fmt_start(v) if start else None
    if text is not None:
        attrib["start"] = text
    if v.unit:
        attrib["unit"] = v.unit
    attrib.update(_bounds(v))
    if model_exchange and v.derivative_of is not None:
        attrib["derivative"] = str(ref_of[v.derivative_of])
    return attrib


def _fmi2_variables(root: ET.Element, variables: Sequence[NativeVar], index: Mapping[str, int],
                    model_exchange: bool) -> None:
    mv = ET.SubElement(root, "ModelVariables")
    for v in variables:
        sv = ET.SubElement(mv, "ScalarVariable", _variable_attributes(v))
        ET.SubElement(sv, v.type, _value_attributes(v, index, model_exchange))


def _fmi2_structure(root: ET.Element, variables: Sequence[NativeVar], index: Mapping[str, int],
                    model_exchange: bool) -> None:
    """<ModelStructure>: Outputs, Derivatives (Model Exchange), InitialUnknowns."""
    pairs = me_states(variables) if model_exchange else []
    states = [s for s, _ in pairs]
    ms = ET.SubElement(root, "ModelStructure")
    outputs = [v for v in variables if v.causality == "output"]
    initial: dict[int, dict] = {}
    if outputs:
        oe = ET.SubElement(ms, "Outputs")
        for v in outputs:
            attrib = {"index": str(index[v.name])}
            if v.depends_on is not None:
                attrib["dependencies"] = " ".join(str(index[d]) for d in v.depends_on)
            if v.initial in ("calculated", "approx"):
                # Model Exchange: no dependencies (= on every known; the declaration names inputs only)
                initial[index[v.name]] = {"index": attrib["index"]} if model_exchange else dict(attrib)
            if model_exchange and v.depends_on is not None:
                attrib["dependencies"] = _me_dependencies(v, index, states)
            ET.SubElement(oe, "Unknown", attrib)
    if pairs:
        de = ET.SubElement(ms, "Derivatives")
        for s_, d in pairs:
            ET.SubElement(de, "Unknown", {"index": str(index[d.name])})
            for x in (s_, d):  # states and derivatives computed at initialization (FMI 2.0, 3.4.8)
                if x.initial in ("calculated", "approx"):
                    initial.setdefault(index[x.name], {"index": str(index[x.name])})
    if initial:
        ie = ET.SubElement(ms, "InitialUnknowns")
        for i in sorted(initial):
            ET.SubElement(ie, "Unknown", initial[i])


def model_description_fmi2(model_identifier: str, variables: Sequence[NativeVar], token: str, description: str,
                           step_size: Optional[float], source_names: Sequence[str],
                           unit_definitions, model_exchange: bool = False) -> bytes:
    """The FMI 2.0 modelDescription.xml (``guid`` = ``token``; ``source_names``: the files of
    ``sources/``, whose ``.c`` ones are listed as SourceFiles)."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": model_identifier, "guid": token,
        **({"description": description} if description else {}),
        "generationTool": GENERATION_TOOL, "variableNamingConvention": "structured",
        "numberOfEventIndicators": str(len(me_indicators(variables)) if model_exchange else 0)})
    _fmi2_interfaces(root, model_identifier, source_names, model_exchange)
    ud = _unit_definitions([v.unit for v in variables if v.unit], unit_definitions, 2)
    if ud is not None:
        root.append(ud)
    _add_log_categories_and_default_experiment(root, step_size)
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    _fmi2_variables(root, variables, index, model_exchange)
    _fmi2_structure(root, variables, index, model_exchange)
    return _finish(root)


# ---------------------------------------------------------------------- FMI 3.0


def _fmi3_interfaces(root: ET.Element, model_identifier: str, model_exchange: bool) -> None:
    if model_exchange:
        ET.SubElement(root, "ModelExchange", {
            "modelIdentifier": model_identifier, "needsExecutionTool": "false",
            "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true",
            "canSerializeFMUState": "true", "providesDirectionalDerivatives": "false",
            "providesAdjointDerivatives": "false", "providesPerElementDependencies": "false",
            "needsCompletedIntegratorStep": "true", "providesEvaluateDiscreteStates": "false"})
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": model_identifier, "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true", "providesDirectionalDerivatives": "false",
        "providesAdjointDerivatives": "false", "canHandleVariableCommunicationStepSize": "true",
        "maxOutputDerivativeOrder": "0", "providesIntermediateUpdate": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false", "hasEventMode": "false",
        "providesEvaluateDiscreteStates": "false"})


def _fmi3_variables(root: ET.Element, variables: Sequence[NativeVar], vr_of: Mapping[str, int],
                    model_exchange: bool) -> None:
    """<ModelVariables>: the independent variable ``time`` first, then the declared ones."""
    mv = ET.SubElement(root, "ModelVariables")
    ET.SubElement(mv, "Float64", {"name": "time", "valueReference": str(time_vr(variables)),
                                  "description": "simulation time", "causality": "independent",
                                  "variability": "continuous", "unit": "s"})
    for v in variables:
        attrib = {**_variable_attributes(v),
                  **_value_attributes(v, vr_of, model_exchange, start=v.type != "String")}  # String: <Start>
        el = ET.SubElement(mv, _FMI3_TYPE[v.type], attrib)
        if v.type == "String" and v.start is not None:
            ET.SubElement(el, "Start", {"value": str(v.start)})


def _fmi3_structure(root: ET.Element, variables: Sequence[NativeVar], vr_of: Mapping[str, int],
                    model_exchange: bool) -> None:
    """<ModelStructure> in schema order: Output*, ContinuousStateDerivative*, InitialUnknown*,
    EventIndicator*."""
    pairs = me_states(variables) if model_exchange else []
    states = [s for s, _ in pairs]
    ms = ET.SubElement(root, "ModelStructure")
    for v in (v for v in variables if v.causality == "output"):
        attrib = {"valueReference": str(v.vr)}
        if v.depends_on is not None:
            attrib["dependencies"] = (_me_dependencies(v, vr_of, states) if model_exchange
                                      else " ".join(str(vr_of[d]) for d in v.depends_on))
        ET.SubElement(ms, "Output", attrib)
    for _, d in pairs:
        ET.SubElement(ms, "ContinuousStateDerivative", {"valueReference": str(d.vr)})
    initial_me = {x.name for p in pairs for x in p if x.initial in ("calculated", "approx")}
    for v in variables:
        if v.causality == "output" and v.initial in ("calculated", "approx"):
            attrib = {"valueReference": str(v.vr)}
            if v.depends_on is not None and not model_exchange:
                attrib["dependencies"] = " ".join(str(vr_of[d]) for d in v.depends_on)
            ET.SubElement(ms, "InitialUnknown", attrib)
        elif v.name in initial_me:
            ET.SubElement(ms, "InitialUnknown", {"valueReference": str(v.vr)})
    if model_exchange:
        for v in me_indicators(variables):
            ET.SubElement(ms, "EventIndicator", {"valueReference": str(v.vr)})


def model_description_fmi3(model_identifier: str, variables: Sequence[NativeVar], token: str, description: str,
                           step_size: Optional[float], unit_definitions, model_exchange: bool = False) -> bytes:
    """The FMI 3.0 modelDescription.xml (``instantiationToken`` = ``token``)."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": model_identifier, "instantiationToken": token,
        **({"description": description} if description else {}),
        "generationTool": GENERATION_TOOL, "variableNamingConvention": "structured"})
    _fmi3_interfaces(root, model_identifier, model_exchange)
    ud = _unit_definitions([v.unit for v in variables if v.unit] + ["s"], unit_definitions, 3)
    if ud is not None:
        root.append(ud)
    _add_log_categories_and_default_experiment(root, step_size)
    vr_of = {v.name: v.vr for v in variables}
    _fmi3_variables(root, variables, vr_of, model_exchange)
    _fmi3_structure(root, variables, vr_of, model_exchange)
    return _finish(root)


def build_description(model_identifier: str, c_names: Sequence[str]) -> bytes:
    """FMI 3.0 ``sources/buildDescription.xml``: one C99 SourceFileSet of ``c_names``."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    bc = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": model_identifier})
    sfs = ET.SubElement(bc, "SourceFileSet", {"language": "C99"})
    for n in c_names:
        ET.SubElement(sfs, "SourceFile", {"name": n})
    return _finish(root)
