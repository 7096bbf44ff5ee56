"""Build native (C, Python-free) FMUs: FMI 2.0 and FMI 3.0 Co-Simulation, and Model Exchange
in the same FMU for models that offer it (``model_exchange=True``, DESIGN section 11).

A native FMU is one model file ``native/models/<Model>.c`` (+ ``<Model>.h`` with its
``ModelData`` struct, see ``native/include/qfmu.h``) compiled together with

* ``<Model>_vars.c``, generated here from the variable list (`NativeVar`): the table
  ``QF_VARS`` (``offsetof(ModelData, <name>)`` per variable, sorted by value reference),
  ``QF_NVARS``, ``QF_MODEL_IDENTIFIER``, ``QF_TOKEN``, plus compile-time checks that
  every field has the size of its FMI type;
* ``qf_config.h``, generated here: ``QF_MODEL_EXCHANGE`` 1 or 0 (read by the layers; with 1
  the model provides the Model Exchange symbols of ``qfmu.h`` and ``<Model>_vars.c`` also
  holds the declared state and indicator names);
* every ``native/common/*.c`` (prng, qjson, ... shared helpers);
* the layer core ``native/layer/qf_layer.c`` and one FMI layer
  (``native/fmi2/fmi2_layer.c`` or ``native/fmi3/fmi3_layer.c``);

against the FMI headers fmpy ships (``fmpy/c-code``). The generated file includes
``"<stem>.h"`` where ``<stem>`` is the stem of the first entry of ``c_sources``: the
model's header is named after its C file (``Setpoints.c`` -> ``Setpoints.h``), which
need not equal the model identifier. Every ``#include`` in the sources is by base name
(``"qfmu.h"``, ``"prng.h"``): the include path holds ``native/include``,
``native/common``, ``native/layer``, the folder of every model source and ``include_dirs``;
``sources/`` in the FMU is flat, so ``fmpy.build.build_platform_binary`` (cmake, with
``sources/`` as include directory) rebuilds it on any platform.

Typical use (what ``build_fmus.py`` does)::

    variables = variables_from_model_description("fmus/Setpoints.fmu")
    build_native_fmu("Setpoints", variables, [ROOT / "native/models/Setpoints.c"], ROOT / "fmus/native",
                     step_size=0.1)

Build-time only (needs gcc or cc, fmpy); never imported inside an FMU.
"""
from __future__ import annotations

import hashlib
import math
import os
import re
import shutil
import subprocess
import tempfile
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Optional, Sequence
from xml.etree import ElementTree as ET

from fmu_support import cross  # the platforms and their compilers and flags

__all__ = [
    "NativeVar",
    "NativeBuildError",
    "NativeBuildWarning",
    "variables_from_model_description",
    "build_native_fmu",
    "compile_native_library",
    "find_c_compiler",
    "fmi_headers_dir",
    "model_sources",
    "NATIVE_DIR",
    "GENERATION_TOOL",
    "field_of",
    "me_states",
    "me_indicators",
    "generate_vars_c",
    "generate_config_h",
]

ROOT = Path(__file__).resolve().parent.parent
NATIVE_DIR = ROOT / "native"
GENERATION_TOOL = "quadrotor-fmus native_build (C model + shared FMI layer, no Python)"
CFLAGS = list(cross.LINUX_FLAGS)

_TYPES = ("Real", "Integer", "Boolean", "String")
_CAUSALITIES = ("parameter", "input", "output", "local")
_VARIABILITIES = ("fixed", "tunable", "discrete", "continuous", "constant")
_QF_TYPE = {"Real": "QF_REAL", "Integer": "QF_INTEGER", "Boolean": "QF_BOOLEAN", "String": "QF_STRING"}
_QF_CAUS = {"parameter": "QF_PARAMETER", "input": "QF_INPUT", "output": "QF_OUTPUT", "local": "QF_LOCAL"}
_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


class NativeBuildWarning(UserWarning):
    """The C compiler warned while building a native FMU (the FMU is still built)."""


class NativeBuildError(RuntimeError):
    """A native FMU could not be built or is invalid (the message says what and where)."""


