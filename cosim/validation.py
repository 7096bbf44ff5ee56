"""Checks of a System before it runs; like fmpy's validators they return a
list of problems instead of raising on the first."""
from __future__ import annotations

import math

import numpy as np

from .errors import SystemValidationError
from .fmuinfo import BASE_TYPES, FmuInfo, fmu_info
from .system import System

__all__ = ["validate_system", "check_system", "unconnected_inputs", "unhandled_variables", "SUPPORTED_TYPES"]

#: FMI types the master can connect and record (FMI 2.0 and 3.0, scalars and FMI 3.0 arrays).
SUPPORTED_TYPES = tuple(BASE_TYPES)
_SETTABLE = ("parameter", "input")


def _load_infos(system: System, problems: list[str]) -> dict[str, FmuInfo]:
    infos: dict[str, FmuInfo] = {}
    seen: set[str] = set()
    for c in system.components:
        where = f"{system.label}: component '{c.name}'"
        if c.name in seen:
            problems.append(f"{where}: duplicate component name")
            continue
        seen.add(c.name)
        path = system.resolve(c)
        if not path.is_file():
            problems.append(f"{where}: FMU file {path} not found")
            continue
        try:
            info = fmu_info(path)
        except (OSError, ValueError) as exc:
            problems.append(f"{where}: {exc}")
            continue
        if _check_fmu(where, path, info, problems, getattr(c, "interface", "cs")):
            infos[c.name] = info
    return infos


def _check_fmu(where: str, path, info: FmuInfo, problems: list[str], interface: str = "cs") -> bool:
    """FMI 2.0 or 3.0, the interface asked for (co-simulation by default, or
    model exchange); False when the FMU cannot be used at all.  Variables the
    master cannot pass (clocks, clocked variables) are refused only when
    connected or bound (:func:`_connection_end`, :func:`_check_parameter`)."""
    md = info.model_description
    if md.fmiVersion not in ("2.0",) and not md.fmiVersion.startswith("3."):
        problems.append(
            f"{where}: FMU {path.name} is FMI {md.fmiVersion}, the master needs FMI 2.0 or 3.0"
        )
        return False
    if interface == "me" and md.modelExchange is None:
        problems.append(
            f"{where}: FMU {path.name} does not support Model Exchange (no <ModelExchange> element), "
            "so it cannot run with interface 'me'; run it as Co-Simulation (the default)"
        )
        return False
    if interface != "me" and md.coSimulation is None:
        hint = (" It does support Model Exchange: select it for this component (interface={name: 'me'}, "
                "--interface NAME=me, or <cosim:Interface value=\"ModelExchange\"/> in the system file)"
                if md.modelExchange is not None else "")
        problems.append(
            f"{where}: FMU {path.name} does not support co-simulation (no <CoSimulation> element).{hint}"
        )
        return False
    return True


def _check_value(var, value: object) -> bool:
    """``value`` fits ``var``: its type, or for an FMI 3.0 array a sequence of ``var.size`` such values."""
    if var.shape:
        return (isinstance(value, (list, tuple, np.ndarray)) and len(value) == var.size
                and all(_check_scalar(var, v) for v in value))
    return _check_scalar(var, value)


def _check_scalar(var, value: object) -> bool:
    vtype = var.base
    if vtype == "Binary":
        return isinstance(value, (bytes, bytearray))
    if isinstance(value, np.generic):
        value = value.item()
    if var.type == "Enumeration" and isinstance(value, str):
        return value in dict(var.items)
    if vtype == "Real":
        return isinstance(value, (int, float))
    if vtype == "Integer":
        return isinstance(value, int) or (isinstance(value, float) and value.is_integer())
    if vtype == "Boolean":
        return isinstance(value, bool) or value in (0, 1)
    if vtype == "String":
        return isinstance(value, str)
    return False


def _check_experiment(label: str, t0: float, t1: float | None, h: float | None, problems: list[str]) -> bool:
    """Stop time after start time, positive step size; True when the interval can be checked further."""
    if t1 is None:
        problems.append(f"{label}: no stop time (none in the system file and none given)")
    elif not math.isfinite(t1) or not math.isfinite(t0) or t1 < t0:
        problems.append(f"{label}: stop time {t1} is before start time {t0}")
    if h is None:
        problems.append(f"{label}: no step size (none in the system file and none given)")
        return False
    if not (math.isfinite(h) and h > 0):
        problems.append(f"{label}: step size {h} is not positive")
        return False
    return t1 is not None and math.isfinite(t1) and math.isfinite(t0) and t1 >= t0


