"""Read and write SSP 1.0 system files (``.ssd`` and ``.ssp``).

What is read: ``ssd:Elements/ssd:Component`` (source relative to the ssd
file, ``resources/...`` inside an ssp), their connectors, ``ssd:Connections``,
``ssd:ParameterBindings`` with an inline ``ssv:ParameterSet`` or an external
``.ssv`` file (``source``), ``ssd:DefaultExperiment`` (startTime, stopTime),
the step size of an ``osp:FixedStepAlgorithm`` annotation, and the
multi-rate step multiple of a component from its annotation of type
``org.quadrotor-fmus.cosim``::

    <ssd:Component name="ctl" source="resources/Ctl.fmu">
      ...
      <ssd:Annotations>
        <ssc:Annotation type="org.quadrotor-fmus.cosim">
          <cosim:StepMultiple value="2"/>   <!-- xmlns:cosim="urn:quadrotor-fmus:cosim:1" -->
        </ssc:Annotation>
      </ssd:Annotations>
    </ssd:Component>

The same annotation selects the FMI interface a component runs through
(default Co-Simulation; Model Exchange is integrated by the master, see
:mod:`cosim.me`)::

    <ssc:Annotation type="org.quadrotor-fmus.cosim">
      <cosim:Interface value="ModelExchange"/>   <!-- or "CoSimulation" -->
    </ssc:Annotation>

Other tools ignore the annotation (libcosim then steps every component at
the base step, through Co-Simulation).

What is written is what libcosim's SSP parser needs (docs/design.md section 5):
the literal prefixes ``ssd:``, ``ssc:``, ``ssv:``, ``osp:``, every connector
declared with ``kind`` and a type child (``<ssc:Real/>`` ...), parameters
inline with their FMI type, and an ``osp:FixedStepAlgorithm baseStepSize``
annotation.

Types: SSP 1.0 has Real, Integer, Boolean, String and Enumeration.  FMI 3.0
Float32/Float64 connectors are written as ``ssc:Real``, IntN/UIntN as
``ssc:Integer``; an Enumeration connector as ``<ssc:Enumeration
name="T"/>`` with its type ``T`` (items from the FMU's TypeDefinitions) in
``ssc:Enumerations``.  Enumeration parameter values are read as an integer
or as an item name.
"""
from __future__ import annotations

import atexit
import math
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from urllib.parse import unquote, urlparse

from .errors import SystemValidationError
from .fmuinfo import fmu_info
from .system import Component, Connection, ParameterValue, System

__all__ = ["read_ssd", "read_ssp", "read_system", "write_ssd", "write_ssp", "NAMESPACES"]

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
COSIM = "urn:quadrotor-fmus:cosim:1"
OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
NAMESPACES = {"ssd": SSD, "ssc": SSC, "ssv": SSV, "osp": OSP, "cosim": COSIM, "oms": OMS}
OSP_ANNOTATION = "com.opensimulationplatform"
#: OMSimulator's annotation type: its command line needs oms:SimulationInformation on ssd:System
OMS_ANNOTATION = "org.openmodelica"
#: the one name of every component's parameter set: an importer that applies one named set
#: (rather than every set bound to a component) gets every binding
PARAMETER_SET_NAME = "parameters"
#: Annotation type of this master's own settings on a component:
#: ``<ssc:Annotation type="org.quadrotor-fmus.cosim"><cosim:StepMultiple value="2"/></ssc:Annotation>``
#: (multi-rate: the component steps every 2 base steps with twice the step),
#: ``<cosim:Interface value="ModelExchange"/>`` (the master integrates the FMU).
COSIM_ANNOTATION = "org.quadrotor-fmus.cosim"
SSP_ENTRY = "SystemStructure.ssd"

_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")


def _q(prefix: str, tag: str) -> str:
    return f"{{{NAMESPACES[prefix]}}}{tag}"


# ----------------------------------------------------------------------------- reading


def _parse_xml(path: Path, problems: list[str]) -> ET.Element | None:
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as exc:
        problems.append(f"{path}: malformed XML: {exc}")
    except OSError as exc:
        problems.append(f"{path}: cannot read: {exc}")
    return None