@dataclass(frozen=True)
class NativeVar:
    """One FMU variable, as the modelDescription declares it."""

    name: str
    vr: int
    type: str  # 'Real' | 'Integer' | 'Boolean' | 'String'
    causality: str  # 'parameter' | 'input' | 'output' | 'local'
    variability: str  # 'fixed' | 'tunable' | 'discrete' | 'continuous'
    description: str
    start: object = None
    unit: str | None = None
    initial: str | None = None
    lo: float | None = None
    hi: float | None = None
    depends_on: tuple[str, ...] | None = None  # outputs: input names it depends on (None = undeclared)
    # Model Exchange (native flavours only; see qfmu.h):
    field: str | None = None  # the ModelData lvalue behind the variable ("x[3]"); default: the name
    derivative_of: str | None = None  # this variable is der(<that variable>), a continuous state
    event_indicator: bool = False  # FMI 3.0 <EventIndicator> (FMI 2.0 only counts them)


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
    out = []
    for sv in svs:
        typed = sv[0]
        tag = "Integer" if typed.tag == "Enumeration" else typed.tag
        if tag not in _TYPES:
            raise NativeBuildError(f"{fmu_or_xml}: variable {sv.get('name')!r} has type {typed.tag}, "
                                   f"not one of {_TYPES}")
        start = typed.get("start")
        if start is not None:
            if tag == "Real":
                start = float(start)
            elif tag == "Integer":
                start = int(start)
            elif tag == "Boolean":
                start = start in ("true", "1")
        causality = sv.get("causality", "local")
        out.append(NativeVar(
            name=sv.get("name"), vr=int(sv.get("valueReference")), type=tag, causality=causality,
            variability=sv.get("variability", "continuous"), description=sv.get("description") or "",
            start=start, unit=typed.get("unit"), initial=sv.get("initial"),
            lo=_num(typed.get("min"), tag), hi=_num(typed.get("max"), tag),
            depends_on=deps.get(sv.get("name")) if causality == "output" else None))
    return out


_C_IDENT = r"[A-Za-z_][A-Za-z0-9_]*"
_FIELD_RE = re.compile(rf"({_C_IDENT})(?:\[([0-9]+)\])?")
# FMI structured names (FMI 2.0 section 2.2.9, FMI 3.0 section 2.4.7.5.1) without quoted names
_SNAME = rf"{_C_IDENT}(?:\[[0-9]+(?:,[0-9]+)*\])?"
_STRUCTURED_RE = re.compile(rf"(?:{_SNAME}(?:\.{_SNAME})*|der\({_SNAME}(?:\.{_SNAME})*(?:,[0-9]+)?\))")


def field_of(v: NativeVar) -> str:
    """The ModelData lvalue behind ``v`` (``v.field``, default the name)."""
    return v.field if v.field is not None else v.name


def me_states(variables: Sequence[NativeVar]) -> list[tuple[NativeVar, NativeVar]]:
    """``(state, derivative)`` pairs in the order the derivatives are declared: the order of the
    continuous-state vector (``qf_me_get_states``, ``fmi2GetContinuousStates``, ...)."""
    by_name = {v.name: v for v in variables}
    return [(by_name[v.derivative_of], v) for v in variables if v.derivative_of is not None]


def me_indicators(variables: Sequence[NativeVar]) -> list[NativeVar]:
    """The event-indicator variables in declaration order (the order of ``fmi2GetEventIndicators``)."""
    return [v for v in variables if v.event_indicator]