def _check_step_multiples(system: System, t0: float, t1: float, h: float, problems: list[str]) -> None:
    """Every step multiple a positive integer; the step and every component's step divide [t0, t1]."""
    label = system.label
    steps = [(f"step size {h:g}", h)]
    for c in system.components:
        m = getattr(c, "step_multiple", 1)
        if not isinstance(m, int) or isinstance(m, bool) or m < 1:
            problems.append(f"{label}: component '{c.name}': step multiple {m!r} is not a positive integer")
        elif m != 1:
            steps.append((f"step {m} x {h:g} = {m * h:g} of component '{c.name}'", m * h))
    for what, step in steps:
        n = (t1 - t0) / step
        if abs(n - round(n)) > 1e-9 * max(1.0, abs(n)):
            problems.append(f"{label}: {what} does not divide the interval [{t0:g}, {t1:g}] "
                            f"({n:.6g} steps)")


def _check_parameter(label: str, component: str, info: FmuInfo, pname: str, value: object,
                     problems: list[str]) -> None:
    """A parameter binding names a settable, non-constant variable and its value fits the type."""
    where = f"{label}: parameter binding of component '{component}', parameter '{pname}'"
    var = info.variables.get(pname)
    if var is None:
        problems.append(f"{where}: FMU {info.path.name} has no variable '{pname}'")
    elif var.causality not in _SETTABLE:
        problems.append(
            f"{where}: variable has causality '{var.causality}', only parameters and inputs can be set"
        )
    elif var.variability == "constant":
        problems.append(f"{where}: variable is a constant")
    elif var.unsupported is not None:
        problems.append(f"{where}: variable is {var.unsupported}, which the master cannot set")
    elif not _check_value(var, value):
        kind = f"{var.type} {var.shape_text} ({var.size} values, row-major)" if var.shape else f"type {var.type}"
        problems.append(
            f"{where}: value {value!r} ({type(value).__name__}) does not fit {kind}"
        )


def _connection_end(where: str, element: str, connector: str, causality: str, attr: str, names: set[str],
                    infos: dict[str, FmuInfo], problems: list[str]):
    """One end of a connection: (variable or None, ok)."""
    if element not in names:
        problems.append(f"{where}: {attr} '{element}' is not a component of the system")
        return None, False
    info = infos.get(element)
    if info is None:
        return None, False  # FMU problem already reported
    var = info.variables.get(connector)
    if var is None:
        problems.append(
            f"{where}: element '{element}' has no connector '{connector}' (FMU {info.path.name})"
        )
        return None, False
    ok = True
    if var.causality != causality:
        problems.append(
            f"{where}: causality mismatch, {element}.{connector} is "
            f"'{var.causality}' but the {('start' if causality == 'output' else 'end')} "
            f"of a connection must be an {causality}"
        )
        ok = False
    if var.type not in SUPPORTED_TYPES or var.unsupported is not None:
        problems.append(f"{where}: {attr} {element}.{connector} (FMU {info.path.name}) is "
                        f"{var.unsupported or 'of type ' + var.type}, which cannot be connected")
        ok = False
    return var, ok


def _check_connection(label: str, conn, names: set[str], infos: dict[str, FmuInfo], problems: list[str]) -> None:
    """Both ends exist with the right causality and a connectable type; the kinds match."""
    where = f"{label}: connection {conn}"
    ends = (
        (conn.start_element, conn.start_connector, "output", "startElement"),
        (conn.end_element, conn.end_connector, "input", "endElement"),
    )
    ok = True
    vars_ = []
    for element, connector, causality, attr in ends:
        var, end_ok = _connection_end(where, element, connector, causality, attr, names, infos, problems)
        ok = ok and end_ok
        if var is not None:
            vars_.append(var)
    if ok and len(vars_) == 2:
        a, b = vars_
        src, dst = f"{conn.start_element}.{conn.start_connector}", f"{conn.end_element}.{conn.end_connector}"
        if a.base != b.base:  # same kind connects: Real/Float32/Float64, Integer/IntN/UIntN/Enumeration
            problems.append(f"{where}: type mismatch, {a.type} output to {b.type} input")
        elif a.shape != b.shape:  # arrays connect element by element
            problems.append(f"{where}: size mismatch, output {src} is {a.shape_text} ({a.size} values) but "
                            f"input {dst} is {b.shape_text} ({b.size} values); arrays connect element by "
                            "element and need the same dimensions")