def _parse_value(vtype: str, text: str | None, where: str, problems: list[str]) -> ParameterValue | None:
    if text is None:
        problems.append(f"{where}: ssv:{vtype} has no 'value' attribute")
        return None
    try:
        if vtype == "Real":
            return float(text)
        if vtype == "Integer":
            return int(text)
        if vtype == "Enumeration":
            try:
                return int(text)
            except ValueError:
                return text  # an item name, resolved against the FMU's type (cosim.validation)
        if vtype == "Boolean":
            t = text.strip().lower()
            if t in ("true", "1"):
                return True
            if t in ("false", "0"):
                return False
            raise ValueError(text)
        return text
    except ValueError:
        problems.append(f"{where}: value {text!r} is not a valid {vtype}")
        return None


def _parse_parameter_set(pset: ET.Element, where: str, problems: list[str]) -> dict[str, ParameterValue]:
    values: dict[str, ParameterValue] = {}
    params = pset.find(_q("ssv", "Parameters"))
    if params is None:
        return values
    for p in params.findall(_q("ssv", "Parameter")):
        name = p.get("name")
        if not name:
            problems.append(f"{where}: ssv:Parameter without a name")
            continue
        pwhere = f"{where}, parameter '{name}'"
        for vtype in _TYPES:
            child = p.find(_q("ssv", vtype))
            if child is not None:
                value = _parse_value(vtype, child.get("value"), pwhere, problems)
                if value is not None:
                    values[name] = value
                break
        else:
            problems.append(f"{pwhere}: no ssv:Real/Integer/Boolean/String value")
    return values


def _read_bindings(comp: ET.Element, ssd_dir: Path, where: str, problems: list[str]) -> dict[str, ParameterValue]:
    values: dict[str, ParameterValue] = {}
    bindings = comp.find(_q("ssd", "ParameterBindings"))
    if bindings is None:
        return values
    for binding in bindings.findall(_q("ssd", "ParameterBinding")):
        prefix = binding.get("prefix", "")
        found: dict[str, ParameterValue] = {}
        source = binding.get("source")
        if source:
            ssv_path = _source_path(source, ssd_dir)
            root = _parse_xml(ssv_path, problems) if ssv_path.is_file() else None
            if not ssv_path.is_file():
                problems.append(f"{where}: parameter file {ssv_path} not found")
            elif root is not None:
                pset = root if root.tag == _q("ssv", "ParameterSet") else root.find(_q("ssv", "ParameterSet"))
                if pset is None:
                    problems.append(f"{ssv_path}: no ssv:ParameterSet")
                else:
                    found.update(_parse_parameter_set(pset, f"{where} ({ssv_path.name})", problems))
        inline = binding.find(_q("ssd", "ParameterValues"))
        if inline is not None:
            for pset in inline.findall(_q("ssv", "ParameterSet")):
                found.update(_parse_parameter_set(pset, where, problems))
        for name, value in found.items():
            if prefix and name.startswith(prefix):
                name = name[len(prefix):]
            values[name] = value
    return values


def _source_path(source: str, base: Path) -> Path:
    if source.startswith("file:"):
        return Path(unquote(urlparse(source).path))
    p = Path(source)
    return p if p.is_absolute() else base / p


def _float_attr(el: ET.Element, attr: str, where: str, problems: list[str]) -> float | None:
    text = el.get(attr)
    if text is None:
        return None
    try:
        return float(text)
    except ValueError:
        problems.append(f"{where}: {attr}={text!r} is not a number")
        return None


def _read_step_multiple(el: ET.Element, where: str, problems: list[str]) -> int:
    """The cosim:StepMultiple annotation of a component (default 1)."""
    multiple = 1
    for ann in el.iter(_q("ssc", "Annotation")):
        if ann.get("type") != COSIM_ANNOTATION:
            continue
        sm = ann.find(_q("cosim", "StepMultiple"))
        if sm is not None:
            try:
                multiple = int(sm.get("value", ""))
                if multiple < 1:
                    raise ValueError
            except ValueError:
                problems.append(f"{where}: cosim:StepMultiple value={sm.get('value')!r} is not a positive integer")
    return multiple