def _check_variables(model_identifier: str, variables: Sequence[NativeVar], model_exchange: bool = False) -> None:
    if not re.fullmatch(_C_IDENT, model_identifier):
        raise NativeBuildError(f"model identifier {model_identifier!r} is not a C identifier")
    seen_names, seen_vrs, seen_fields = set(), set(), {}
    names = {v.name: v for v in variables}
    for v in variables:
        where = f"{model_identifier}: variable {v.name!r}"
        if v.field is None:
            if not re.fullmatch(_C_IDENT, v.name or ""):
                raise NativeBuildError(f"{where}: the name must be a C identifier (it names a ModelData field); "
                                       "give NativeVar.field for any other FMI name")
        else:
            if not _FIELD_RE.fullmatch(v.field):
                raise NativeBuildError(f"{where}: field {v.field!r} is not a ModelData lvalue of the form "
                                       "'ident' or 'ident[int]'")
            if not _STRUCTURED_RE.fullmatch(v.name or ""):
                raise NativeBuildError(f"{where}: the name is not an FMI structured name (e.g. 'x', 'a.b[2]', "
                                       "'der(x)')")
        if v.name in seen_names:
            raise NativeBuildError(f"{where}: declared twice")
        if v.vr in seen_vrs:
            raise NativeBuildError(f"{where}: value reference {v.vr} used twice")
        f = field_of(v)
        if f in seen_fields:
            raise NativeBuildError(f"{where}: ModelData field {f!r} already holds variable {seen_fields[f]!r}")
        seen_names.add(v.name)
        seen_vrs.add(v.vr)
        seen_fields[f] = v.name
        if v.type not in _TYPES:
            raise NativeBuildError(f"{where}: type {v.type!r} is not one of {_TYPES}")
        if v.causality not in _CAUSALITIES:
            raise NativeBuildError(f"{where}: causality {v.causality!r} is not one of {_CAUSALITIES}")
        if v.variability not in _VARIABILITIES:
            raise NativeBuildError(f"{where}: variability {v.variability!r} is not one of {_VARIABILITIES}")
        if v.name == "time":
            raise NativeBuildError(f"{where}: the name 'time' is FMI 3.0's independent variable")
        if v.unit is not None and v.type != "Real":
            raise NativeBuildError(f"{where}: unit on a {v.type} variable")
        for d in v.depends_on or ():
            if d not in names or names[d].causality != "input":
                raise NativeBuildError(f"{where}: depends on {d!r}, which is not an input")
    # Model Exchange declarations
    derivative_of: dict[str, str] = {}
    for v in variables:
        where = f"{model_identifier}: variable {v.name!r}"
        if v.derivative_of is not None:
            s = names.get(v.derivative_of)
            if s is None:
                raise NativeBuildError(f"{where}: derivative_of {v.derivative_of!r} names no variable")
            if s.type != "Real" or s.variability != "continuous":
                raise NativeBuildError(f"{where}: derivative_of {s.name!r}, which is not a Real continuous "
                                       f"variable ({s.type}, {s.variability}): a continuous state must be")
            if s.causality not in ("output", "local"):
                raise NativeBuildError(f"{where}: derivative_of {s.name!r}, a {s.causality}: a continuous "
                                       "state is an output or a local")
            if s.derivative_of is not None:
                raise NativeBuildError(f"{where}: derivative_of {s.name!r}, itself a derivative (second-order "
                                       "states are not supported: declare the first derivative as a state)")
            if v.type != "Real" or v.variability != "continuous" or v.causality not in ("output", "local"):
                raise NativeBuildError(f"{where}: a derivative must be a Real continuous output or local")
            if s.name in derivative_of:
                raise NativeBuildError(f"{where}: {s.name!r} already has the derivative "
                                       f"{derivative_of[s.name]!r}")
            derivative_of[s.name] = v.name
        if v.event_indicator:
            if v.type != "Real" or v.variability != "continuous" or v.causality not in ("output", "local"):
                raise NativeBuildError(f"{where}: an event indicator must be a Real continuous output or local")
    me_declared = [v.name for v in variables if v.derivative_of is not None or v.event_indicator]
    if not model_exchange and me_declared:
        raise NativeBuildError(f"{model_identifier}: {', '.join(repr(n) for n in me_declared[:4])} "
                               f"declare{'s' if len(me_declared) == 1 else ''} Model Exchange variables "
                               "(derivative_of / event_indicator) but model_exchange is False")
    if model_exchange and not derivative_of:
        raise NativeBuildError(f"{model_identifier}: model_exchange=True needs at least one continuous state "
                               "(a variable with derivative_of)")


# ---------------------------------------------------------------------- generated C


def _c_string(s: str) -> str:
    out = ['"']
    for ch in s.encode("utf-8"):
        c = chr(ch)
        if c in '"\\':
            out.append("\\" + c)
        elif 32 <= ch < 127 and c != "?":
            out.append(c)
        else:
            out.append(f"\\{ch:03o}")
    out.append('"')
    return "".join(out)


def _c_double(x: Optional[float], default: str) -> str:
    if x is None:
        return default
    x = float(x)
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return repr(x) if "e" in repr(x) or "." in repr(x) else repr(x) + ".0"


