"""Instance I/O of the master: the shared output buffer, the per-type ports
and the runtime record of one component.

Every output of every component has a slot in one float64 buffer (slot 0:
time), which is also the recorded row.  Per instance its outputs are
contiguous, grouped by the type of their get function.  Real (FMI 3.0:
Float64) values take the fast path: the FMU writes its Real outputs
straight into the buffer (a ctypes array over it), Real inputs are
gathered from it with precomputed indices.  Every other type (Integer,
Enumeration, Boolean, Float32, IntN/UIntN, String) goes through one small
:class:`_Port` per type and direction; String values travel through the
buffer as ids of the simulation's string table.
"""
from __future__ import annotations

import ctypes
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2String, fmi2ValueReference

from .fmuinfo import FmuInfo

_LOG_LINES = 200  # per instance; older lines are dropped
_MAX_PROPAGATION = 100  # bound on initial-value propagation sweeps

# FMI type of a variable -> (type in the name of its get/set functions, ctypes type)
_FMI2_TYPES = {
    "Real": ("Real", fmi2Real), "Integer": ("Integer", fmi2Integer), "Enumeration": ("Integer", fmi2Integer),
    "Boolean": ("Boolean", fmi2Boolean), "String": ("String", fmi2String),
}
_FMI3_TYPES = {
    "Float64": ("Float64", ctypes.c_double), "Float32": ("Float32", ctypes.c_float),
    **{f"{u}Int{n}": (f"{u}Int{n}", getattr(ctypes, f"c_{u.lower()}int{n}")) for u in ("", "U") for n in (8, 16, 32, 64)},
    "Enumeration": ("Int64", ctypes.c_int64), "Boolean": ("Boolean", ctypes.c_bool), "String": ("String", ctypes.c_char_p),
}
_TYPES = {"fmi2": _FMI2_TYPES, "fmi3": _FMI3_TYPES}
_REAL_CALL = {"fmi2": "Real", "fmi3": "Float64"}  # the fast path: written straight into the buffer


def _vr_array(vrs: Sequence[int]):
    return (fmi2ValueReference * len(vrs))(*vrs)


@dataclass(eq=False, slots=True)
class _Port:
    """Values of one FMI type passed between an instance and the shared
    buffer: every type except the Real (FMI 3.0: Float64) fast path.

    Outputs: ``where`` is the buffer slice the values go to; inputs: the
    buffer indices they are gathered from.  Strings travel through the
    buffer as ids of the simulation's string table; ``view`` is then None.
    """

    type: str  # FMI type of the call: "Integer", "Boolean", "String", "Int8", "Float32", ...
    get_call: str  # function names for messages, e.g. "fmi2GetInteger"
    set_call: str
    func: Callable  # raw C function (get for outputs, set for inputs)
    vr: object
    n: int
    vals: object  # ctypes array
    view: np.ndarray | None
    where: object  # slice (outputs) or np.ndarray of indices (inputs)
    fmi3: bool  # FMI 3.0 get/set take nValues after the values


@dataclass(eq=False, slots=True)
class _Instance:
    """Runtime data of one component (precomputed for the stepping loop)."""

    name: str
    path: Path
    info: FmuInfo
    fmu: object = None  # FMU2Slave or FMU3Slave
    log: deque = field(default_factory=lambda: deque(maxlen=_LOG_LINES))
    callbacks: object = None
    log_key: int = 0  # cosim.fmilog routing key of this instance's messages
    state: str = "new"  # new, instantiated, initialized, failed, freed
    failed_status: int | None = None
    multiple: int = 1  # step multiple of the base step
    states: list = field(default_factory=list)  # saved FMU states by depth
    fmi: str = "fmi2"  # prefix of the FMI functions: "fmi2" or "fmi3"
    errors_logged: int = 0  # messages with status Error or Fatal
    errors_seen: int = 0  # errors_logged at the last termination check
    # Real (FMI 3.0: Float64) outputs: written by the FMU straight into the buffer
    out_real_vr: object = None
    out_real_vals: object = None
    n_out_real: int = 0
    out_real_slice: slice = field(default_factory=lambda: slice(0, 0))
    out_slice: slice = field(default_factory=lambda: slice(0, 0))  # all outputs
    # Real inputs: gathered from the buffer
    in_real_vr: object = None
    in_real_vals: object = None
    in_real_view: np.ndarray | None = None
    in_real_idx: np.ndarray | None = None
    n_in_real: int = 0
    # every other type
    out_ports: list = field(default_factory=list)
    in_ports: list = field(default_factory=list)
    # raw C functions (FMI 3.0: adapted to the FMI 2.0 argument lists)
    c: object = None
    do_step: Callable | None = None
    get_real: Callable | None = None
    set_real: Callable | None = None
    get_state: Callable | None = None
    set_state: Callable | None = None
    free_state: Callable | None = None