#: how the cosim:Interface annotation spells the interfaces (written); reading
#: also accepts "cs" / "me" (see :func:`cosim.system.normalize_interface`)
INTERFACE_VALUES = {"cs": "CoSimulation", "me": "ModelExchange"}


def _read_interface(el: ET.Element, where: str, problems: list[str]) -> str:
    """The cosim:Interface annotation of a component (default "cs")."""
    from .system import normalize_interface

    interface = "cs"
    for ann in el.iter(_q("ssc", "Annotation")):
        if ann.get("type") != COSIM_ANNOTATION:
            continue
        it = ann.find(_q("cosim", "Interface"))
        if it is not None:
            try:
                interface = normalize_interface(it.get("value", ""))
            except ValueError:
                problems.append(f"{where}: cosim:Interface value={it.get('value')!r} is not "
                                "'CoSimulation' or 'ModelExchange'")
    return interface


def _read_step_hint(el: ET.Element, where: str, problems: list[str]) -> float | None:
    """libcosim's osp:StepSizeHint of a component [s], or None."""
    for ann in el.iter(_q("ssc", "Annotation")):
        if ann.get("type") != OSP_ANNOTATION:
            continue
        hint = ann.find(_q("osp", "StepSizeHint"))
        if hint is not None:
            value = _float_attr(hint, "value", f"{where}: osp:StepSizeHint", problems)
            if value is not None and not (value > 0 and math.isfinite(value)):
                problems.append(f"{where}: osp:StepSizeHint value={value!r} is not a positive step")
                return None
            return value
    return None


def _read_component(el: ET.Element, base: Path, shown, problems: list[str]) -> Component | None:
    """One ssd:Component: name, FMU source, parameter bindings, step multiple."""
    if el.tag != _q("ssd", "Component"):
        problems.append(f"{shown}: element {el.tag.split('}')[-1]} '{el.get('name')}' is not supported (only ssd:Component)")
        return None
    cname, source = el.get("name"), el.get("source")
    if not cname:
        problems.append(f"{shown}: ssd:Component without a name (source {source!r})")
        return None
    where = f"{shown}: component '{cname}'"
    if not source:
        problems.append(f"{where}: no source attribute")
        return None
    ctype = el.get("type", "application/x-fmu-sharedlibrary")
    if ctype != "application/x-fmu-sharedlibrary":
        problems.append(f"{where}: type {ctype!r} is not an FMU")
    params = _read_bindings(el, base, where, problems)
    src = _source_path(source, base)
    try:
        src = src.relative_to(base) if src.is_absolute() else Path(source)
    except ValueError:
        pass
    multiple = _read_step_multiple(el, where, problems)
    interface = _read_interface(el, where, problems)
    hint = _read_step_hint(el, where, problems)
    return Component(cname, src, params, step_multiple=multiple, interface=interface, step_hint=hint)


def _read_components(system_el: ET.Element, base: Path, shown, problems: list[str]) -> list[Component]:
    """The ssd:Elements of the system."""
    components: list[Component] = []
    elements = system_el.find(_q("ssd", "Elements"))
    for el in list(elements) if elements is not None else []:
        comp = _read_component(el, base, shown, problems)
        if comp is not None:
            components.append(comp)
    return components


def _read_connections(system_el: ET.Element, shown, problems: list[str]) -> list[Connection]:
    """The ssd:Connections between components (system connectors are refused)."""
    connections: list[Connection] = []
    conns = system_el.find(_q("ssd", "Connections"))
    for el in conns.findall(_q("ssd", "Connection")) if conns is not None else []:
        attrs = [el.get(a) for a in ("startElement", "startConnector", "endElement", "endConnector")]
        if not all(attrs):
            missing = [a for a, v in zip(("startElement", "startConnector", "endElement", "endConnector"), attrs) if not v]
            problems.append(
                f"{shown}: connection {el.get('startElement')}.{el.get('startConnector')} -> "
                f"{el.get('endElement')}.{el.get('endConnector')}: missing {', '.join(missing)} "
                "(connections to system connectors are not supported)"
            )
            continue
        connections.append(Connection(*attrs))
    return connections


