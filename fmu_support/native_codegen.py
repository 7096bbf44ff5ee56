"""The C a native FMU build generates: the variable table, the build switches, and the
parameter code of models whose parameters are declared in Python.

* `NativeVar` (one FMU variable as the modelDescription declares it) and the checks of a
  variable list (`check_variables`: C identifiers, unique names / value references / fields,
  the Model Exchange declarations);
* `generate_vars_c`: ``<Model>_vars.c``, the ``QF_VARS`` table of ``native/include/qfmu.h``
  (``offsetof(ModelData, <field>)`` per variable, sorted by value reference), ``QF_NVARS``,
  ``QF_MODEL_IDENTIFIER``, ``QF_TOKEN``, ``QF_TIME_VR``, compile-time size checks and, with
  Model Exchange, the declared state and indicator names;
* `generate_config_h`: ``qf_config.h`` (``QF_MODEL_EXCHANGE``);
* `generate_params_h` / `model_generated_sources`: ``<Model>_params.h``, the parameter struct,
  defaults, JSON reading and checks of a model whose parameters are a Python dataclass with
  declared rules (`plant_model.params.TestbedParams` and its ``RULES`` for QuadrotorTestbed),
  so the C checks and messages are not written a second time by hand.

Build-time only; nothing here runs inside an FMU.
"""
from __future__ import annotations

import math
import re
import string
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from typing import Mapping, Optional, Sequence

__all__ = [
    "NativeVar",
    "NativeBuildError",
    "NativeBuildWarning",
    "field_of",
    "me_states",
    "me_indicators",
    "time_vr",
    "check_variables",
    "generate_vars_c",
    "generate_config_h",
    "ParamsDeclaration",
    "generate_params_h",
    "model_generated_sources",
    "write_model_generated_sources",
]

TYPES = ("Real", "Integer", "Boolean", "String")
_CAUSALITIES = ("parameter", "input", "output", "local")
_VARIABILITIES = ("fixed", "tunable", "discrete", "continuous", "constant")
_QF_TYPE = {"Real": "QF_REAL", "Integer": "QF_INTEGER", "Boolean": "QF_BOOLEAN", "String": "QF_STRING"}
_QF_CAUS = {"parameter": "QF_PARAMETER", "input": "QF_INPUT", "output": "QF_OUTPUT", "local": "QF_LOCAL"}
_C_SIZE = {"Real": "sizeof(double)", "Integer": "sizeof(int)", "Boolean": "sizeof(int)", "String": "QF_STRING_MAX"}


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


C_IDENT = r"[A-Za-z_][A-Za-z0-9_]*"
FIELD_RE = re.compile(rf"({C_IDENT})(?:\[([0-9]+)\])?")
# FMI structured names (FMI 2.0 section 2.2.9, FMI 3.0 section 2.4.7.5.1) without quoted names
_SNAME = rf"{C_IDENT}(?:\[[0-9]+(?:,[0-9]+)*\])?"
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


def time_vr(variables: Sequence[NativeVar]) -> int:
    """Value reference of FMI 3.0's independent variable ``time``: one above the largest."""
    return max((v.vr for v in variables), default=-1) + 1


# ---------------------------------------------------------------------- checking a declaration


def check_variables(model_identifier: str, variables: Sequence[NativeVar], model_exchange: bool = False) -> None:
    """Refuse (`NativeBuildError`, naming the model and the variable) a variable list the
    generated C or the modelDescription could not represent."""
    if not re.fullmatch(C_IDENT, model_identifier):
        raise NativeBuildError(f"model identifier {model_identifier!r} is not a C identifier")
    _check_each_variable(model_identifier, variables)
    _check_model_exchange(model_identifier, variables, model_exchange)


