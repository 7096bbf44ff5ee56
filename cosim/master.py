"""The co-simulation master: fixed-step Gauss-Seidel or Jacobi over FMI 2.0
co-simulation FMUs loaded with fmpy's :class:`~fmpy.fmi2.FMU2Slave`.

Timing convention
-----------------
Communication points are ``t_k = t0 + k h`` (never accumulated).  After
every macro step every output of every component is recorded; row 0 holds
the initial values after initialization and propagation.

Algorithms
----------
``"jacobi"`` (as libcosim does it): at every communication point read all
outputs, then set all inputs, then step every FMU.  A loop of FMUs without
direct feedthrough therefore sees one step of delay per connection.

``"gauss-seidel"`` (default): FMUs are stepped one after another; before a
component steps, its inputs are set from the latest outputs of its sources,
so a source already stepped in this macro step gives its value at ``t+h``.
The order comes from the output dependencies declared in the model
descriptions: sources first; a component with direct feedthrough after
the components feeding it; cycles through components without feedthrough
are broken at the one listed first in the system file; a cycle made only of
direct-feedthrough connections is an algebraic loop and is refused.

Cost per macro step is kept close to a hand-written fmpy loop: all value
references and value arrays are precomputed ctypes arrays, outputs are read
with one ``fmi2GetReal`` per component straight into a shared numpy buffer
(which is also the recorded row), inputs are gathered from that buffer with
precomputed indices, and the C functions are called without fmpy's
per-call wrapper.
"""
from __future__ import annotations

import ctypes
import heapq
import math
import time as _time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2Boolean,
    fmi2Integer,
    fmi2Real,
    fmi2ValueReference,
)

from .fmilog import make_callbacks, release
from .errors import FmuCallError, SystemValidationError
from .fmuinfo import FmuInfo, extracted_dir, fmu_info
from .results import Result
from .system import Connection, System
from .validation import check_system

__all__ = ["Simulation", "ALGORITHMS", "stepping_order"]

ALGORITHMS = ("gauss-seidel", "jacobi")
_STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]
_LOG_LINES = 200  # per instance; older lines are dropped
_MAX_PROPAGATION = 100  # bound on initial-value propagation sweeps


def _status_name(status: int | None) -> str:
    if status is None:
        return "no status"
    return f"fmi2{_STATUS[status]}" if 0 <= status < len(_STATUS) else f"illegal status {status}"


# ----------------------------------------------------------------------------- ordering


def stepping_order(
    names: Sequence[str],
    infos: dict[str, FmuInfo],
    connections: Sequence[Connection],
    *,
    label: str = "system",
) -> list[str]:
    """Gauss-Seidel stepping order of the components.

    Parameters
    ----------
    names : sequence of str
        Component names in system file order (breaks ties and cycles).
    infos : dict of str to FmuInfo
    connections : sequence of Connection
    label : str
        System name for messages.

    Returns
    -------
    list of str

    Raises
    ------
    SystemValidationError
        If a cycle consists only of direct-feedthrough connections (an
        algebraic loop); the message names the loop.
    """
    index = {n: i for i, n in enumerate(names)}
    # edges[b] = list of (a, connection, direct) for connections a -> b
    edges: set[tuple[str, str, bool, Connection]] = set()
    for c in connections:
        a, b = c.start_element, c.end_element
        if a == b:
            continue
        direct = c.end_connector in infos[b].feedthrough_inputs()
        edges.add((a, b, direct, c))
    sources = {n for n in names if not any(e[1] == n for e in edges)}
    return _order(list(names), edges, index, sources, label)