def generate_vars_c(model_identifier: str, variables: Sequence[NativeVar], header: str, token: str,
                    model_exchange: bool = False) -> str:
    """The text of ``<Model>_vars.c`` (the QF_VARS table of ``qfmu.h``).

    With ``model_exchange`` it also defines the Model Exchange tables of the layer
    (``native/layer/qf_layer.h``): the number of declared states and indicators (checked
    against the model's ``QF_NX`` / ``QF_NZ`` at instantiation) and their names (messages).
    """
    rows, checks = [], []
    size = {"Real": "sizeof(double)", "Integer": "sizeof(int)", "Boolean": "sizeof(int)",
            "String": "QF_STRING_MAX"}
    for v in sorted(variables, key=lambda v: v.vr):
        tunable = 1 if v.variability == "tunable" else 0
        ranged = v.type in ("Real", "Integer")
        lo = _c_double(v.lo if ranged else None, "-INFINITY")
        hi = _c_double(v.hi if ranged else None, "INFINITY")
        unit = _c_string(v.unit) if v.unit else "NULL"
        f = field_of(v)
        tag = f.replace("[", "_at").replace("]", "")
        rows.append(f"    {{{v.vr}u, {_c_string(v.name)}, {_QF_TYPE[v.type]}, {_QF_CAUS[v.causality]}, {tunable}, "
                    f"offsetof(ModelData, {f}), {lo}, {hi}, {unit}}},")
        checks.append(f"typedef char qf_size_check_{tag}[sizeof(((ModelData *)0)->{f}) == {size[v.type]} "
                      f"? 1 : -1];")
        m = _FIELD_RE.fullmatch(f)
        if m and m.group(2) is not None:  # the index is inside the array
            arr = f"((ModelData *)0)->{m.group(1)}"
            checks.append(f"typedef char qf_index_check_{tag}[sizeof({arr}) / sizeof({arr}[0]) > {m.group(2)} "
                          f"? 1 : -1];")
    me = ""
    if model_exchange:
        states = me_states(variables)
        indicators = me_indicators(variables)

        def names(xs):
            return ", ".join(_c_string(x.name) for x in xs) if xs else "NULL"

        me = f"""
/* Model Exchange (qf_layer.h): the declared continuous states, in the order of the state vector
 * (the order of their derivatives' declarations), and the event indicators */
extern const size_t QF_ME_NX_DECLARED, QF_ME_NZ_DECLARED;
extern const char *const QF_ME_STATE_NAMES[], *const QF_ME_DERIVATIVE_NAMES[], *const QF_ME_INDICATOR_NAMES[];
const size_t QF_ME_NX_DECLARED = {len(states)};
const size_t QF_ME_NZ_DECLARED = {len(indicators)};
const char *const QF_ME_STATE_NAMES[] = {{{names([s for s, _ in states])}}};
const char *const QF_ME_DERIVATIVE_NAMES[] = {{{names([d for _, d in states])}}};
const char *const QF_ME_INDICATOR_NAMES[] = {{{names(indicators) if indicators else '""'}}};
"""
    return f"""/* {model_identifier}_vars.c - GENERATED by fmu_support/native_build.py; do not edit.
 * The variable table of qfmu.h for {model_identifier}: one row per FMU variable, sorted by
 * value reference, each pointing at the ModelData field of the same name. */
#include <math.h>
#include <stddef.h>

#include "qfmu.h"
#include "{header}"

/* compile-time check: each field has the size of its FMI type (double, int, char[QF_STRING_MAX]) */
{chr(10).join(checks)}

const qf_var QF_VARS[] = {{
{chr(10).join(rows)}
}};
const size_t QF_NVARS = sizeof QF_VARS / sizeof QF_VARS[0];
const char QF_MODEL_IDENTIFIER[] = {_c_string(model_identifier)};
const char QF_TOKEN[] = {_c_string(token)};
/* FMI 3.0: value reference of the independent variable "time" (not in ModelData) */
const unsigned int QF_TIME_VR = {time_vr(variables)}u;
{me}"""


def generate_config_h(model_identifier: str, model_exchange: bool) -> str:
    """The text of ``sources/qf_config.h`` (build switches read by the layers)."""
    return f"""/* qf_config.h - GENERATED by fmu_support/native_build.py for {model_identifier}; do not edit.
 * Build switches of the native FMI layers (native/layer, native/fmi2, native/fmi3). */
#ifndef QF_CONFIG_H
#define QF_CONFIG_H

/* 1: the model provides the Model Exchange symbols of qfmu.h and the FMU declares
 * <ModelExchange> next to <CoSimulation> (same modelIdentifier, one binary) */
#define QF_MODEL_EXCHANGE {1 if model_exchange else 0}

#endif
"""


def time_vr(variables: Sequence[NativeVar]) -> int:
    """Value reference of FMI 3.0's independent variable ``time``: one above the largest."""
    return max((v.vr for v in variables), default=-1) + 1


# ---------------------------------------------------------------------- modelDescription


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
    if x is None:
        return None
    return f"{float(x):.16g}" if type_ == "Real" else str(int(x))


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


def _token(model_identifier: str, variables: Sequence[NativeVar], sources: Sequence[Path],
           generated: Mapping[str, str] = None) -> str:
    """Deterministic GUID from the interface, the C sources and the generated headers
    (``{name: text}``, e.g. ``qf_config.h``); both FMI versions share it."""
    h = hashlib.sha256(model_identifier.encode())
    for v in variables:
        h.update(repr(v).encode())
    for s in sources:
        h.update(s.name.encode())
        h.update(Path(s).read_bytes())
    for name, text in sorted((generated or {}).items()):
        h.update(name.encode())
        h.update(text.encode())
    d = h.hexdigest()
    return "{" + f"{d[:8]}-{d[8:12]}-5{d[13:16]}-a{d[17:20]}-{d[20:32]}" + "}"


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


