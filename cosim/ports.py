"""Instance I/O of the master: the shared output buffer, the per-type ports
and the runtime record of one component.

Every output of every component has a slot in one float64 buffer (slot 0:
time), which is also the recorded row.  Per instance its outputs are
contiguous, grouped by the type of their get function.  Values pass between
an instance and the buffer through one small :class:`_Port` per FMI type
and direction (an instance's lists ``out_ports`` and ``in_ports``, the Real
(FMI 3.0: Float64) port first); the port's ``kind`` says how they travel:

- ``REAL``: zero-copy.  An output port's value array is a ctypes array over
  its slice of the shared buffer, so the get call writes straight into the
  buffer; an input port gathers its values with ``np.take(buf, idx,
  out=view)`` into the array the set call reads;
- ``NUMBER`` (Integer, Enumeration, Float32, IntN/UIntN): copied between
  the buffer and the port's own value array (a float64 buffer holds every
  such value exactly up to 2**53);
- ``BOOLEAN``: as NUMBER, an input is true where the buffer value is not 0;
- ``STRING``: the buffer holds ids of the simulation's string table;
- ``BINARY`` (FMI 3.0): as STRING, the table holds the bytes (the port
  also has the ``sizes`` array of fmi3Get/SetBinary).

FMI 3.0 arrays: a variable of shape ``(n1, n2, ...)`` has ``n1 n2 ...``
slots, row-major, recorded as ``name[1]``, ``name[2]``, ... (2-D
``name[1,2]``; :func:`cosim.fmuinfo.element_names`) and sits in the port of
its type: a port has ``nvr`` value references and ``n`` values (``n >
nvr`` when it holds an array); a connection joins arrays of equal shape
element by element.  Outputs the master cannot record (clocks, clocked
variables) have no slot and no port.

:meth:`PortIO._read_outputs` and :meth:`PortIO._write_inputs` run an
instance's ports (every path but the hot loop of
:meth:`cosim.schemes.Schemes.step`, which runs the REAL ports inline).
Every port's C function takes the FMI 2.0 argument list
``(c, vr, n, values)``; FMI 3.0 functions are adapted when loaded
(:mod:`cosim.instances`): ``(c, vr, nvr, values, n)``, Binary
``(c, vr, nvr, sizes, values, n)``.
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
from fmpy.fmi3 import fmi3Binary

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
    "Binary": ("Binary", fmi3Binary),
}
_TYPES = {"fmi2": _FMI2_TYPES, "fmi3": _FMI3_TYPES}
_REAL_CALL = {"fmi2": "Real", "fmi3": "Float64"}  # zero-copy: the REAL port kind

#: how a port's values travel between its value array and the buffer (see the module docstring)
REAL, NUMBER, BOOLEAN, STRING, BINARY = range(5)
_KINDS = {"String": STRING, "Binary": BINARY, "Boolean": BOOLEAN}


def _vr_array(vrs: Sequence[int]):
    return (fmi2ValueReference * len(vrs))(*vrs)


@dataclass(eq=False, slots=True)
class _Port:
    """Values of one FMI type passed between an instance and the shared
    buffer, one direction (see the module docstring).

    Outputs: ``where`` is the buffer slice the values go to; inputs: the
    buffer indices they are gathered from.  ``view`` is the numpy array over
    ``vals`` (None for strings and binaries).  ``n`` is the number of
    values (of slots), ``nvr`` the number of value references: equal but
    for a port that holds an FMI 3.0 array (``n > nvr``).
    """

    kind: int  # REAL, NUMBER, BOOLEAN, STRING or BINARY
    type: str  # FMI type of the call: "Real", "Float64", "Integer", "Boolean", "String", "Int8", ...
    get_call: str  # function names for messages, e.g. "fmi2GetInteger"
    set_call: str
    func: Callable | None  # C function (get for outputs, set for inputs), FMI 2.0 argument list
    vr: object
    n: int
    vals: object  # ctypes array (REAL outputs: over the shared buffer)
    view: np.ndarray | None
    where: object  # slice (outputs) or np.ndarray of indices (inputs)
    nvr: int = 0  # value references in vr (n: values)
    sizes: object = None  # BINARY: the ctypes size_t array of the value sizes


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
    out_slice: slice = field(default_factory=lambda: slice(0, 0))  # all outputs in the buffer
    # one _Port per FMI type and direction, the Real (FMI 3.0: Float64) port first
    out_ports: list = field(default_factory=list)
    in_ports: list = field(default_factory=list)
    # raw C functions (FMI 3.0: adapted to the FMI 2.0 argument lists)
    c: object = None
    do_step: Callable | None = None
    get_state: Callable | None = None
    set_state: Callable | None = None
    free_state: Callable | None = None
    interface: str = "cs"  # "cs" Co-Simulation, "me" Model Exchange (integrated by the master)
    me: object = None  # cosim.me.MeComponent of an ME instance


def real_output_slots(instances: Sequence[_Instance]) -> np.ndarray:
    """Buffer slots of the Real (FMI 3.0: Float64) outputs of ``instances``, in their order."""
    idx = [i for inst in instances for p in inst.out_ports if p.kind == REAL
           for i in range(p.where.start, p.where.stop)]
    return np.array(idx, dtype=np.intp)


class PortIO:
    """Mixin of :class:`~cosim.master.Simulation`: buffer layout, reading
    outputs, writing inputs, recording rows."""

    def _layout(self) -> None:
        """Assign every output a slot in the shared buffer (an FMI 3.0 array one per
        element); make the ports.

        Per instance its outputs are contiguous, grouped by the type of their
        get function: Real (FMI 3.0: Float64) first, then the others; each
        group with variables is one port.  Outputs the master cannot record
        (:attr:`~cosim.fmuinfo.VariableInfo.unsupported`) get no slot.
        """
        names = ["time"]
        units: dict[str, str | None] = {"time": "s"}
        slot: dict[tuple[str, str], int] = {}  # (component, output) -> its first slot
        self._string_slots: list[int] = []
        self._binary_slots: list[int] = []
        for inst in self._instances:
            info = inst.info
            table = _TYPES[inst.fmi]
            by_call: dict[str, list[str]] = {call: [] for call, _ in table.values()}
            ctypes_of = {call: ct for call, ct in table.values()}
            for o in info.outputs:
                var = info.variables[o]
                entry = table.get(var.type)
                if entry is not None and var.unsupported is None:
                    by_call[entry[0]].append(o)
            first = len(names)
            for call, outs in by_call.items():
                start = len(names)
                for o in outs:
                    var = info.variables[o]
                    slot[(inst.name, o)] = len(names)
                    for element in var.element_names:
                        names.append(f"{inst.name}.{element}")
                        units[names[-1]] = var.unit
                sl = slice(start, len(names))
                vrs = [info.variables[o].value_reference for o in outs]
                if vrs:
                    inst.out_ports.append(self._port(inst, call, ctypes_of[call], vrs, sl, sl.stop - sl.start))
                    if call == "String":
                        self._string_slots.extend(range(sl.start, sl.stop))
                    elif call == "Binary":
                        self._binary_slots.extend(range(sl.start, sl.stop))
            inst.out_slice = slice(first, len(names))
        self.names = names
        self.units = units
        self._buf = np.zeros(len(names))
        for inst in self._instances:
            for p in inst.out_ports:
                if p.kind == REAL:  # the FMU writes these outputs straight into the shared buffer
                    p.vals = (fmi2Real * p.n).from_buffer(self._buf, p.where.start * 8)
                    p.view = np.ctypeslib.as_array(p.vals)
        self._input_ports(slot)
        n_expected = 1
        if self.stop_time is not None:
            n_expected = self.n_steps + 1
        self._rows = np.empty((max(n_expected, 16), len(names)))

    def _input_ports(self, slot: dict[tuple[str, str], int]) -> None:
        """One input port per FMI type of every instance with connected inputs, gathering
        each input's values (an array: element by element) from its source's slots."""
        inputs: dict[str, dict[str, list[tuple[int, int, int]]]] = {i.name: {} for i in self._instances}
        for conn in self.system.connections:
            dst = self._by_name[conn.end_element]
            var = dst.info.variables[conn.end_connector]
            call = _TYPES[dst.fmi][var.type][0]
            inputs[dst.name].setdefault(call, []).append(
                (var.value_reference, slot[(conn.start_element, conn.start_connector)], var.size))
        for inst in self._instances:
            ctypes_of = {call: ct for call, ct in _TYPES[inst.fmi].values()}
            for call in ctypes_of:
                pairs = inputs[inst.name].get(call, [])
                if pairs:
                    idx = np.array([s for _, first, size in pairs for s in range(first, first + size)], dtype=np.intp)
                    inst.in_ports.append(self._port(inst, call, ctypes_of[call], [p[0] for p in pairs], idx, len(idx)))

    @staticmethod
    def _port(inst: _Instance, call: str, ctype, vrs: list[int], where, n: int) -> _Port:
        """A port of type ``call`` with the value references ``vrs`` and ``n`` values
        (_layout puts a REAL output's value array over the buffer)."""
        kind = REAL if call == _REAL_CALL[inst.fmi] else _KINDS.get(call, NUMBER)
        vals = (ctype * n)()
        view = None if kind in (STRING, BINARY) else np.ctypeslib.as_array(vals)
        return _Port(kind=kind, type=call, get_call=f"{inst.fmi}Get{call}", set_call=f"{inst.fmi}Set{call}",
                     func=None, vr=_vr_array(vrs), n=n, vals=vals, view=view, where=where, nvr=len(vrs),
                     sizes=(ctypes.c_size_t * n)() if kind == BINARY else None)

    def _typed_rows(self, data: np.ndarray) -> np.ndarray:
        """The recorded rows ``data`` (float64 fields named as :attr:`names`) with the
        String columns as ``str`` and the Binary columns as ``bytes`` (object fields;
        the buffer holds ids of the string table); ``data`` itself when there are none."""
        if not (self._string_slots or self._binary_slots):
            return data
        strings = [v.decode("utf-8", "replace") for v in self._strings]
        table = {self.names[i]: strings for i in self._string_slots}
        table.update({self.names[i]: self._strings for i in self._binary_slots})
        typed = np.empty(len(data), dtype=[(name, object if name in table else np.float64) for name in self.names])
        for name in self.names:
            values = table.get(name)
            typed[name] = data[name] if values is None else [values[int(i)] for i in data[name]]
        return typed

    def _value_at(self, i: int) -> float | str | bytes:
        """The latest value of buffer slot ``i``: a float, a String's str, a Binary's bytes."""
        if i in self._binary_slots:
            return self._strings[int(self._buf[i])]
        if i in self._string_slots:
            return self._strings[int(self._buf[i])].decode("utf-8", "replace")
        return float(self._buf[i])

    def _intern(self, value: bytes | None) -> int:
        """Id of a String value in the string table (added if new)."""
        value = value or b""
        i = self._string_ids.get(value)
        if i is None:
            i = self._string_ids[value] = len(self._strings)
            self._strings.append(value)
        return i

    def _read_outputs(self, inst: _Instance, t: float) -> None:
        """Every output port of ``inst``: get call, values into the buffer."""
        for p in inst.out_ports:
            self._get_marked(inst, p, t)

    def _write_inputs(self, inst: _Instance, t: float) -> None:
        """Every input port of ``inst``: values from the buffer, set call."""
        for p in inst.in_ports:
            self._put_marked(inst, p, t)

    def _get_marked(self, inst: _Instance, p: _Port, t: float) -> None:
        """:meth:`_get_port`, the call marked for the watchdog first (every path but the hot loop)."""
        if self._watchdog is not None:
            self._mark(inst, p.get_call, t)
        self._get_port(inst, p, t)

    def _put_marked(self, inst: _Instance, p: _Port, t: float) -> None:
        """:meth:`_put_port`, the call marked for the watchdog first (every path but the hot loop)."""
        if self._watchdog is not None:
            self._mark(inst, p.set_call, t)
        self._put_port(inst, p, t)

    def _get_port(self, inst: _Instance, p: _Port, t: float) -> None:
        st = p.func(inst.c, p.vr, p.n, p.vals)
        if st > 1:
            self._fail(inst, p.get_call, st, t)
        kind = p.kind
        if kind == REAL:
            return  # already in the buffer
        if kind == STRING:
            self._buf[p.where] = [self._intern(v) for v in p.vals]
        elif kind == BINARY:
            self._buf[p.where] = [self._intern(ctypes.string_at(v, size) if v else b"")
                                  for v, size in zip(p.vals, p.sizes)]
        else:
            self._buf[p.where] = p.view

    def _put_port(self, inst: _Instance, p: _Port, t: float) -> None:
        kind = p.kind
        buf = self._buf
        if kind == REAL:
            np.take(buf, p.where, out=p.view)
        elif kind == STRING:
            strings = self._strings
            p.vals[:] = [strings[int(i)] for i in buf[p.where]]
        elif kind == BINARY:  # buffers valid during the call (the FMU copies the values)
            values = [self._strings[int(i)] for i in buf[p.where]]
            kept = [(ctypes.c_uint8 * len(v)).from_buffer_copy(v) for v in values]
            p.vals[:] = [ctypes.cast(b, fmi3Binary) for b in kept]
            p.sizes[:] = [len(v) for v in values]
        elif kind == BOOLEAN:
            p.view[:] = buf[p.where] != 0
        else:
            p.view[:] = buf[p.where]
        st = p.func(inst.c, p.vr, p.n, p.vals)
        if st > 1:
            self._fail(inst, p.set_call, st, t)

    def _set_value(self, inst: _Instance, name: str, value) -> None:
        """Set one variable by name (parameters, hand-set inputs); raises FMICallException."""
        var = inst.info.variables[name]
        if var.type == "Enumeration" and isinstance(value, str):
            value = dict(var.items)[value]  # an item name (validated before)
        call = _TYPES[inst.fmi][var.type][0]
        conv = {"Real": float, "Integer": int, "Boolean": bool, "String": str, "Binary": bytes}[var.base]
        values = [conv(v) for v in value] if var.shape else [conv(value)]  # an array: every element
        getattr(inst.fmu, "set" + call)([var.value_reference], values)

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
        if inst.me is not None and after == "fmi2DoStep":
            after = "the Model Exchange integration (CVode)"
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