def _sccs(nodes: list[str], succ: dict[str, list[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components (iterative)."""
    idx: dict[str, int] = {}
    low: dict[str, int] = {}
    on: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for root in nodes:
        if root in idx:
            continue
        work = [(root, iter(succ[root]))]
        idx[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in idx:
                    idx[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(succ[w])))
                    break
                if w in on:
                    low[v] = min(low[v], idx[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == idx[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    out.append(comp)
    return out


def _order(nodes, edges, index, sources, label) -> list[str]:
    node_set = set(nodes)
    inner = {e for e in edges if e[0] in node_set and e[1] in node_set}
    succ: dict[str, list[str]] = {n: [] for n in nodes}
    for a, b, _, _ in inner:
        succ[a].append(b)
    for n in nodes:
        succ[n].sort(key=index.__getitem__)
    comps = _sccs(sorted(nodes, key=index.__getitem__), succ)
    comp_of = {n: i for i, comp in enumerate(comps) for n in comp}
    indeg = [0] * len(comps)
    csucc: list[set[int]] = [set() for _ in comps]
    for a, b, _, _ in inner:
        ca, cb = comp_of[a], comp_of[b]
        if ca != cb and cb not in csucc[ca]:
            csucc[ca].add(cb)
            indeg[cb] += 1

    def key(i: int) -> tuple[int, int]:
        comp = comps[i]
        return (0 if all(n in sources for n in comp) else 1, min(index[n] for n in comp))

    heap = [(key(i), i) for i in range(len(comps)) if indeg[i] == 0]
    heapq.heapify(heap)
    order: list[str] = []
    while heap:
        _, i = heapq.heappop(heap)
        comp = sorted(comps[i], key=index.__getitem__)
        if len(comp) == 1:
            order.extend(comp)
        else:
            order.extend(_break_cycle(comp, inner, index, sources, label))
        for j in csucc[i]:
            indeg[j] -= 1
            if indeg[j] == 0:
                heapq.heappush(heap, (key(j), j))
    return order


def _break_cycle(comp, edges, index, sources, label) -> list[str]:
    members = set(comp)
    inside = {e for e in edges if e[0] in members and e[1] in members}
    # A component can be stepped first with last step's inputs if none of its
    # outputs depend on the inputs fed from inside the cycle.
    for n in comp:
        incoming = [e for e in inside if e[1] == n]
        if incoming and not any(e[2] for e in incoming):
            kept = {e for e in inside if e[1] != n}
            return _order(comp, kept, index, sources, label)
    non_direct = [e for e in inside if not e[2]]
    if not non_direct:
        raise SystemValidationError([_loop_message(comp, inside, index, label)])
    first = min(non_direct, key=lambda e: index[e[1]])[1]
    kept = {e for e in inside if not (e[1] == first and not e[2])}
    return _order(comp, kept, index, sources, label)


def _loop_message(comp, inside, index, label) -> str:
    # follow direct edges from the first-listed member until a node repeats
    succ: dict[str, list[tuple[str, Connection]]] = {}
    for a, b, _, c in sorted(inside, key=lambda e: (index[e[0]], index[e[1]], str(e[3]))):
        succ.setdefault(a, []).append((b, c))
    path: list[str] = []
    conns: list[Connection] = []
    n = comp[0]
    seen: dict[str, int] = {}
    while n not in seen:
        seen[n] = len(path)
        path.append(n)
        nxt, c = succ[n][0]
        conns.append(c)
        n = nxt
    loop = conns[seen[n]:]
    return (
        f"{label}: algebraic loop through direct-feedthrough components "
        f"{' -> '.join(path[seen[n]:] + [n])} ({'; '.join(str(c) for c in loop)}); "
        "Gauss-Seidel cannot step it (use algorithm='jacobi', or break the loop)"
    )


# ----------------------------------------------------------------------------- runtime


def _vr_array(vrs: Sequence[int]):
    return (fmi2ValueReference * len(vrs))(*vrs)


@dataclass(eq=False, slots=True)
class _Instance:
    """Runtime data of one component (precomputed for the stepping loop)."""

    name: str
    path: Path
    info: FmuInfo
    fmu: FMU2Slave | None = None
    log: deque = field(default_factory=lambda: deque(maxlen=_LOG_LINES))
    callbacks: object = None
    log_key: int = 0  # cosim.fmilog routing key of this instance's messages
    state: str = "new"  # new, instantiated, initialized, failed, freed
    failed_status: int | None = None
    # outputs: buffer slices
    out_real_vr: object = None
    out_real_vals: object = None
    n_out_real: int = 0
    out_real_slice: slice = field(default_factory=lambda: slice(0, 0))
    out_int_vr: object = None
    out_int_vals: object = None
    out_int_view: np.ndarray | None = None
    n_out_int: int = 0
    out_int_slice: slice = field(default_factory=lambda: slice(0, 0))
    out_bool_vr: object = None
    out_bool_vals: object = None
    out_bool_view: np.ndarray | None = None
    n_out_bool: int = 0
    out_bool_slice: slice = field(default_factory=lambda: slice(0, 0))
    # inputs: gathered from the buffer
    in_real_vr: object = None
    in_real_vals: object = None
    in_real_view: np.ndarray | None = None
    in_real_idx: np.ndarray | None = None
    n_in_real: int = 0
    in_int_vr: object = None
    in_int_vals: object = None
    in_int_view: np.ndarray | None = None
    in_int_idx: np.ndarray | None = None
    n_in_int: int = 0
    in_bool_vr: object = None
    in_bool_vals: object = None
    in_bool_view: np.ndarray | None = None
    in_bool_idx: np.ndarray | None = None
    n_in_bool: int = 0
    # raw C functions
    c: object = None
    do_step: Callable | None = None
    get_real: Callable | None = None
    set_real: Callable | None = None
    get_integer: Callable | None = None
    set_integer: Callable | None = None
    get_boolean: Callable | None = None
    set_boolean: Callable | None = None


class Simulation:
    """A fixed-step co-simulation run of a :class:`~cosim.system.System`.

    Parameters
    ----------
    system : System
    start_time, stop_time, step : float, optional
        Override the system's experiment.  ``stop_time`` may stay None
        for manual stepping; :meth:`run` needs it.
    algorithm : {"gauss-seidel", "jacobi"}
    validate : bool
        Check the system first (default True) and raise
        :class:`SystemValidationError` listing every problem.
    logging_on : bool
        ``loggingOn`` of fmi2Instantiate (default True: pythonfmu FMUs send
        nothing, not even errors, when it is off).  Messages are kept per
        instance (last 200) and quoted in :class:`FmuCallError`.

    Examples
    --------
    >>> with Simulation(system, stop_time=10.0, step=0.1) as sim:   # doctest: +SKIP
    ...     sim.initialize()
    ...     while sim.time < 5.0:
    ...         sim.step()
    ...     partial = sim.result
    """

    def __init__(
        self,
        system: System,
        *,
        start_time: float | None = None,
        stop_time: float | None = None,
        step: float | None = None,
        algorithm: str = "gauss-seidel",
        validate: bool = True,
        logging_on: bool = True,
    ):
        if algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {ALGORITHMS}, not {algorithm!r}")
        self.system = system
        self.algorithm = algorithm
        self.start_time = float(system.start_time if start_time is None else start_time)
        st = system.stop_time if stop_time is None else stop_time
        self.stop_time = None if st is None else float(st)
        h = system.step_size if step is None else step
        if validate:
            check_system(system, start_time=self.start_time, stop_time=self.stop_time if self.stop_time is not None else self.start_time, step=h)
        if h is None:
            raise SystemValidationError([f"{system.label}: no step size"])
        self.step_size = float(h)
        self.logging_on = logging_on

        self._instances = [
            _Instance(c.name, system.resolve(c), fmu_info(system.resolve(c))) for c in system.components
        ]
        self._by_name = {i.name: i for i in self._instances}
        infos = {i.name: i.info for i in self._instances}
        if algorithm == "gauss-seidel":
            order = stepping_order([i.name for i in self._instances], infos, system.connections, label=system.label)
        else:
            order = [i.name for i in self._instances]
        self.order: list[str] = order
        self._ordered = [self._by_name[n] for n in order]
        self._layout()
        self._k = 0
        self._n_rows = 0
        self._initialized = False
        self._closed = False
        self._wall = 0.0
        self._hot_cache: list[tuple] | None = None

    # ------------------------------------------------------------------ layout

    def _layout(self) -> None:
        """Assign every output a slot in the shared buffer; precompute arrays."""
        names = ["time"]
        units: dict[str, str | None] = {"time": "s"}
        slot: dict[tuple[str, str], int] = {}
        for inst in self._instances:
            info = inst.info
            by_type: dict[str, list[str]] = {"Real": [], "Integer": [], "Boolean": []}
            for o in info.outputs:
                t = info.variables[o].type
                t = "Integer" if t == "Enumeration" else t
                if t in by_type:
                    by_type[t].append(o)
            for t in ("Real", "Integer", "Boolean"):
                start = len(names)
                for o in by_type[t]:
                    slot[(inst.name, o)] = len(names)
                    names.append(f"{inst.name}.{o}")
                    units[names[-1]] = info.variables[o].unit
                sl = slice(start, len(names))
                vrs = [info.variables[o].value_reference for o in by_type[t]]
                if t == "Real":
                    inst.out_real_vr, inst.n_out_real, inst.out_real_slice = _vr_array(vrs), len(vrs), sl
                elif t == "Integer":
                    inst.out_int_vr, inst.n_out_int, inst.out_int_slice = _vr_array(vrs), len(vrs), sl
                    inst.out_int_vals = (fmi2Integer * len(vrs))()
                    inst.out_int_view = np.ctypeslib.as_array(inst.out_int_vals) if vrs else None
                else:
                    inst.out_bool_vr, inst.n_out_bool, inst.out_bool_slice = _vr_array(vrs), len(vrs), sl
                    inst.out_bool_vals = (fmi2Boolean * len(vrs))()
                    inst.out_bool_view = np.ctypeslib.as_array(inst.out_bool_vals) if vrs else None
        self.names = names
        self.units = units
        self._buf = np.zeros(len(names))
        for inst in self._instances:
            sl = inst.out_real_slice
            # the FMU writes its Real outputs straight into the shared buffer
            if inst.n_out_real:
                inst.out_real_vals = (fmi2Real * inst.n_out_real).from_buffer(self._buf, sl.start * 8)

        inputs: dict[str, dict[str, list[tuple[int, int]]]] = {
            i.name: {"Real": [], "Integer": [], "Boolean": []} for i in self._instances
        }
        for conn in self.system.connections:
            dst = self._by_name[conn.end_element]
            var = dst.info.variables[conn.end_connector]
            t = "Integer" if var.type == "Enumeration" else var.type
            inputs[dst.name][t].append((var.value_reference, slot[(conn.start_element, conn.start_connector)]))
        for inst in self._instances:
            for t, pairs in inputs[inst.name].items():
                vrs = [p[0] for p in pairs]
                idx = np.array([p[1] for p in pairs], dtype=np.intp)
                ctype = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean}[t]
                vals = (ctype * len(vrs))()
                view = np.ctypeslib.as_array(vals) if vrs else None
                if t == "Real":
                    inst.in_real_vr, inst.in_real_vals, inst.in_real_view, inst.in_real_idx, inst.n_in_real = (
                        _vr_array(vrs), vals, view, idx, len(vrs))
                elif t == "Integer":
                    inst.in_int_vr, inst.in_int_vals, inst.in_int_view, inst.in_int_idx, inst.n_in_int = (
                        _vr_array(vrs), vals, view, idx, len(vrs))
                else:
                    inst.in_bool_vr, inst.in_bool_vals, inst.in_bool_view, inst.in_bool_idx, inst.n_in_bool = (
                        _vr_array(vrs), vals, view, idx, len(vrs))
        n_expected = 1
        if self.stop_time is not None:
            n_expected = self.n_steps + 1
        self._rows = np.empty((max(n_expected, 16), len(names)))

    @property
    def n_steps(self) -> int:
        """Number of macro steps :meth:`run` takes: the smallest n with
        ``t0 + n h >= stop_time`` (within 1e-9 of a step)."""
        if self.stop_time is None:
            raise ValueError("no stop time")
        return max(0, int(math.ceil((self.stop_time - self.start_time) / self.step_size - 1e-9)))

    # ------------------------------------------------------------------ loading

    @staticmethod
    def _make_sink(inst: _Instance):
        log = inst.log

        def sink(status: int, instance_name: str, category: str, text: str) -> None:
            label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
            log.append(f"[{label}] {category}: {text}".rstrip())

        return sink

    def _load(self, inst: _Instance) -> None:
        md = inst.info.model_description
        try:
            fmu = FMU2Slave(
                guid=md.guid,
                unzipDirectory=str(extracted_dir(inst.path)),
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=inst.name,
            )
        except Exception as exc:  # fmpy raises plain Exception for a missing/unloadable library
            raise self._error(inst, "load shared library", None, self.start_time, str(exc)) from exc
        # one process-wide logger routes messages by instance (see cosim.fmilog)
        cb, inst.log_key = make_callbacks(self._make_sink(inst))
        inst.callbacks = cb
        inst.fmu = fmu
        try:
            fmu.instantiate(callbacks=cb, loggingOn=self.logging_on)
        except FMICallException as exc:
            raise self._error(inst, exc.function, exc.status, self.start_time, str(exc)) from exc
        except Exception as exc:  # fmpy: "Failed to instantiate model"
            inst.state = "loaded"
            raise self._error(inst, "fmi2Instantiate", None, self.start_time, str(exc)) from exc
        inst.state = "instantiated"
        f = fmu._functions
        inst.c = fmu.component
        inst.do_step = f["fmi2DoStep"]
        inst.get_real, inst.set_real = f["fmi2GetReal"], f["fmi2SetReal"]
        inst.get_integer, inst.set_integer = f["fmi2GetInteger"], f["fmi2SetInteger"]
        inst.get_boolean, inst.set_boolean = f["fmi2GetBoolean"], f["fmi2SetBoolean"]

    def _set_parameters(self, inst: _Instance, parameters: dict) -> None:
        fmu = inst.fmu
        for name, value in parameters.items():
            var = inst.info.variables[name]
            vr = [var.value_reference]
            call = {"Real": "fmi2SetReal", "Boolean": "fmi2SetBoolean", "String": "fmi2SetString"}.get(var.type, "fmi2SetInteger")
            try:
                if var.type == "Real":
                    fmu.setReal(vr, [float(value)])
                elif var.type in ("Integer", "Enumeration"):
                    fmu.setInteger(vr, [int(value)])
                elif var.type == "Boolean":
                    fmu.setBoolean(vr, [bool(value)])
                else:
                    fmu.setString(vr, [str(value)])
            except FMICallException as exc:
                raise self._error(inst, call, exc.status, self.start_time,
                                  f"setting parameter '{name}' = {value!r}: {exc}") from exc

    # ------------------------------------------------------------------ errors

    def _error(self, inst: _Instance, call: str, status: int | None, t: float, reason: str) -> FmuCallError:
        inst.failed_status = status
        return FmuCallError(
            component=inst.name, fmu=inst.path, call=call, time=t, status=status,
            reason=reason, log=list(inst.log),
        )

    def _fail(self, inst: _Instance, call: str, status: int | None, t: float, reason: str | None = None):
        """Build the error, shut every instance down, attach the partial result, raise."""
        if reason is None:
            reason = f"returned {_status_name(status)}"
        err = self._error(inst, call, status, t, reason)
        err.result = self._make_result(complete=False)
        self.close()
        # log lines emitted during terminate/free are useful too
        err.log = list(inst.log)
        raise err

    # ------------------------------------------------------------------ stepping helpers

    def _read_outputs(self, inst: _Instance, t: float) -> None:
        if inst.n_out_real:
            st = inst.get_real(inst.c, inst.out_real_vr, inst.n_out_real, inst.out_real_vals)
            if st > 1:
                self._fail(inst, "fmi2GetReal", st, t)
        self._read_other_outputs(inst, t)

    def _read_other_outputs(self, inst: _Instance, t: float) -> None:
        if inst.n_out_int:
            st = inst.get_integer(inst.c, inst.out_int_vr, inst.n_out_int, inst.out_int_vals)
            if st > 1:
                self._fail(inst, "fmi2GetInteger", st, t)
            self._buf[inst.out_int_slice] = inst.out_int_view
        if inst.n_out_bool:
            st = inst.get_boolean(inst.c, inst.out_bool_vr, inst.n_out_bool, inst.out_bool_vals)
            if st > 1:
                self._fail(inst, "fmi2GetBoolean", st, t)
            self._buf[inst.out_bool_slice] = inst.out_bool_view

    def _write_inputs(self, inst: _Instance, t: float) -> None:
        buf = self._buf
        if inst.n_in_real:
            np.take(buf, inst.in_real_idx, out=inst.in_real_view)
            st = inst.set_real(inst.c, inst.in_real_vr, inst.n_in_real, inst.in_real_vals)
            if st > 1:
                self._fail(inst, "fmi2SetReal", st, t)
        self._write_other_inputs(inst, t)

    def _write_other_inputs(self, inst: _Instance, t: float) -> None:
        buf = self._buf
        if inst.n_in_int:
            inst.in_int_view[:] = buf[inst.in_int_idx]
            st = inst.set_integer(inst.c, inst.in_int_vr, inst.n_in_int, inst.in_int_vals)
            if st > 1:
                self._fail(inst, "fmi2SetInteger", st, t)
        if inst.n_in_bool:
            inst.in_bool_view[:] = buf[inst.in_bool_idx] != 0
            st = inst.set_boolean(inst.c, inst.in_bool_vr, inst.n_in_bool, inst.in_bool_vals)
            if st > 1:
                self._fail(inst, "fmi2SetBoolean", st, t)

    def _check_nan(self, inst: _Instance, t: float, after: str, t_out: float | None = None) -> None:
        """Fail if a Real output of ``inst`` is NaN (after the call ``after`` at ``t``)."""
        if t_out is None:
            t_out = t + self.step_size
        values = self._buf[inst.out_real_slice]
        bad = [self.names[inst.out_real_slice.start + i].split(".", 1)[1]
               for i in np.flatnonzero(np.isnan(values))]
        if bad:
            self._fail(inst, after, None, t,
                       f"output{'s' if len(bad) > 1 else ''} {', '.join(bad)} NaN at t = {t_out:.9g}")

    def _propagate(self, t: float) -> int:
        """Read outputs and set inputs until the outputs stop changing; returns sweeps."""
        prev = None
        for sweep in range(_MAX_PROPAGATION):
            for inst in self._instances:
                self._read_outputs(inst, t)
            if prev is not None and np.array_equal(prev, self._buf, equal_nan=True):
                return sweep
            prev = self._buf.copy()
            for inst in self._instances:
                self._write_inputs(inst, t)
        return _MAX_PROPAGATION

    def _record(self, t: float) -> None:
        if self._n_rows == len(self._rows):
            self._rows = np.concatenate([self._rows, np.empty_like(self._rows)])
        self._buf[0] = t
        self._rows[self._n_rows] = self._buf
        self._n_rows += 1

    # ------------------------------------------------------------------ public API

    @property
    def time(self) -> float:
        """Current communication point ``t0 + k h``."""
        return self.start_time + self._k * self.step_size

    @property
    def steps_taken(self) -> int:
        return self._k

    def initialize(self) -> None:
        """Load, instantiate, set parameters, initialize and propagate initial values.

        Records row 0.  Raises :class:`FmuCallError` (with every instance
        already freed) if an FMU call fails.
        """
        if self._initialized:
            raise RuntimeError("the simulation is already initialized")
        if self._closed:
            raise RuntimeError("the simulation is closed")
        wall0 = _time.perf_counter()
        t0 = self.start_time
        comps = {c.name: c for c in self.system.components}
        try:
            for inst in self._instances:
                self._load(inst)
                self._set_parameters(inst, comps[inst.name].parameters)
            for inst in self._instances:
                try:
                    inst.fmu.setupExperiment(startTime=t0, stopTime=None)
                    inst.fmu.enterInitializationMode()
                except FMICallException as exc:
                    raise self._error(inst, exc.function, exc.status, t0, str(exc)) from exc
                inst.state = "initializing"
            self._propagate(t0)
            for inst in self._instances:
                try:
                    inst.fmu.exitInitializationMode()
                except FMICallException as exc:
                    raise self._error(inst, exc.function, exc.status, t0, str(exc)) from exc
                inst.state = "initialized"
        except FmuCallError as err:
            err.result = self._make_result(complete=False)
            self.close()
            err.log = list(self._by_name[err.component].log)
            raise
        self._propagate(t0)
        for inst in self._instances:
            self._check_nan(inst, t0, "fmi2ExitInitializationMode", t0)
        self._record(t0)
        self._initialized = True
        self._wall += _time.perf_counter() - wall0

    def _hot(self) -> list[tuple]:
        """Per instance, in stepping order, what the stepping loop needs, as a
        tuple (unpacking beats attribute lookups at this rate)."""
        hot = []
        for inst in self._ordered:
            other_in = bool(inst.n_in_int or inst.n_in_bool)
            other_out = bool(inst.n_out_int or inst.n_out_bool)
            hot.append((
                inst, inst.c, inst.do_step,
                inst.n_in_real, inst.in_real_idx, inst.in_real_view, inst.set_real, inst.in_real_vr, inst.in_real_vals,
                inst.n_out_real, inst.get_real, inst.out_real_vr, inst.out_real_vals,
                other_in, other_out,
            ))
        return hot

    def step(self, n: int = 1) -> float:
        """Take ``n`` macro steps; returns the new time.

        Raises
        ------
        FmuCallError
            If a call fails: all instances are terminated and freed and the
            rows recorded so far are attached as ``err.result``.
        """
        if not self._initialized:
            self.initialize()
        if self._closed:
            raise RuntimeError("the simulation is closed")
        wall0 = _time.perf_counter()
        h = self.step_size
        t0 = self.start_time
        buf = self._buf
        take = buf.take
        nan_sum = np.add.reduce
        hot = self._hot_cache
        if hot is None:
            hot = self._hot_cache = self._hot()
        ordered = self._ordered
        jacobi = self.algorithm == "jacobi"
        fail = self._fail
        for _ in range(n):
            t = t0 + self._k * h
            if jacobi:
                # read all outputs (done after the previous step), set all
                # inputs, then step every FMU
                for (inst, c, do_step, n_in, idx, view, set_real, in_vr, in_vals,
                     n_out, get_real, out_vr, out_vals, other_in, other_out) in hot:
                    if n_in:
                        take(idx, out=view)
                        st = set_real(c, in_vr, n_in, in_vals)
                        if st > 1:
                            fail(inst, "fmi2SetReal", st, t)
                    if other_in:
                        self._write_other_inputs(inst, t)
                for (inst, c, do_step, *_rest) in hot:
                    st = do_step(c, t, h, 1)
                    if st > 1:
                        fail(inst, "fmi2DoStep", st, t)
                for (inst, c, do_step, n_in, idx, view, set_real, in_vr, in_vals,
                     n_out, get_real, out_vr, out_vals, other_in, other_out) in hot:
                    if n_out:
                        st = get_real(c, out_vr, n_out, out_vals)
                        if st > 1:
                            fail(inst, "fmi2GetReal", st, t)
                    if other_out:
                        self._read_other_outputs(inst, t)
            else:
                # one after another; a source stepped before gives its t+h value
                for (inst, c, do_step, n_in, idx, view, set_real, in_vr, in_vals,
                     n_out, get_real, out_vr, out_vals, other_in, other_out) in hot:
                    if n_in:
                        take(idx, out=view)
                        st = set_real(c, in_vr, n_in, in_vals)
                        if st > 1:
                            fail(inst, "fmi2SetReal", st, t)
                    if other_in:
                        self._write_other_inputs(inst, t)
                    st = do_step(c, t, h, 1)
                    if st > 1:
                        fail(inst, "fmi2DoStep", st, t)
                    if n_out:
                        st = get_real(c, out_vr, n_out, out_vals)
                        if st > 1:
                            fail(inst, "fmi2GetReal", st, t)
                    if other_out:
                        self._read_other_outputs(inst, t)
            # One NaN test per macro step; in Gauss-Seidel the first component
            # in stepping order with a NaN output is where it arose (later
            # ones may only have received it).
            s = nan_sum(buf)
            if s != s:
                for inst in ordered:
                    self._check_nan(inst, t, "fmi2DoStep")
            self._k += 1
            # record (inlined _record)
            if self._n_rows == len(self._rows):
                self._rows = np.concatenate([self._rows, np.empty_like(self._rows)])
            buf[0] = t0 + self._k * h
            self._rows[self._n_rows] = buf
            self._n_rows += 1
        self._wall += _time.perf_counter() - wall0
        return self.time

    def run(self) -> Result:
        """Initialize (if needed), step to the stop time, close; returns the result."""
        if self.stop_time is None:
            raise ValueError(f"{self.system.label}: no stop time given")
        try:
            if not self._initialized:
                self.initialize()
            remaining = self.n_steps - self._k
            if remaining > 0:
                self.step(remaining)
            return self._make_result(complete=True)
        finally:
            self.close()

    def get(self, name: str) -> float:
        """Latest recorded value of output ``"component.variable"``."""
        return float(self._buf[self.names.index(name)])

    def set_input(self, component: str, variable: str, value: float) -> None:
        """Set an input by hand (meant for unconnected inputs in manual stepping)."""
        inst = self._by_name[component]
        var = inst.info.variables[variable]
        try:
            if var.type == "Real":
                inst.fmu.setReal([var.value_reference], [float(value)])
            elif var.type == "Boolean":
                inst.fmu.setBoolean([var.value_reference], [bool(value)])
            else:
                inst.fmu.setInteger([var.value_reference], [int(value)])
        except FMICallException as exc:
            self._fail(inst, exc.function, exc.status, self.time)

    @property
    def result(self) -> Result:
        """The rows recorded so far (a copy)."""
        return self._make_result(complete=self._closed and self.stop_time is not None and self._k >= self.n_steps)

    def _make_result(self, *, complete: bool) -> Result:
        n = self._n_rows
        dtype = np.dtype([(name, np.float64) for name in self.names])
        data = np.ascontiguousarray(self._rows[:n]).copy().view(dtype).reshape(n)
        return Result(
            data=data,
            algorithm=self.algorithm,
            step=self.step_size,
            start_time=self.start_time,
            stop_time=self.stop_time,
            wall_time=self._wall,
            system=self.system.name,
            units=dict(self.units),
            order=list(self.order),
            complete=complete,
        )

    def close(self) -> None:
        """Terminate and free every instance.

        After fmi2Error the failed instance gets fmi2FreeInstance only; after
        fmi2Fatal no call at all is made to instances of that FMU, as the
        standard requires.

        Safe to call twice; errors during shutdown are logged to the
        instance's log, never raised (they would hide the original error).
        """
        if self._closed:
            return
        self._closed = True
        # FMI 2.0: after fmi2Fatal no function may be called for any instance
        # of that FMU (and pythonfmu's fmi2FreeInstance after a Python
        # exception corrupts the interpreter: a segfault at the next GC).
        fatal = {inst.path for inst in self._instances if inst.failed_status == 4}
        for inst in self._instances:
            fmu = inst.fmu
            if fmu is None:
                continue
            if inst.path in fatal:
                inst.log.append("[master] fmi2Fatal: instance left allocated, no further FMI calls")
                inst.fmu = None
                inst.state = "abandoned"
                continue
            if inst.state in ("initialized", "initializing") and inst.failed_status not in (3, 4):
                try:
                    fmu.terminate()
                except FMICallException as exc:
                    inst.log.append(f"[master] fmi2Terminate failed: {exc}")
            if inst.state != "loaded":
                try:
                    fmu.fmi2FreeInstance(fmu.component)
                except FMICallException as exc:
                    inst.log.append(f"[master] fmi2FreeInstance failed: {exc}")
            # The shared library is deliberately not unloaded (no dlclose):
            # a pythonfmu library unloaded while the interpreter still holds
            # objects it created crashes the process at the next garbage
            # collection.  Reloading the same file reuses the mapping.
            inst.fmu = None
            inst.state = "freed"
            release(inst.log_key)

    def __enter__(self) -> "Simulation":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