def _model_description_2(model_identifier: str, variables: Sequence[NativeVar], token: str, description: str,
                         step_size: Optional[float], source_names: Sequence[str],
                         unit_definitions, model_exchange: bool = False) -> bytes:
    pairs = me_states(variables) if model_exchange else []
    states = [s for s, _ in pairs]
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": model_identifier, "guid": token,
        **({"description": description} if description else {}),
        "generationTool": GENERATION_TOOL, "variableNamingConvention": "structured",
        "numberOfEventIndicators": str(len(me_indicators(variables)) if model_exchange else 0)})
    if model_exchange:
        me = ET.SubElement(root, "ModelExchange", {
            "modelIdentifier": model_identifier, "needsExecutionTool": "false",
            "completedIntegratorStepNotNeeded": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
            "canNotUseMemoryManagementFunctions": "true", "canGetAndSetFMUstate": "true",
            "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"})
        sf = ET.SubElement(me, "SourceFiles")
        for n in source_names:
            if n.endswith(".c"):
                ET.SubElement(sf, "File", {"name": n})
    cs = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": model_identifier, "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "true",
        "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "false"})
    sf = ET.SubElement(cs, "SourceFiles")
    for n in source_names:
        if n.endswith(".c"):
            ET.SubElement(sf, "File", {"name": n})
    ud = _unit_definitions([v.unit for v in variables if v.unit], unit_definitions, 2)
    if ud is not None:
        root.append(ud)
    _add_log_categories_and_default_experiment(root, step_size)
    mv = ET.SubElement(root, "ModelVariables")
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    for v in variables:
        attrib = {"name": v.name, "valueReference": str(v.vr)}
        if v.description:
            attrib["description"] = v.description
        attrib["causality"] = v.causality
        attrib["variability"] = v.variability
        if v.initial:
            attrib["initial"] = v.initial
        sv = ET.SubElement(mv, "ScalarVariable", attrib)
        ta = {}
        start = _fmt_start(v)
        if start is not None:
            ta["start"] = start
        if v.unit:
            ta["unit"] = v.unit
        if v.type in ("Real", "Integer"):
            for key, x in (("min", v.lo), ("max", v.hi)):
                s = _fmt_bound(x, v.type)
                if s is not None:
                    ta[key] = s
        if model_exchange and v.derivative_of is not None:
            ta["derivative"] = str(index[v.derivative_of])
        ET.SubElement(sv, v.type, ta)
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
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _model_description_3(model_identifier: str, variables: Sequence[NativeVar], token: str, description: str,
                         step_size: Optional[float], unit_definitions, model_exchange: bool = False) -> bytes:
    pairs = me_states(variables) if model_exchange else []
    states = [s for s, _ in pairs]
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": model_identifier, "instantiationToken": token,
        **({"description": description} if description else {}),
        "generationTool": GENERATION_TOOL, "variableNamingConvention": "structured"})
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
    ud = _unit_definitions([v.unit for v in variables if v.unit] + ["s"], unit_definitions, 3)
    if ud is not None:
        root.append(ud)
    _add_log_categories_and_default_experiment(root, step_size)
    mv = ET.SubElement(root, "ModelVariables")
    ET.SubElement(mv, "Float64", {"name": "time", "valueReference": str(time_vr(variables)),
                                  "description": "simulation time", "causality": "independent",
                                  "variability": "continuous", "unit": "s"})
    vr_of = {v.name: v.vr for v in variables}
    for v in variables:
        attrib = {"name": v.name, "valueReference": str(v.vr)}
        if v.description:
            attrib["description"] = v.description
        attrib["causality"] = v.causality
        attrib["variability"] = v.variability
        if v.initial:
            attrib["initial"] = v.initial
        if v.type != "String":
            start = _fmt_start(v)
            if start is not None:
                attrib["start"] = start
        if v.unit:
            attrib["unit"] = v.unit
        if v.type in ("Real", "Integer"):
            for key, x in (("min", v.lo), ("max", v.hi)):
                s = _fmt_bound(x, v.type)
                if s is not None:
                    attrib[key] = s
        if model_exchange and v.derivative_of is not None:
            attrib["derivative"] = str(vr_of[v.derivative_of])
        el = ET.SubElement(mv, _FMI3_TYPE[v.type], attrib)
        if v.type == "String" and v.start is not None:
            ET.SubElement(el, "Start", {"value": str(v.start)})
    ms = ET.SubElement(root, "ModelStructure")
    outputs = [v for v in variables if v.causality == "output"]
    for v in outputs:
        attrib = {"valueReference": str(v.vr)}
        if v.depends_on is not None:
            attrib["dependencies"] = (_me_dependencies(v, vr_of, states) if model_exchange
                                      else " ".join(str(vr_of[d]) for d in v.depends_on))
        ET.SubElement(ms, "Output", attrib)
    for _, d in pairs:  # schema order: Output*, ContinuousStateDerivative*, ClockedState*, InitialUnknown*,
        ET.SubElement(ms, "ContinuousStateDerivative", {"valueReference": str(d.vr)})  # EventIndicator*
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
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _build_description(model_identifier: str, c_names: Sequence[str]) -> bytes:
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    bc = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": model_identifier})
    sfs = ET.SubElement(bc, "SourceFileSet", {"language": "C99"})
    for n in c_names:
        ET.SubElement(sfs, "SourceFile", {"name": n})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