def _read_experiment(root: ET.Element, shown,
                     problems: list[str]) -> tuple[float, float | None, float | None, float | None]:
    """ssd:DefaultExperiment: start time, stop time, this master's step (``cosim:StepSize``,
    else the osp:FixedStepAlgorithm step) and libcosim's base step when it differs."""
    start_time, stop_time, step, mine = 0.0, None, None, None
    de = root.find(_q("ssd", "DefaultExperiment"))
    if de is not None:
        where = f"{shown}: ssd:DefaultExperiment"
        t0 = _float_attr(de, "startTime", where, problems)
        start_time = 0.0 if t0 is None else t0
        stop_time = _float_attr(de, "stopTime", where, problems)
        for fixed in de.iter(_q("osp", "FixedStepAlgorithm")):
            attr = "baseStepSize" if fixed.get("baseStepSize") is not None else "stepSize"
            step = _float_attr(fixed, attr, f"{where}: osp:FixedStepAlgorithm", problems)
            break
        for ann in de.iter(_q("ssc", "Annotation")):
            if ann.get("type") == COSIM_ANNOTATION and ann.find(_q("cosim", "StepSize")) is not None:
                mine = _float_attr(ann.find(_q("cosim", "StepSize")), "value", f"{where}: cosim:StepSize", problems)
    if mine is not None and step is not None and mine != step:
        return start_time, stop_time, mine, step
    return start_time, stop_time, step if mine is None else mine, None


def read_ssd(path: str | Path, *, base_dir: Path | None = None, label: Path | None = None) -> System:
    """Read an SSP 1.0 SystemStructureDescription file.

    Parameters
    ----------
    path : path-like
        The ``.ssd`` file.
    base_dir : Path, optional
        Directory component sources and ``.ssv`` files are relative to
        (default: the directory of ``path``).
    label : Path, optional
        File name to use in messages and ``System.source_file``.

    Raises
    ------
    SystemValidationError
        On malformed XML or elements that cannot be understood (all listed).
        Problems with the FMUs themselves are left to :func:`validate_system`.
    """
    path = Path(path)
    base = Path(base_dir) if base_dir is not None else path.resolve().parent
    shown = label if label is not None else path
    problems: list[str] = []
    root = _parse_xml(path, problems)
    if root is None:
        if label is not None:
            problems = [p.replace(str(path), f"{label}!{path.name}") for p in problems]
        raise SystemValidationError(problems)
    if root.tag != _q("ssd", "SystemStructureDescription"):
        raise SystemValidationError([f"{shown}: root element is {root.tag}, not ssd:SystemStructureDescription"])
    system_el = root.find(_q("ssd", "System"))
    if system_el is None:
        raise SystemValidationError([f"{shown}: no ssd:System element"])
    name = system_el.get("name") or root.get("name") or path.stem

    components = _read_components(system_el, base, shown, problems)
    connections = _read_connections(system_el, shown, problems)
    start_time, stop_time, step, osp_base = _read_experiment(root, shown, problems)
    if problems:
        raise SystemValidationError(problems)
    if osp_base is None and step is not None:
        # a hint equal to the component's own step (step_multiple x step, as the writer puts it
        # for libcosim) says nothing more: keep it unset, so a written system reads back equal
        for c in components:
            if c.step_hint is not None and abs(c.step_hint - c.step_multiple * step) <= 1e-12 * c.step_hint:
                c.step_hint = None
    return System(
        name=name,
        components=components,
        connections=connections,
        start_time=start_time,
        stop_time=stop_time,
        step_size=step,
        base_dir=base,
        source_file=Path(shown),
        osp_base_step=osp_base,
    )


_extracted: list[Path] = []