def _check_names(where: str, v: NativeVar) -> None:
    """The FMI name and the ModelData field of one variable."""
    if v.field is None:
        if not re.fullmatch(C_IDENT, v.name or ""):
            raise NativeBuildError(f"{where}: the name must be a C identifier (it names a ModelData field); "
                                   "give NativeVar.field for any other FMI name")
    else:
        if not FIELD_RE.fullmatch(v.field):
            raise NativeBuildError(f"{where}: field {v.field!r} is not a ModelData lvalue of the form "
                                   "'ident' or 'ident[int]'")
        if not _STRUCTURED_RE.fullmatch(v.name or ""):
            raise NativeBuildError(f"{where}: the name is not an FMI structured name (e.g. 'x', 'a.b[2]', "
                                   "'der(x)')")


def _check_attributes(where: str, v: NativeVar, names: dict[str, NativeVar]) -> None:
    """Type, causality, variability, unit and declared dependencies of one variable."""
    if v.type not in TYPES:
        raise NativeBuildError(f"{where}: type {v.type!r} is not one of {TYPES}")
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


def _check_each_variable(model_identifier: str, variables: Sequence[NativeVar]) -> None:
    seen_names, seen_vrs, seen_fields = set(), set(), {}
    names = {v.name: v for v in variables}
    for v in variables:
        where = f"{model_identifier}: variable {v.name!r}"
        _check_names(where, v)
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
        _check_attributes(where, v, names)


def _check_derivative(where: str, v: NativeVar, names: dict[str, NativeVar], derivative_of: dict[str, str]) -> None:
    """``v.derivative_of`` names a first-order continuous state that has no other derivative."""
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


def _check_model_exchange(model_identifier: str, variables: Sequence[NativeVar], model_exchange: bool) -> None:
    derivative_of: dict[str, str] = {}
    names = {v.name: v for v in variables}
    for v in variables:
        where = f"{model_identifier}: variable {v.name!r}"
        if v.derivative_of is not None:
            _check_derivative(where, v, names, derivative_of)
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


# ---------------------------------------------------------------------- C text


def c_string(s: str) -> str:
    """``s`` as a C string literal (UTF-8 bytes; octal escapes outside printable ASCII, and for
    ``?`` so that no trigraph can form)."""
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


def c_double(x: Optional[float], default: str) -> str:
    """``x`` as a C double literal that reads back as the same double (``repr``), or ``default``
    for None."""
    if x is None:
        return default
    x = float(x)
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return repr(x) if "e" in repr(x) or "." in repr(x) else repr(x) + ".0"


# ---------------------------------------------------------------------- <Model>_vars.c and qf_config.h


def _vars_table(variables: Sequence[NativeVar]) -> tuple[list[str], list[str]]:
    """The rows of ``QF_VARS`` (sorted by value reference) and the compile-time checks that each
    field has the size of its FMI type and each array index lies inside its array."""
    rows, checks = [], []
    for v in sorted(variables, key=lambda v: v.vr):
        tunable = 1 if v.variability == "tunable" else 0
        ranged = v.type in ("Real", "Integer")
        lo = c_double(v.lo if ranged else None, "-INFINITY")
        hi = c_double(v.hi if ranged else None, "INFINITY")
        unit = c_string(v.unit) if v.unit else "NULL"
        f = field_of(v)
        tag = f.replace("[", "_at").replace("]", "")
        rows.append(f"    {{{v.vr}u, {c_string(v.name)}, {_QF_TYPE[v.type]}, {_QF_CAUS[v.causality]}, {tunable}, "
                    f"offsetof(ModelData, {f}), {lo}, {hi}, {unit}}},")
        checks.append(f"typedef char qf_size_check_{tag}[sizeof(((ModelData *)0)->{f}) == {_C_SIZE[v.type]} "
                      f"? 1 : -1];")
        m = FIELD_RE.fullmatch(f)
        if m and m.group(2) is not None:  # the index is inside the array
            arr = f"((ModelData *)0)->{m.group(1)}"
            checks.append(f"typedef char qf_index_check_{tag}[sizeof({arr}) / sizeof({arr}[0]) > {m.group(2)} "
                          f"? 1 : -1];")
    return rows, checks