# ---------------------------------------------------------------------- compiling


def find_c_compiler() -> Optional[str]:
    """The C compiler to use ($CC, gcc, cc, clang) or None when the machine has none."""
    for cand in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


def fmi_headers_dir() -> Path:
    """fmpy's folder of FMI 2.0/3.0 headers (``fmpy/c-code``)."""
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise NativeBuildError(f"fmpy's FMI headers not found in {d}")
    return d


def model_sources(name: str) -> list[Path]:
    """``native/models/<name>.c`` as the c_sources list (empty when the model has no C file)."""
    p = NATIVE_DIR / "models" / f"{name}.c"
    return [p] if p.is_file() else []


def _common_sources() -> list[Path]:
    return sorted((NATIVE_DIR / "common").glob("*.c"))


def _headers(dirs: Iterable[Path]) -> list[Path]:
    out = []
    for d in dirs:
        out.extend(sorted(Path(d).glob("*.h")))
    return out


def compile_native_library(sources: Sequence[Path], out: Path, include_dirs: Sequence[Path], *,
                           cc: Optional[str] = None, extra_flags: Sequence[str] = (),
                           flags: Optional[Sequence[str]] = None) -> Path:
    """Compile ``sources`` into the shared library ``out`` with the project's flags (and -lm).

    ``flags`` default: the Linux flags (``CFLAGS``); a cross build passes its target's
    (``fmu_support.cross``). Also usable by tests to build a model without any FMI layer
    (give the model, its test accessor and ``native/common/*.c``; include
    ``native/include`` and ``native/common``).
    """
    cc = cc or find_c_compiler()
    if not cc:
        raise NativeBuildError("no C compiler (gcc, cc, clang or $CC) found")
    cmd = [cc, *(CFLAGS if flags is None else flags), *extra_flags, *[f"-I{d}" for d in include_dirs], "-o",
           str(out), *[str(s) for s in sources], "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    if res.returncode != 0:
        raise NativeBuildError(f"compiling {out.name} failed:\n$ {' '.join(cmd)}\n{res.stderr}")
    if "warning:" in res.stderr:
        warnings.warn(f"compiling {out.name}: the compiler warned:\n{res.stderr}", NativeBuildWarning, stacklevel=2)
    return out


def _compile_cached(sources: Sequence[Path], out: Path, src_dir: Path, target: "cross.Target" = cross.HOST) -> None:
    """`compile_native_library` of the flat ``sources/`` folder for ``target``, cached by content.

    The key is the compiler, the flags and every file of ``src_dir`` (names and bytes),
    so an unchanged model is not recompiled (``$FMU_SUPPORT_CACHE`` or
    ``~/.cache/fmu_support/native``; ``QF_NO_BUILD_CACHE=1`` turns the cache off).
    """
    cc = find_c_compiler() if target is cross.HOST else target.compiler()
    if not cc:
        raise NativeBuildError(f"no C compiler for {target.key} found (Debian package {target.package})")
    flags = CFLAGS if target is cross.HOST else list(target.flags)
    from fmu_support.build import _cache_dir

    h = hashlib.sha256("\0".join([cc, *flags, *map(str, [s.name for s in sources])]).encode())
    for f in sorted(src_dir.iterdir()):
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    cached = _cache_dir() / "native" / f"{out.stem}_{h.hexdigest()[:24]}{target.suffix}"
    if os.environ.get("QF_NO_BUILD_CACHE") != "1" and cached.is_file():
        shutil.copyfile(cached, out)
        return
    compile_native_library(sources, out, [src_dir], cc=cc, flags=flags)
    try:
        cached.parent.mkdir(parents=True, exist_ok=True)
        tmp = cached.with_suffix(f".{os.getpid()}.tmp")
        shutil.copyfile(out, tmp)
        os.replace(tmp, cached)  # atomic: concurrent builds never see a half-written file
    except OSError:
        pass  # a read-only cache only costs time


def _check_no_python_symbols(so: Path) -> None:
    nm = shutil.which("nm")
    if not nm:
        return
    res = subprocess.run([nm, "-D", "--undefined-only", str(so)], capture_output=True, text=True, timeout=60)
    bad = [ln.split()[-1] for ln in res.stdout.splitlines() if ln.split() and ln.split()[-1].startswith("Py")]
    if bad:
        raise NativeBuildError(f"{so.name} needs Python symbols ({', '.join(bad[:5])}): a native FMU must not "
                               "link libpython")


def _check_exports(so: Path, prefix: str) -> None:
    nm = shutil.which("nm")
    if not nm:
        return
    res = subprocess.run([nm, "-D", "--defined-only", str(so)], capture_output=True, text=True, timeout=60)
    other = [ln.split()[-1] for ln in res.stdout.splitlines()
             if len(ln.split()) >= 3 and ln.split()[1] in "TDBRV" and not ln.split()[-1].startswith(prefix)
             and not ln.split()[-1].startswith("_")]
    if other:
        raise NativeBuildError(f"{so.name} exports symbols other than {prefix}*: {', '.join(other[:8])}")


# ---------------------------------------------------------------------- the build


def build_native_fmu(model_identifier: str, variables: list[NativeVar], c_sources: list[Path], dest_dir: Path, *,
                     fmi_version: int = 2, resources: dict[str, bytes] | None = None,
                     step_size: float | None = None, description: str = "", include_dirs: list[Path] = (),
                     unit_definitions=None, model_exchange: bool = False) -> Path:
    """Build ``dest_dir/<model_identifier>.fmu`` (FMI 2.0 or 3.0 Co-Simulation, and with
    ``model_exchange`` also Model Exchange in the same FMU) from C sources.

    Parameters
    ----------
    variables
        The FMU's variables in modelDescription order (usually
        `variables_from_model_description` of the pythonfmu twin).
    c_sources
        The model's C files; the first one's stem names the header with ``ModelData``.
    resources
        ``{"relative/name": bytes}`` put under ``resources/`` (the model reads them from
        ``env->resource_dir`` in ``qf_initialize``).
    step_size
        ``DefaultExperiment stepSize`` (the model's natural communication step).
    include_dirs
        Extra include folders (their ``*.h`` also go to ``sources/``).
    unit_definitions
        ``{unit: {base unit exponents, "factor": f}}``; default the shell's
        ``UNIT_DEFINITIONS`` (the same UnitDefinitions as the pythonfmu flavour).
    model_exchange
        Also declare ``<ModelExchange>`` (same modelIdentifier as ``<CoSimulation>``, one
        binary): the model provides the Model Exchange symbols of ``qfmu.h``; the continuous
        states are the variables named by ``derivative_of`` (state vector in the order of the
        derivatives' declarations), the event indicators those with ``event_indicator``
        (in declaration order). ``sources/qf_config.h`` gets ``QF_MODEL_EXCHANGE 1``.

    Raises
    ------
    NativeBuildError
        Bad declarations, compiler errors or warnings, Python symbols in the binary,
        or any problem reported by ``fmpy.validation.validate_fmu`` (all listed).
    """
    from fmpy.validation import validate_fmu

    if fmi_version not in (2, 3):
        raise NativeBuildError(f"{model_identifier}: fmi_version must be 2 or 3, not {fmi_version!r}")
    variables = list(variables)
    model_exchange = bool(model_exchange)
    _check_variables(model_identifier, variables, model_exchange)
    c_sources = [Path(s).resolve() for s in c_sources]
    if not c_sources:
        raise NativeBuildError(f"{model_identifier}: no C sources given")
    for s in c_sources:
        if not s.is_file():
            raise NativeBuildError(f"{model_identifier}: C source {s} not found")
    header = c_sources[0].with_suffix(".h")
    if not header.is_file():
        raise NativeBuildError(f"{model_identifier}: {header} (the ModelData header named after "
                               f"{c_sources[0].name}) not found")
    layer_dir = NATIVE_DIR / ("fmi2" if fmi_version == 2 else "fmi3")
    layer = layer_dir / f"fmi{fmi_version}_layer.c"
    fmi_dir = fmi_headers_dir()
    fmi_headers = sorted(fmi_dir.glob(f"fmi{fmi_version}*.h"))
    inc = [NATIVE_DIR / "include", NATIVE_DIR / "common", NATIVE_DIR / "layer",
           *sorted({s.parent for s in c_sources}), *[Path(d).resolve() for d in include_dirs], fmi_dir]
    common = _common_sources()
    all_c = [*c_sources, *common, NATIVE_DIR / "layer" / "qf_layer.c", layer]
    # the token does not depend on the FMI version: both flavours of one build share it
    # (and a serialized state), a change of the model, the common code or the layer core changes it
    config_h = generate_config_h(model_identifier, model_exchange)
    token = _token(model_identifier, variables, [*all_c[:-1], *_headers(inc[:-1])], {"qf_config.h": config_h})
    vars_name = f"{model_identifier}_vars.c"
    vars_c = generate_vars_c(model_identifier, variables, header.name, token, model_exchange)

    dest_dir = Path(dest_dir).resolve()
    dest_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"native_{model_identifier}_") as tmp:
        tmp = Path(tmp)
        src = tmp / "sources"
        src.mkdir()
        # sources/: flat (build_platform_binary gives cmake sources/ as the include path)
        files: dict[str, Path] = {}
        for f in [*all_c, *_headers(inc[:-1]), *fmi_headers]:
            if f.name in files and files[f.name].read_bytes() != f.read_bytes():
                raise NativeBuildError(f"{model_identifier}: two different source files are both named "
                                       f"{f.name} ({files[f.name]} and {f}); sources/ is flat")
            files[f.name] = f
        for name, f in files.items():
            shutil.copyfile(f, src / name)
        for gen in (vars_name, "qf_config.h"):
            if gen in files:
                raise NativeBuildError(f"{model_identifier}: a source file is named {gen}, a generated file")
        (src / vars_name).write_text(vars_c)
        (src / "qf_config.h").write_text(config_h)
        c_names = [*[f.name for f in c_sources], vars_name, *[f.name for f in common], "qf_layer.c", layer.name]
        (src / "buildDescription.xml").write_bytes(_build_description(model_identifier, c_names))

        binaries = []  # (platform folder, file): x86-64 Linux, and what cross compilers this machine has
        for target in cross.targets(fmi_version):
            plat = target.folder(fmi_version)
            bindir = tmp / "binaries" / plat
            bindir.mkdir(parents=True)
            lib = bindir / f"{model_identifier}{target.suffix}"
            _compile_cached([src / n for n in c_names], lib, src, target)
            if target.suffix == ".so":
                _check_no_python_symbols(lib)
                _check_exports(lib, f"fmi{fmi_version}")
            else:
                foreign = cross.check_windows_imports(lib)
                if foreign:
                    raise NativeBuildError(f"{model_identifier} ({plat}): {lib.name} imports {', '.join(foreign)}, "
                                           "which a bare Windows lacks (only Windows system DLLs are allowed)")
            binaries.append((plat, lib))

        if fmi_version == 2:
            md = _model_description_2(model_identifier, variables, token, description, step_size, c_names,
                                      unit_definitions, model_exchange)
        else:
            md = _model_description_3(model_identifier, variables, token, description, step_size,
                                      unit_definitions, model_exchange)
        fmu_tmp = tmp / f"{model_identifier}.fmu"
        with zipfile.ZipFile(fmu_tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", md)
            for plat, lib in binaries:
                z.write(lib, f"binaries/{plat}/{lib.name}")
            for f in sorted(src.iterdir()):
                z.write(f, f"sources/{f.name}")
            for name, data in (resources or {}).items():
                rel = name.replace("\\", "/").lstrip("/")
                if not rel or ".." in rel.split("/"):
                    raise NativeBuildError(f"{model_identifier}: resource name {name!r} is not a relative path")
                z.writestr("resources/" + rel, data if isinstance(data, bytes) else Path(data).read_bytes())
        problems = validate_fmu(str(fmu_tmp))
        if problems:
            listing = "\n  - ".join(problems)
            raise NativeBuildError(f"{model_identifier}.fmu (FMI {fmi_version}.0, native) fails fmpy "
                                   f"validation:\n  - {listing}")
        out = dest_dir / f"{model_identifier}.fmu"
        tmp_out = dest_dir / f".{model_identifier}.fmu.{os.getpid()}"
        shutil.copyfile(fmu_tmp, tmp_out)
        os.replace(tmp_out, out)
    return out