def _cleanup() -> None:
    for d in _extracted:
        shutil.rmtree(d, ignore_errors=True)


atexit.register(_cleanup)


def read_ssp(path: str | Path, *, unzipdir: str | Path | None = None) -> System:
    """Read an ``.ssp`` archive: extract it and read its ``SystemStructure.ssd``.

    Parameters
    ----------
    path : path-like
    unzipdir : path-like, optional
        Where to extract; default a temporary directory removed at exit.
    """
    path = Path(path)
    if not zipfile.is_zipfile(path):
        raise SystemValidationError([f"{path}: not an SSP file (not a zip archive)" if path.exists() else f"{path}: file not found"])
    with zipfile.ZipFile(path) as z:
        if SSP_ENTRY not in z.namelist():
            raise SystemValidationError([f"{path}: no {SSP_ENTRY} in the archive"])
        if unzipdir is None:
            target = Path(tempfile.mkdtemp(prefix=path.stem + "_ssp_"))
            _extracted.append(target)
        else:
            target = Path(unzipdir)
            target.mkdir(parents=True, exist_ok=True)
        z.extractall(target)
    return read_ssd(target / SSP_ENTRY, base_dir=target, label=path)


def read_system(path: str | Path) -> System:
    """Read a ``.ssd`` or ``.ssp`` file (by extension)."""
    path = Path(path)
    if path.suffix.lower() == ".ssp":
        return read_ssp(path)
    if path.suffix.lower() == ".ssd":
        if not path.is_file():
            raise SystemValidationError([f"{path}: file not found"])
        return read_ssd(path)
    raise SystemValidationError([f"{path}: unknown system file type (expected .ssd or .ssp)"])


# ----------------------------------------------------------------------------- writing


def _fmt_value(vtype: str, value: ParameterValue) -> str:
    if vtype == "Real":
        v = float(value)
        if math.isnan(v):
            return "NaN"
        if math.isinf(v):
            return "INF" if v > 0 else "-INF"
        return repr(v)
    if vtype in ("Integer", "Enumeration"):
        return str(int(value))
    if vtype == "Boolean":
        return "true" if value else "false"
    return str(value)


def _python_type(value: ParameterValue) -> str:
    if isinstance(value, bool):
        return "Boolean"
    if isinstance(value, int):
        return "Integer"
    if isinstance(value, float):
        return "Real"
    return "String"


def _parameter_set(c, info) -> ET.Element:
    pset = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": PARAMETER_SET_NAME})
    params = ET.SubElement(pset, _q("ssv", "Parameters"))
    for pname, value in c.parameters.items():
        var = info.variables.get(pname)
        vtype = var.base if var is not None else _python_type(value)
        if var is not None and var.type == "Enumeration":
            if isinstance(value, str):
                value = dict(var.items)[value]
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": pname})
        ET.SubElement(p, _q("ssv", vtype), {"value": _fmt_value(vtype, value)})
    return pset