def _check_single_source(system: System, problems: list[str]) -> None:
    """No input is fed by more than one connection."""
    fed: dict[tuple[str, str], list[str]] = {}
    for conn in system.connections:
        fed.setdefault((conn.end_element, conn.end_connector), []).append(
            f"{conn.start_element}.{conn.start_connector}"
        )
    for (element, connector), srcs in fed.items():
        if len(srcs) > 1:
            problems.append(
                f"{system.label}: input {element}.{connector} is fed by {len(srcs)} sources: " + ", ".join(srcs)
            )


def validate_system(
    system: System,
    *,
    start_time: float | None = None,
    stop_time: float | None = None,
    step: float | None = None,
) -> list[str]:
    """Every problem that would stop ``system`` from running.

    Parameters
    ----------
    system : System
    start_time, stop_time, step : float, optional
        Run-time overrides of the system's experiment.

    Returns
    -------
    list of str
        Empty when the system can run.  Each entry names the system file,
        the element and the connector concerned.  Unconnected inputs are
        not problems; :func:`unconnected_inputs` lists them as warnings.
    """
    problems: list[str] = []
    label = system.label
    t0 = system.start_time if start_time is None else start_time
    t1 = system.stop_time if stop_time is None else stop_time
    h = system.step_size if step is None else step
    if _check_experiment(label, t0, t1, h, problems):
        _check_step_multiples(system, t0, t1, h, problems)
    if not system.components:
        problems.append(f"{label}: the system has no components")
    infos = _load_infos(system, problems)
    for c in system.components:
        info = infos.get(c.name)
        if info is not None:
            for pname, value in c.parameters.items():
                _check_parameter(label, c.name, info, pname, value, problems)
    names = {c.name for c in system.components}
    for conn in system.connections:
        _check_connection(label, conn, names, infos, problems)
    _check_single_source(system, problems)
    return problems


def unhandled_variables(system: System) -> list[str]:
    """At most one warning naming every input and output the master leaves alone
    (:attr:`~cosim.fmuinfo.VariableInfo.unsupported`: clocks, clocked variables):
    they are not set and not recorded, and the run goes on; connecting one is an
    error (:func:`validate_system`).  FMUs that cannot be read are skipped."""
    found: list[str] = []
    clocks = False
    for c in system.components:
        try:
            info = fmu_info(system.resolve(c))
        except (OSError, ValueError):
            continue
        for name in (*info.inputs, *info.outputs):
            var = info.variables[name]
            why = var.unsupported
            if why is None:
                continue
            what = f"{c.name}.{name} ({var.causality} {var.type}"
            if var.type == "Clock" or why.startswith("clocked"):
                clocks = True
                found.append(what + (", clocked)" if var.type != "Clock" else ")"))
            else:
                found.append(f"{what}: {why})")
    if not found:
        return []
    return [f"{system.label}: {len(found)} variable{'s' if len(found) > 1 else ''} the master cannot pass "
            f"{'are' if len(found) > 1 else 'is'} not connected, not set and not recorded: {', '.join(found)}"
            + ("; clocks and clocked variables need event mode, which the master does not use" if clocks else "")]


def unconnected_inputs(system: System) -> list[str]:
    """Warnings: every input no connection feeds, with the start value it keeps,
    then :func:`unhandled_variables` (at most one warning for the variables
    the master leaves alone).

    FMUs that cannot be read are skipped (:func:`validate_system` reports them).
    """
    fed = {(c.end_element, c.end_connector) for c in system.connections}
    out: list[str] = []
    for c in system.components:
        try:
            info = fmu_info(system.resolve(c))
        except (OSError, ValueError):
            continue
        for name in info.inputs:
            if (c.name, name) in fed or info.variables[name].unsupported is not None:
                continue
            var = info.variables[name]
            value = c.parameters.get(name, var.start)
            if var.base == "String":
                value = repr(value or "")
            src = "bound in the system file" if name in c.parameters else "start value of the FMU"
            out.append(f"{system.label}: component '{c.name}', input '{name}' is not connected: "
                       f"it keeps {value} ({src})")
    return out + unhandled_variables(system)


def check_system(system: System, **overrides: float | None) -> None:
    """Raise :class:`SystemValidationError` listing every problem of ``system``."""
    problems = validate_system(system, **overrides)
    if problems:
        raise SystemValidationError(problems)