class PortIO:
    """Mixin of :class:`~cosim.master.Simulation`: buffer layout, reading
    outputs, writing inputs, recording rows."""

    def _layout(self) -> None:
        """Assign every output a slot in the shared buffer; precompute arrays.

        Per instance its outputs are contiguous, grouped by the type of their
        get function: Real (FMI 3.0: Float64) first, then the others.
        """
        names = ["time"]
        units: dict[str, str | None] = {"time": "s"}
        slot: dict[tuple[str, str], int] = {}
        self._string_slots: list[int] = []
        for inst in self._instances:
            info = inst.info
            table, real = _TYPES[inst.fmi], _REAL_CALL[inst.fmi]
            by_call: dict[str, list[str]] = {call: [] for call, _ in table.values()}
            ctypes_of = {call: ct for call, ct in table.values()}
            for o in info.outputs:
                entry = table.get(info.variables[o].type)
                if entry is not None:
                    by_call[entry[0]].append(o)
            first = len(names)
            for call, outs in by_call.items():
                start = len(names)
                for o in outs:
                    slot[(inst.name, o)] = len(names)
                    names.append(f"{inst.name}.{o}")
                    units[names[-1]] = info.variables[o].unit
                sl = slice(start, len(names))
                vrs = [info.variables[o].value_reference for o in outs]
                if call == real:
                    inst.out_real_vr, inst.n_out_real, inst.out_real_slice = _vr_array(vrs), len(vrs), sl
                elif vrs:
                    inst.out_ports.append(self._port(inst, call, ctypes_of[call], vrs, sl))
                    if call == "String":
                        self._string_slots.extend(range(sl.start, sl.stop))
            inst.out_slice = slice(first, len(names))
        self.names = names
        self.units = units
        self._buf = np.zeros(len(names))
        for inst in self._instances:
            sl = inst.out_real_slice
            # the FMU writes its Real outputs straight into the shared buffer
            if inst.n_out_real:
                inst.out_real_vals = (fmi2Real * inst.n_out_real).from_buffer(self._buf, sl.start * 8)

        inputs: dict[str, dict[str, list[tuple[int, int]]]] = {i.name: {} for i in self._instances}
        for conn in self.system.connections:
            dst = self._by_name[conn.end_element]
            var = dst.info.variables[conn.end_connector]
            call = _TYPES[dst.fmi][var.type][0]
            inputs[dst.name].setdefault(call, []).append(
                (var.value_reference, slot[(conn.start_element, conn.start_connector)]))
        for inst in self._instances:
            table, real = _TYPES[inst.fmi], _REAL_CALL[inst.fmi]
            ctypes_of = {call: ct for call, ct in table.values()}
            for call in ctypes_of:
                pairs = inputs[inst.name].get(call, [])
                vrs = [p[0] for p in pairs]
                idx = np.array([p[1] for p in pairs], dtype=np.intp)
                if call == real:
                    vals = (fmi2Real * len(vrs))()
                    inst.in_real_vr, inst.in_real_vals, inst.in_real_idx, inst.n_in_real = (
                        _vr_array(vrs), vals, idx, len(vrs))
                    inst.in_real_view = np.ctypeslib.as_array(vals) if vrs else None
                elif vrs:
                    inst.in_ports.append(self._port(inst, call, ctypes_of[call], vrs, idx))
        n_expected = 1
        if self.stop_time is not None:
            n_expected = self.n_steps + 1
        self._rows = np.empty((max(n_expected, 16), len(names)))

    @staticmethod
    def _port(inst: _Instance, call: str, ctype, vrs: list[int], where) -> _Port:
        vals = (ctype * len(vrs))()
        view = None if call == "String" else np.ctypeslib.as_array(vals)
        return _Port(type=call, get_call=f"{inst.fmi}Get{call}", set_call=f"{inst.fmi}Set{call}", func=None,
                     vr=_vr_array(vrs), n=len(vrs), vals=vals, view=view, where=where, fmi3=inst.fmi == "fmi3")

    def _intern(self, value: bytes | None) -> int:
        """Id of a String value in the string table (added if new)."""
        value = value or b""
        i = self._string_ids.get(value)
        if i is None:
            i = self._string_ids[value] = len(self._strings)
            self._strings.append(value)
        return i

    def _read_outputs(self, inst: _Instance, t: float) -> None:
        if inst.n_out_real:
            st = inst.get_real(inst.c, inst.out_real_vr, inst.n_out_real, inst.out_real_vals)
            if st > 1:
                self._fail(inst, "fmi2GetReal", st, t)
        self._read_other_outputs(inst, t)

    def _read_other_outputs(self, inst: _Instance, t: float) -> None:
        buf = self._buf
        for p in inst.out_ports:
            st = p.func(inst.c, p.vr, p.n, p.vals, p.n) if p.fmi3 else p.func(inst.c, p.vr, p.n, p.vals)
            if st > 1:
                self._fail(inst, p.get_call, st, t)
            if p.view is not None:
                buf[p.where] = p.view
            else:
                buf[p.where] = [self._intern(v) for v in p.vals]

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
        for p in inst.in_ports:
            if p.view is None:
                strings = self._strings
                p.vals[:] = [strings[int(i)] for i in buf[p.where]]
            elif p.type == "Boolean":
                p.view[:] = buf[p.where] != 0
            else:
                p.view[:] = buf[p.where]
            st = p.func(inst.c, p.vr, p.n, p.vals, p.n) if p.fmi3 else p.func(inst.c, p.vr, p.n, p.vals)
            if st > 1:
                self._fail(inst, p.set_call, st, t)

    def _set_value(self, inst: _Instance, name: str, value) -> None:
        """Set one variable by name (parameters, hand-set inputs); raises FMICallException."""
        var = inst.info.variables[name]
        if var.type == "Enumeration" and isinstance(value, str):
            value = dict(var.items)[value]  # an item name (validated before)
        call = _TYPES[inst.fmi][var.type][0]
        conv = {"Real": float, "Integer": int, "Boolean": bool, "String": str}[var.base]
        getattr(inst.fmu, "set" + call)([var.value_reference], [conv(value)])

    def _set_parameters(self, inst: _Instance, parameters: dict) -> None:
        for name, value in parameters.items():
            var = inst.info.variables[name]
            call = f"{inst.fmi}Set{_TYPES[inst.fmi][var.type][0]}"
            try:
                self._set_value(inst, name, value)
            except FMICallException as exc:
                raise self._error(inst, call, exc.status, self.start_time,
                                  f"setting parameter '{name}' = {value!r}: {exc}") from exc

    def _check_nan(self, inst: _Instance, t: float, after: str, t_out: float | None = None) -> None:
        """Fail if a Real output of ``inst`` is NaN (after the call ``after`` at ``t``)."""
        if t_out is None:
            t_out = t + self.step_size
        values = self._buf[inst.out_slice]
        bad = [self.names[inst.out_slice.start + i].split(".", 1)[1]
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

    def _record_row(self, row: np.ndarray, t: float) -> None:
        if self._n_rows == len(self._rows):
            self._rows = np.concatenate([self._rows, np.empty_like(self._rows)])
        self._rows[self._n_rows] = row
        self._rows[self._n_rows, 0] = t
        self._n_rows += 1