def _build_tree(system: System, sources: dict[str, str],
                ssv_files: dict[str, str] | None = None) -> tuple[ET.ElementTree, dict[str, ET.ElementTree]]:
    """The ssd tree; with ``ssv_files`` (component -> file name) the parameter
    sets go to external ``.ssv`` trees, also returned."""
    for prefix, uri in NAMESPACES.items():
        ET.register_namespace(prefix, uri)
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"name": system.name, "version": "1.0"})
    sys_el = ET.SubElement(root, _q("ssd", "System"), {"name": system.name})
    elements = ET.SubElement(sys_el, _q("ssd", "Elements"))
    problems: list[str] = []
    external: dict[str, ET.ElementTree] = {}
    enumerations: dict[str, tuple[tuple[str, int], ...]] = {}
    for c in system.components:
        try:
            info = fmu_info(system.resolve(c))
        except (OSError, ValueError) as exc:
            problems.append(f"component '{c.name}': {exc}")
            continue
        comp = ET.SubElement(
            elements,
            _q("ssd", "Component"),
            {"name": c.name, "source": sources[c.name], "type": "application/x-fmu-sharedlibrary"},
        )
        connectors = ET.SubElement(comp, _q("ssd", "Connectors"))
        declared = [n for n in info.variables if info.variables[n].causality in ("input", "output")]
        declared += [n for n in c.parameters if n not in declared]
        for vname in declared:
            var = info.variables.get(vname)
            if var is None:
                problems.append(f"component '{c.name}': FMU {info.path.name} has no variable '{vname}'")
                continue
            kind = var.causality if var.causality in ("input", "output", "parameter", "calculatedParameter") else "parameter"
            conn_el = ET.SubElement(connectors, _q("ssd", "Connector"), {"name": vname, "kind": kind})
            if var.type == "Enumeration" and var.declared_type and var.items:
                ET.SubElement(conn_el, _q("ssc", "Enumeration"), {"name": var.declared_type})
                enumerations.setdefault(var.declared_type, var.items)
            else:
                ET.SubElement(conn_el, _q("ssc", var.base if var.base in _TYPES else var.type))
        if c.parameters:
            bindings = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
            pset = _parameter_set(c, info)
            if ssv_files is not None:
                ET.SubElement(bindings, _q("ssd", "ParameterBinding"),
                              {"type": "application/x-ssp-parameter-set", "source": ssv_files[c.name]})
                ET.indent(pset, space="  ")
                external[ssv_files[c.name]] = ET.ElementTree(pset)
            else:
                binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
                values = ET.SubElement(binding, _q("ssd", "ParameterValues"))
                values.append(pset)
        multiple, interface = getattr(c, "step_multiple", 1), getattr(c, "interface", "cs")
        hint = c.step_hint if c.step_hint is not None else (
            multiple * system.step_size if system.step_size is not None and system.osp_base_step is None else None)
        if multiple != 1 or interface != "cs" or hint is not None:
            anns = ET.SubElement(comp, _q("ssd", "Annotations"))
            if hint is not None:  # libcosim: this component's step (its decimation factor on the base step)
                osp = ET.SubElement(anns, _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
                ET.SubElement(osp, _q("osp", "StepSizeHint"), {"value": repr(float(hint))})
            if multiple != 1 or interface != "cs":
                ann = ET.SubElement(anns, _q("ssc", "Annotation"), {"type": COSIM_ANNOTATION})
                if multiple != 1:
                    ET.SubElement(ann, _q("cosim", "StepMultiple"), {"value": str(int(multiple))})
                if interface != "cs":
                    ET.SubElement(ann, _q("cosim", "Interface"), {"value": INTERFACE_VALUES[interface]})
    if problems:
        raise SystemValidationError(problems)
    if system.connections:
        conns = ET.SubElement(sys_el, _q("ssd", "Connections"))
        for k in system.connections:
            ET.SubElement(
                conns,
                _q("ssd", "Connection"),
                {
                    "startElement": k.start_element,
                    "startConnector": k.start_connector,
                    "endElement": k.end_element,
                    "endConnector": k.end_connector,
                },
            )
    if enumerations:
        enums = ET.SubElement(root, _q("ssc", "Enumerations"))
        for ename, items in enumerations.items():
            e = ET.SubElement(enums, _q("ssc", "Enumeration"), {"name": ename})
            for iname, ivalue in items:
                ET.SubElement(e, _q("ssc", "Item"), {"name": iname, "value": str(ivalue)})
    de_attrs = {"startTime": repr(float(system.start_time))}
    if system.stop_time is not None:
        de_attrs["stopTime"] = repr(float(system.stop_time))
    base = system.osp_base_step if system.osp_base_step is not None else system.step_size
    if base is not None:
        # OMSimulator's command line refuses a system without its SimulationInformation
        # (a fixed-step master on the base step; it ignores the other annotations)
        oms_ann = ET.SubElement(ET.SubElement(sys_el, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                                {"type": OMS_ANNOTATION})
        info_el = ET.SubElement(ET.SubElement(oms_ann, _q("oms", "Annotations")), _q("oms", "SimulationInformation"))
        ET.SubElement(info_el, _q("oms", "FixedStepMaster"), {"description": "oms-ma", "stepSize": repr(float(base)),
                                                               "absoluteTolerance": "0.0001",
                                                               "relativeTolerance": "0.0001"})
    de = ET.SubElement(root, _q("ssd", "DefaultExperiment"), de_attrs)
    if base is not None:
        anns = ET.SubElement(de, _q("ssd", "Annotations"))
        ann = ET.SubElement(anns, _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
        alg = ET.SubElement(ann, _q("osp", "Algorithm"))
        ET.SubElement(alg, _q("osp", "FixedStepAlgorithm"), {"baseStepSize": repr(float(base))})
        if system.osp_base_step is not None:  # this master's own step, when libcosim's base step differs
            mine = ET.SubElement(anns, _q("ssc", "Annotation"), {"type": COSIM_ANNOTATION})
            ET.SubElement(mine, _q("cosim", "StepSize"), {"value": repr(float(system.step_size))})
    ET.indent(root, space="  ")
    return ET.ElementTree(root), external


def _write_tree(tree: ET.ElementTree, path: Path) -> None:
    # ElementTree declares only the namespaces it uses; libcosim looks for the
    # literal prefixes, which register_namespace guarantees.
    tree.write(path, encoding="UTF-8", xml_declaration=True)


def _ssv_names(system: System, prefix: str) -> dict[str, str]:
    return {c.name: f"{prefix}{c.name}.ssv" for c in system.components if c.parameters}


def write_ssd(system: System, path: str | Path, *, parameters: str = "inline") -> Path:
    """Write ``system`` as an ``.ssd`` file; sources are written relative to it.

    Parameters
    ----------
    parameters : {"inline", "external"}
        Parameter sets inline in the ssd, or one ``<ssd stem>_<component>.ssv``
        file per component beside it (``ssd:ParameterBinding source=...``).

    Returns
    -------
    Path
        The file written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ssd_dir = path.resolve().parent
    sources = {}
    for c in system.components:
        src = system.resolve(c)
        try:
            sources[c.name] = Path(os.path.relpath(src, ssd_dir)).as_posix()
        except ValueError:  # different drive on Windows
            sources[c.name] = src.as_uri()
    _check_parameters_mode(parameters)
    ssv = _ssv_names(system, f"{path.stem}_") if parameters == "external" else None
    tree, external = _build_tree(system, sources, ssv)
    _write_tree(tree, path)
    for name, t in external.items():
        _write_tree(t, path.parent / name)
    return path


def _check_parameters_mode(parameters: str) -> None:
    if parameters not in ("inline", "external"):
        raise ValueError(f"parameters must be 'inline' or 'external', not {parameters!r}")


def write_ssp(system: System, path: str | Path, *, parameters: str = "inline") -> Path:
    """Write ``system`` as an ``.ssp`` archive with its FMUs in ``resources/``.

    FMU files used by several components are stored once; different files
    with the same name are stored under distinct names.  With
    ``parameters="external"`` each component's parameter set is stored as
    ``resources/<component>.ssv``.
    """
    _check_parameters_mode(parameters)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stored: dict[Path, str] = {}
    used: set[str] = set()
    sources: dict[str, str] = {}
    for c in system.components:
        src = system.resolve(c)
        if src not in stored:
            name, k = src.name, 1
            while name in used:
                name = f"{src.stem}_{k}{src.suffix}"
                k += 1
            used.add(name)
            stored[src] = f"resources/{name}"
        sources[c.name] = stored[src]
    ssv = _ssv_names(system, "resources/") if parameters == "external" else None
    tree, external = _build_tree(system, sources, ssv)
    with tempfile.TemporaryDirectory() as tmp:
        ssd = Path(tmp) / SSP_ENTRY
        _write_tree(tree, ssd)
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
            z.write(ssd, SSP_ENTRY)
            for name, t in external.items():
                f = Path(tmp) / Path(name).name
                _write_tree(t, f)
                z.write(f, name)
            for src, arc in stored.items():
                z.write(src, arc)
    return path