def _me_tables(variables: Sequence[NativeVar]) -> str:
    """The Model Exchange tables of ``native/layer/qf_layer.h``: numbers and names of the declared
    states (in state-vector order), their derivatives and the event indicators."""
    states = me_states(variables)
    indicators = me_indicators(variables)

    def names(xs):
        return ", ".join(c_string(x.name) for x in xs) if xs else "NULL"

    return f"""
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


def generate_vars_c(model_identifier: str, variables: Sequence[NativeVar], header: str, token: str,
                    model_exchange: bool = False) -> str:
    """The text of ``<Model>_vars.c`` (the QF_VARS table of ``qfmu.h``).

    With ``model_exchange`` it also defines the Model Exchange tables of the layer
    (``native/layer/qf_layer.h``): the number of declared states and indicators (checked
    against the model's ``QF_NX`` / ``QF_NZ`` at instantiation) and their names (messages).
    """
    rows, checks = _vars_table(variables)
    me = _me_tables(variables) if model_exchange else ""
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
const char QF_MODEL_IDENTIFIER[] = {c_string(model_identifier)};
const char QF_TOKEN[] = {c_string(token)};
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


# ---------------------------------------------------------------------- parameter code from a declaration


@dataclass(frozen=True)
class ParamsDeclaration:
    """A model's parameters as Python declares them, for `generate_params_h`.

    Attributes
    ----------
    cls
        The frozen dataclass (its fields, in order, with their defaults and type annotations,
        which must be keys of ``json_types``).
    rules
        Its checks (``plant_model.params.Rule``: ``kind``, ``fields``, ``when``, ``note``,
        ``choices``), in message order.
    messages
        The message template of each rule kind (``plant_model.params.RULE_MESSAGES``).
    json_types
        The message template of each field type when a JSON value is not of it
        (``plant_model.params.JSON_TYPES``).
    prefix
        The C prefix (``tb``: ``tb_params``, ``TB_FIELDS``, ...).
    header
        The generated file's name (``QuadrotorTestbed_params.h``).
    source
        Where the declaration lives (named in the generated file).
    """

    cls: type
    rules: Sequence
    messages: Mapping[str, str]
    json_types: Mapping[str, str]
    prefix: str
    header: str
    source: str


# JSON type of a field type: the enum of the generated table and the C type of the struct member
_PARAM_TYPES = {"float": ("NUMBER", "double", ""), "bool": ("BOOL", "int", ""), "str": ("CHOICE", "int", ""),
                "tuple[float, float]": ("PAIR", "double", "[2]")}


def _printf(template: str, values: Mapping[str, object], where: str) -> tuple[str, list[tuple[str, str]]]:
    """A message template (``str.format`` syntax) as a C printf format: a ``str`` value is known
    now and goes into the format, a ``(how, C expression)`` value is printed at run time
    (``%s``); the run-time values in format order."""
    fmt, args = [], []
    for literal, name, spec, conv in string.Formatter().parse(template):
        fmt.append(literal.replace("%", "%%"))
        if name is None:
            continue
        if spec or conv or name not in values:
            raise NativeBuildError(f"{where}: message placeholder {{{name}}} of {template!r} is not known")
        v = values[name]
        if isinstance(v, str):
            fmt.append(v.replace("%", "%%"))
        else:
            fmt.append("%s")
            args.append(v)
    return "".join(fmt), args


class _ParamsCode:
    """The C of one `ParamsDeclaration` (see `generate_params_h` for what it holds)."""

    def __init__(self, decl: ParamsDeclaration) -> None:
        self.decl = decl
        self.P = decl.prefix.upper()
        self.where = f"{decl.source} ({decl.cls.__name__})"
        self.fields = list(fields(decl.cls))
        self.type = {}
        for f in self.fields:
            if f.type not in _PARAM_TYPES or f.type not in decl.json_types:
                raise NativeBuildError(f"{self.where}: field {f.name!r} has type {f.type!r}; the generated C "
                                       f"knows {sorted(_PARAM_TYPES)}")
            if f.default is MISSING:
                raise NativeBuildError(f"{self.where}: field {f.name!r} has no default")
            self.type[f.name] = f.type
        self.choices = self._choices()

    def _choices(self) -> dict[str, tuple[str, ...]]:
        """The allowed values of each ``str`` field: the ``choices`` of its one ``choice`` rule."""
        out: dict[str, tuple[str, ...]] = {}
        for r in self.decl.rules:
            for name in r.fields:
                if name not in self.type:
                    raise NativeBuildError(f"{self.where}: rule {r.kind!r} names {name!r}, no field")
            if r.kind == "choice":
                for name in r.fields:
                    if self.type[name] != "str" or name in out or not r.choices:
                        raise NativeBuildError(f"{self.where}: choice rule on {name!r}: needs one rule with "
                                               "choices per str field")
                    out[name] = tuple(r.choices)
        for f in self.fields:
            if f.type == "str" and (f.name not in out or f.default not in out[f.name]):
                raise NativeBuildError(f"{self.where}: str field {f.name!r} needs a choice rule whose "
                                       "choices hold its default (the C keeps the index of the value)")
        return out

    def const(self, name: str, value: str) -> str:
        """The C constant of a choice value: ``TB_THRUST_LAW_QUADRATIC``."""
        return f"{self.P}_{name}_{re.sub(r'[^A-Za-z0-9]', '_', value)}".upper()

    # -------------------------------------------------------------- the declarations part
    def struct(self) -> str:
        """The members of ``<p>_params``: the fields in order (runs of doubles on shared lines)."""
        lines, run = [], []

        def flush():
            if run:
                lines.append(f"    double {', '.join(run)};")
                run.clear()

        for f in self.fields:
            kind, ctype, dims = _PARAM_TYPES[f.type]
            if ctype == "double":
                run.append(f.name + dims)
                if len(", ".join(run)) > 80:
                    flush()
                continue
            flush()
            if kind == "CHOICE":
                values = ", ".join(f"{i} {c!r}" for i, c in enumerate(self.choices[f.name]))
                lines.append(f"    int {f.name};  /* index of the value: {values}; -1 any other */")
            else:
                lines.append(f"    int {f.name};  /* 1 true, 0 false */")
        flush()
        return "\n".join(lines)

    def constants(self) -> str:
        return "\n".join(f"#define {self.const(name, c)} {i}" for name, cs in self.choices.items()
                         for i, c in enumerate(cs))

    def texts(self) -> str:
        members = "\n".join(f"    char {name}[QF_STRING_MAX];" for name in self.choices) or "    char unused;"
        return f"typedef struct {{\n{members}\n}} {self.decl.prefix}_texts;"

    # -------------------------------------------------------------- the implementation part
    def defaults_texts(self) -> str:
        return "\n".join(f"    snprintf(t->{f.name}, sizeof t->{f.name}, \"%s\", {c_string(f.default)});"
                         for f in self.fields if f.name in self.choices)

    def defaults_params(self) -> str:
        out = []
        for f in self.fields:
            kind = _PARAM_TYPES[f.type][0]
            if kind == "NUMBER":
                out.append(f"    p->{f.name} = {self._double(f.name, f.default)};")
            elif kind == "BOOL":
                out.append(f"    p->{f.name} = {1 if f.default else 0};")
            elif kind == "CHOICE":
                out.append(f"    p->{f.name} = {self.const(f.name, f.default)};")
            else:
                lo, hi = f.default
                out.append(f"    p->{f.name}[0] = {self._double(f.name, lo)}; "
                           f"p->{f.name}[1] = {self._double(f.name, hi)};")
        return "\n".join(out)

    def _double(self, name: str, x: float) -> str:
        if not isinstance(x, (int, float)) or math.isnan(x):
            raise NativeBuildError(f"{self.where}: default of {name!r} is {x!r}, not a number")
        return c_double(x, "")

    def table(self) -> str:
        rows = []
        for f in self.fields:
            kind = _PARAM_TYPES[f.type][0]
            msg, _ = _printf(self.decl.json_types[f.type], {"name": f.name, "kind": ("str", "kind")}, self.where)
            choices = f"{self.P}_{f.name.upper()}_CHOICES" if kind == "CHOICE" else "NULL"
            text = f"offsetof({self.decl.prefix}_texts, {f.name})" if kind == "CHOICE" else "0"
            rows.append(f"    {{{c_string(f.name)}, {self.P}_{kind}, offsetof({self.decl.prefix}_params, {f.name}), "
                        f"{c_string(msg)}, {choices}, {text}}},")
        lists = [f"static const char *const {self.P}_{name.upper()}_CHOICES[] = "
                 f"{{{', '.join(c_string(c) for c in cs)}, NULL}};" for name, cs in self.choices.items()]
        return "\n".join([*lists, f"static const {self.decl.prefix}_field {self.P}_FIELDS[] = {{", *rows, "};"])

    # -------------------------------------------------------------- the checks (RULES)
    def check(self) -> str:
        """The body of ``tb_params_check``: one block per rule, in the rules' order."""
        out = []
        for r in self.decl.rules:
            emit = getattr(self, f"_rule_{r.kind}", None)
            if emit is None or r.kind not in self.decl.messages:
                raise NativeBuildError(f"{self.where}: rule kind {r.kind!r} has no C twin in native_codegen "
                                       "or no message template")
            lines = emit(r)
            when = ""
            if r.when is not None:
                field, value = r.when
                if value not in self.choices.get(field, ()):
                    raise NativeBuildError(f"{self.where}: rule {r.kind!r} applies when {field} = {value!r}, "
                                           "not a choice field and one of its values")
                lines = [f"    if (p->{field} == {self.const(field, value)}) {{", *("    " + x for x in lines), "    }"]
                when = f" (while {field} = {value!r})"
            shown = "every number field" if r.kind == "finite" else ", ".join(r.fields)
            out += [f"    /* {r.kind}: {shown}{when} */", *lines]
        return "\n".join(out)

    def _problem(self, r, values: Mapping[str, object], cond: str, indent: str = "    ") -> list[str]:
        """``if (cond)`` the rule's message, with ``r.constants()`` and ``values`` filled in."""
        fmt, args = _printf(self.decl.messages[r.kind], {**r.constants(), **values}, self.where)
        pre = self.decl.prefix
        if all(how == "repr" for how, _ in args) and len(args) <= 3:
            call = f"{pre}_problem(out, len, {c_string(fmt)}, {len(args)}{''.join(', ' + e for _, e in args)});"
        elif len(args) == 1 and args[0][0] == "ascii":
            call = f"{pre}_problem_text(out, len, {c_string(fmt)}, {args[0][1]});"
        else:
            raise NativeBuildError(f"{self.where}: rule {r.kind!r}: a message prints up to 3 numbers or one text")
        return [f"{indent}if ({cond})", f"{indent}    {call}"]

    def _typed(self, r, *types: str) -> list[str]:
        for name in r.fields:
            if self.type[name] not in types:
                raise NativeBuildError(f"{self.where}: rule {r.kind!r} on {name!r} ({self.type[name]}): "
                                       f"needs {' or '.join(types)}")
        return list(r.fields)

    @staticmethod
    def _several(r) -> dict[str, object]:
        out: dict[str, object] = {}
        for i, name in enumerate(r.fields):
            out[f"name{i}"], out[f"value{i}"] = name, ("repr", f"p->{name}")
        return out

    def _each(self, r, names, fails: str, how: str = "repr", struct: str = "p") -> list[str]:
        """The rule's check of each field in ``names``: the condition ``fails`` (``{f}`` stands for
        ``p-><field>``); the message shows ``<struct>-><field>`` as ``how`` (``repr`` of the number
        in ``p``, ``ascii`` of the text in ``t``)."""
        return [x for name in names
                for x in self._problem(r, {"name": name, "value": (how, f"{struct}->{name}")},
                                       fails.format(f=f"p->{name}"))]

    def _rule_finite(self, r) -> list[str]:
        # Python checks the fields that hold a float: in C the double ones
        return self._each(r, [name for name in r.fields if self.type[name] == "float"], "!isfinite({f})")

    def _rule_positive(self, r) -> list[str]:
        return self._each(r, self._typed(r, "float"), "{f} <= 0")

    def _rule_non_negative(self, r) -> list[str]:
        return self._each(r, self._typed(r, "float"), "{f} < 0")

    def _rule_choice(self, r) -> list[str]:
        return self._each(r, self._typed(r, "str"), "{f} < 0", how="ascii", struct="t")

    def _rule_ordered(self, r) -> list[str]:
        return [x for name in self._typed(r, "tuple[float, float]")
                for x in self._problem(r, {"name": name, "low": ("repr", f"p->{name}[0]"),
                                           "high": ("repr", f"p->{name}[1]")}, f"!(p->{name}[0] < p->{name}[1])")]

    def _rule_thrust_slope(self, r) -> list[str]:
        v, w, k = (f"p->{n}" for n in self._typed(r, "float"))
        ok = f"!(den > 0.0 && isfinite({k} / den))"
        return [f"    if ({v} > 0 && {w} >= 0 && {k} > 0 && isfinite({v}) && isfinite({w}) && isfinite({k})) {{",
                f"        double den = thrust_slope_denominator({v}, {w});",
                *self._problem(r, {**self._several(r), "den": ("repr", "den")}, ok, indent="        "),
                "    }"]

    def _rule_positive_definite(self, r) -> list[str]:
        js = [f"p->{n}" for n in self._typed(r, "float")]
        if len(js) != 6:
            raise NativeBuildError(f"{self.where}: rule 'positive_definite' takes (Jr, Jp, Jy, Jxy, Jxz, Jyz)")
        finite = " && ".join(f"isfinite({j})" for j in js)
        return [f"    if ({finite}",
                f"        && {js[0]} > 0 && {js[1]} > 0 && {js[2]} > 0) {{  /* min of the diagonal > 0 */",
                "        double m2, det;",
                f"        inertia_minors({', '.join(js)}, &m2, &det);",
                *self._problem(r, self._several(r), "!(m2 > 0.0 && det > 0.0)", indent="        "),
                "    }"]

    def provided(self) -> str:
        """Prototypes of what the generated code calls and the including model file defines."""
        kinds = {r.kind for r in self.decl.rules}
        pre = self.decl.prefix
        out = [f"static void {pre}_problem(char *out, size_t len, const char *fmt, int n, ...);",
               f"static void {pre}_problem_text(char *out, size_t len, const char *fmt, const char *text);"]
        if "thrust_slope" in kinds:
            out.append("static double thrust_slope_denominator(double v, double w);")
        if "positive_definite" in kinds:
            out.append("static void inertia_minors(double Jr, double Jp, double Jy, double Jxy, double Jxz, "
                       "double Jyz,\n                           double *m2, double *det);")
        return "\n".join(out)


def generate_params_h(decl: ParamsDeclaration) -> str:
    """The text of ``<Model>_params.h``: a model's parameters in C, from their Python declaration.

    Declarations (for every file that includes the model header): ``<p>_params``, the dataclass
    field by field in declaration order (``double`` for float, ``double[2]`` for a pair, ``int``
    for bool and for a choice field, which holds the index of its value, ``-1`` for any other),
    the choice constants, ``<p>_texts`` (the text given for each choice field) and
    ``<p>_params_default``. With ``<P>_PARAMS_IMPLEMENTATION`` defined (in the model's C file,
    once, after its message helpers and named checks): ``<p>_params_default`` (the dataclass
    defaults), ``<P>_FIELDS`` (name, JSON type, offset and type message of each field, what
    ``from_dict`` reads) and ``<p>_params_check`` (the rules, in order, with their messages).
    """
    c = _ParamsCode(decl)
    guard = "QF_" + re.sub(r"[^A-Za-z0-9]", "_", decl.header).upper()
    return f"""/* {decl.header} - GENERATED by fmu_support/native_codegen.py from {decl.source} ({decl.cls.__name__}:
 * its fields and defaults, JSON_TYPES and RULES); do not edit. See generate_params_h there. */
#ifndef {guard}
#define {guard}
{_declarations(c)}
#endif

#if defined({c.P}_PARAMS_IMPLEMENTATION) && !defined({c.P}_PARAMS_IMPLEMENTED)
#define {c.P}_PARAMS_IMPLEMENTED
{_implementation(c)}
#endif
"""


def _declarations(c: _ParamsCode) -> str:
    pre, name = c.decl.prefix, c.decl.cls.__name__
    return f"""#include "qfmu.h"

#define {c.P}_PARAMS_CLASS {c_string(name)}
{c.constants()}

/* {name}, field by field */
typedef struct {{
{c.struct()}
}} {pre}_params;

/* the text given for each choice field (its message quotes it) */
{c.texts()}

/* {name}(): the defaults */
void {pre}_params_default({pre}_params *p);
"""


def _implementation(c: _ParamsCode) -> str:
    pre, P, name = c.decl.prefix, c.P, c.decl.cls.__name__
    kinds = ", ".join(f"{P}_{k}" for k, _, _ in _PARAM_TYPES.values())
    return f"""#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

/* the JSON type a field takes (params.JSON_TYPES) */
enum {{ {kinds} }};
typedef struct {{
    const char *name;
    int type;
    size_t offset;               /* of the field in {pre}_params */
    const char *type_message;    /* printf format (%s: what the JSON value is) if the value is not of the type */
    const char *const *choices;  /* {P}_CHOICE: the values, NULL-terminated */
    size_t text_offset;          /* {P}_CHOICE: of its text in {pre}_texts */
}} {pre}_field;

/* the fields of {name} in declaration order (the order of the messages) */
{c.table()}
#define {P}_NFIELDS (sizeof {P}_FIELDS / sizeof {P}_FIELDS[0])

/* defined by the including model file, as in {c.decl.source} */
{c.provided()}

void {pre}_params_default({pre}_params *p) {{
    memset(p, 0, sizeof *p);
{c.defaults_params()}
}}

static void {pre}_texts_default({pre}_texts *t) {{
    memset(t, 0, sizeof *t);
{c.defaults_texts()}
}}

/* {name}.__post_init__: the problems of p, "; "-separated into out (empty: valid), rule by rule;
 * t: the text given for each choice field */
static void {pre}_params_check(const {pre}_params *p, const {pre}_texts *t, char *out, size_t len) {{
    (void)t;
    out[0] = '\\0';
{c.check()}
}}"""


def _testbed_params() -> dict[str, str]:
    from plant_model import params

    decl = ParamsDeclaration(cls=params.TestbedParams, rules=params.RULES, messages=params.RULE_MESSAGES,
                             json_types=params.JSON_TYPES, prefix="tb", header="QuadrotorTestbed_params.h",
                             source="plant_model/params.py")
    return {decl.header: generate_params_h(decl)}


#: the models whose C includes generated parameter code: C file stem -> its generated files
_MODEL_SOURCES = {"QuadrotorTestbed": _testbed_params}


# ---------------------------------------------------------------------- generated model sources


def model_generated_sources(stem: str) -> dict[str, str]:
    """The generated files ``{name: text}`` that the model ``native/models/<stem>.c`` includes
    (written to ``sources/`` next to ``qf_config.h``; empty for most models)."""
    make = _MODEL_SOURCES.get(stem)
    return make() if make else {}


def write_model_generated_sources(stem: str, folder: Path) -> list[Path]:
    """Write `model_generated_sources` into ``folder`` (for builds of a model without the FMU,
    e.g. tests: put ``folder`` on the include path)."""
    out = []
    for name, text in model_generated_sources(stem).items():
        (Path(folder) / name).write_text(text)
        out.append(Path(folder) / name)
    return out
