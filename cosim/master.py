"""The co-simulation master: fixed-step Gauss-Seidel or Jacobi over FMI 2.0
and FMI 3.0 co-simulation FMUs loaded with fmpy's :class:`~fmpy.fmi2.FMU2Slave`
and :class:`~fmpy.fmi3.FMU3Slave` (FMI 3.0: no event mode, no early return;
scalar variables only; an FMI 3.0 instance's functions are adapted to the
FMI 2.0 argument lists, so the stepping loop is the same for both).

Types: Real (Float64) outputs go straight into the shared buffer; Integer,
Enumeration, Boolean, Float32, IntN/UIntN and String through small per-type
ports; String values travel as ids of a string table and are recorded as
``str`` (Result fields of dtype object).

Requested termination (DESIGN section 9): FMI 2.0 fmi2DoStep returning
fmi2Discard with fmi2GetBooleanStatus(fmi2Terminated) true (pythonfmu
answers so after every discard: its do_step returned False), or FMI 3.0
fmi3DoStep setting terminateSimulation, ends the run at that communication
point (the last completed one; with FMI 3.0 fmi3OK the step is kept) with
every row and ``Result.termination``; not a failure.  A discard that came
with an fmi2Error message stays a failure; with ``on_discard="retry"`` an
FMI 2.0 discard is a step rejection.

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
direct-feedthrough connections is an algebraic loop and is refused, unless
it exists only through undeclared dependencies (an output without a
``dependencies`` attribute depends on every input; pythonfmu declares none):
then it is iterated as with ``algebraic_loops="iterate"``, with one
:class:`~cosim.errors.UndeclaredDependencyWarning` naming its components.

Options (all selectable from :func:`cosim.simulate` and the CLI)
----------------------------------------------------------------
*Multi-rate*: a component with ``step_multiple = m`` steps only at the
communication points ``t0 + j m h`` with step ``m h``; its inputs are set
only then (held over its step) and its outputs become visible to the others
at the end of its step.  The others see its previous outputs until then.

*Algebraic loops* (``algebraic_loops="iterate"``): the loop groups (strongly
connected components of the direct-feedthrough connections) are iterated at
every communication point, after the loop's members have stepped: plain
fixed-point (Gauss-Seidel) sweeps, setting each member's inputs and reading
its outputs, until every loop output changes by at most
``loop_tolerance * (1 + |y|)``, at most ``loop_max_iterations`` sweeps, else
:class:`~cosim.errors.AlgebraicLoopError`.  Converges when the loop gain is
below one.

*Step rejection* (``on_discard="retry"``): before every macro step every
FMU's state is saved (fmi2GetFMUstate); when an FMU returns fmi2Discard all
are restored and the step is taken as two halves, recursively, at most
``max_halvings`` times.  Rows stay on the grid ``t0 + k h``; where it
happened is in ``Result.rejections``.

*Error control* (``step_control=StepControl(atol, rtol)``): step doubling.
Each step H is taken once whole and, after restoring every FMU, as two
halves; the scaled difference of the Real outputs
``max |y2 - y1| / (atol + rtol max(|y1|, |y2|))`` must be <= 1, else the step
is rejected and halved.  Steps are ``h 2**j`` (j from ``-max_halvings`` to
``max_doublings``) on the dyadic grid ``t0 + n h / 2**max_halvings``; both
half-step rows are recorded.

Cost per macro step is kept close to a hand-written fmpy loop: all value
references and value arrays are precomputed ctypes arrays, outputs are read
with one ``fmi2GetReal`` per component straight into a shared numpy buffer
(which is also the recorded row), inputs are gathered from that buffer with
precomputed indices, and the C functions are called without fmpy's
per-call wrapper.
"""
from __future__ import annotations

import ctypes
import math
import sys
import time as _time
import warnings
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
    fmi2String,
    fmi2Terminated,
    fmi2ValueReference,
)
from fmpy.fmi3 import FMU3Slave

from .errors import (AlgebraicLoopError, FmuCallError, SystemValidationError, UnconnectedInputWarning,
                     UndeclaredDependencyWarning)
from .fmilog import make_callbacks, release
from .fmuinfo import FmuInfo, extracted_dir, fmu_info
from .graph import algebraic_loops as _loops, stepping_order, undeclared_only_loops
from .results import Result, StepRejection, Termination
from .system import System
from .validation import check_system, unconnected_inputs
from .watchdog import CallTimeout, Watchdog

__all__ = ["Simulation", "StepControl", "ALGORITHMS", "LOOP_MODES", "DISCARD_MODES", "stepping_order"]

ALGORITHMS = ("gauss-seidel", "jacobi")
#: ``algebraic_loops`` values: "auto" = Gauss-Seidel refuses a loop through
#: declared feedthrough and iterates one that exists only through undeclared
#: dependencies, Jacobi breaks it by one step of delay (as libcosim); "refuse" = both refuse;
#: "iterate" = both iterate it to a fixed point at every communication point.
LOOP_MODES = ("auto", "refuse", "iterate")
#: ``on_discard`` values: "fail" stops the run; "retry" restores every FMU
#: and retries the step as two halves (recursively).
DISCARD_MODES = ("fail", "retry")
_STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]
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
# FMI 2.0 function names used in messages -> their FMI 3.0 names
_FMI3_NAMES = {"GetReal": "GetFloat64", "SetReal": "SetFloat64", "GetFMUstate": "GetFMUState",
               "SetFMUstate": "SetFMUState", "FreeFMUstate": "FreeFMUState",
               "Instantiate": "InstantiateCoSimulation", "SetupExperiment": "EnterInitializationMode"}
_ABANDONED: list = []  # FMI 3.0 slaves left allocated after fmi3Fatal: keep their log callbacks alive


def _status_name(status: int | None, prefix: str = "fmi2") -> str:
    if status is None:
        return "no status"
    return f"{prefix}{_STATUS[status]}" if 0 <= status < len(_STATUS) else f"illegal status {status}"


# ----------------------------------------------------------------------------- runtime


def _undeclared_message(label: str, loops: list[list[str]]) -> str:
    shown = "; ".join(" -> ".join(g + g[:1]) for g in loops)
    many = len(loops) > 1
    return (f"{label}: the loop{'s' if many else ''} {shown} exist{'' if many else 's'} only through undeclared "
            "output dependencies (an output without a 'dependencies' attribute depends on every input by the "
            "FMI standard, and pythonfmu declares none): Gauss-Seidel iterates "
            f"{'them' if many else 'it'} to a fixed point at every communication point (one sweep when there "
            "is no real feedthrough); declare the dependencies (ModelStructure/Outputs) to avoid this")


def _dedupe_sys_path() -> None:
    """pythonfmu inserts the FMU's resources folder into ``sys.path`` at every
    fmi2Instantiate (1,000 runs: 1,000 entries, and every import scans them
    all): keep the first occurrence of each entry."""
    seen: set[str] = set()
    if len(sys.path) != len(set(sys.path)):
        sys.path[:] = [p for p in sys.path if not (p in seen or seen.add(p))]


def _vr_array(vrs: Sequence[int]):
    return (fmi2ValueReference * len(vrs))(*vrs)


@dataclass(frozen=True)
class StepControl:
    """Error-controlled step size by step doubling (see module docstring).

    Parameters
    ----------
    atol, rtol : float
        Absolute and relative tolerance on every Real output.
    max_halvings : int
        Smallest step ``h / 2**max_halvings``.
    max_doublings : int
        Largest step ``h * 2**max_doublings``.
    """

    atol: float = 1e-6
    rtol: float = 1e-6
    max_halvings: int = 10
    max_doublings: int = 0

    def __post_init__(self) -> None:
        if not (self.atol >= 0 and self.rtol >= 0 and self.atol + self.rtol > 0):
            raise ValueError(f"StepControl needs atol, rtol >= 0 and not both 0, not {self.atol!r}, {self.rtol!r}")
        if self.max_halvings < 1 or self.max_doublings < 0:
            raise ValueError("StepControl needs max_halvings >= 1 and max_doublings >= 0")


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


class _Terminated(Exception):
    """Internal: a component asked to end the simulation (see Simulation.termination)."""

    def __init__(self, inst: _Instance, t: float, how: str):
        super().__init__(inst.name)
        self.inst, self.t, self.how = inst, t, how


class Simulation:
    """A fixed-step co-simulation run of a :class:`~cosim.system.System`.

    Parameters
    ----------
    system : System
    start_time, stop_time, step : float, optional
        Override the system's experiment.  ``stop_time`` may stay None
        for manual stepping; :meth:`run` needs it.
    algorithm : {"gauss-seidel", "jacobi"}
    algebraic_loops : {"auto", "refuse", "iterate"}
        See :data:`LOOP_MODES`.
    loop_tolerance : float
        Converged when every loop output changes by at most
        ``loop_tolerance * (1 + |y|)`` in a sweep.
    loop_max_iterations : int
    on_discard : {"fail", "retry"}
        See :data:`DISCARD_MODES`; "retry" needs FMUs with
        ``canGetAndSetFMUstate``.
    max_halvings : int
        Bound on the recursive halving of a discarded step.
    step_control : StepControl, optional
        Error-controlled step size by step doubling (:meth:`run` only).
    call_timeout : float, optional
        Seconds an FMI call may take before the run is stopped
        (see :mod:`cosim.watchdog`); None (default): no limit.
    validate : bool
        Check the system first (default True) and raise
        :class:`SystemValidationError` listing every problem.
        Unconnected inputs give an :class:`UnconnectedInputWarning` each.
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
        algebraic_loops: str = "auto",
        loop_tolerance: float = 1e-12,
        loop_max_iterations: int = 100,
        on_discard: str = "fail",
        max_halvings: int = 8,
        step_control: StepControl | None = None,
        call_timeout: float | None = None,
        validate: bool = True,
        logging_on: bool = True,
    ):
        if algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {ALGORITHMS}, not {algorithm!r}")
        if algebraic_loops not in LOOP_MODES:
            raise ValueError(f"algebraic_loops must be one of {LOOP_MODES}, not {algebraic_loops!r}")
        if on_discard not in DISCARD_MODES:
            raise ValueError(f"on_discard must be one of {DISCARD_MODES}, not {on_discard!r}")
        if call_timeout is not None and not call_timeout > 0:
            raise ValueError(f"call_timeout must be positive, not {call_timeout!r}")
        self.system = system
        self.algorithm = algorithm
        self.algebraic_loops = algebraic_loops
        self.loop_tolerance = float(loop_tolerance)
        self.loop_max_iterations = int(loop_max_iterations)
        self.on_discard = on_discard
        self.max_halvings = int(max_halvings)
        self.step_control = step_control
        self.call_timeout = call_timeout
        self.start_time = float(system.start_time if start_time is None else start_time)
        st = system.stop_time if stop_time is None else stop_time
        self.stop_time = None if st is None else float(st)
        h = system.step_size if step is None else step
        if validate:
            check_system(system, start_time=self.start_time, stop_time=self.stop_time if self.stop_time is not None else self.start_time, step=h)
            for msg in unconnected_inputs(system):
                warnings.warn(msg, UnconnectedInputWarning, stacklevel=2)
        if h is None:
            raise SystemValidationError([f"{system.label}: no step size"])
        self.step_size = float(h)
        self.logging_on = logging_on

        self._instances = [
            _Instance(c.name, system.resolve(c), fmu_info(system.resolve(c)), multiple=int(c.step_multiple))
            for c in system.components
        ]
        for inst in self._instances:
            inst.fmi = f"fmi{inst.info.fmi_major}"
        self._by_name = {i.name: i for i in self._instances}
        infos = {i.name: i.info for i in self._instances}
        names = [i.name for i in self._instances]
        refuse = algebraic_loops == "refuse" or (algebraic_loops == "auto" and algorithm == "gauss-seidel")
        groups = _loops(names, infos, system.connections)
        #: loops that exist only through undeclared output dependencies, iterated in "auto"
        self.undeclared_loops: list[list[str]] = []
        if algorithm == "gauss-seidel" and algebraic_loops == "auto" and groups:
            undeclared = undeclared_only_loops(names, infos, system.connections)
            # raises, naming a loop through declared feedthrough, if there is one
            order = stepping_order(names, infos, system.connections, label=system.label, declared_only=True)
            self.undeclared_loops = undeclared
            warnings.warn(_undeclared_message(system.label, undeclared), UndeclaredDependencyWarning, stacklevel=2)
        elif algorithm == "gauss-seidel":
            order = stepping_order(names, infos, system.connections, label=system.label, refuse_loops=refuse)
        else:
            if refuse and groups:
                stepping_order(names, infos, system.connections, label=system.label)  # raises, naming the loop
            order = names
        self.order: list[str] = order
        self._ordered = [self._by_name[n] for n in order]
        #: algebraic loop groups iterated at every communication point
        self.loops: list[list[str]] = groups if algebraic_loops == "iterate" else self.undeclared_loops
        self._multirate = any(i.multiple != 1 for i in self._instances)
        if self._multirate and (on_discard == "retry" or step_control is not None):
            raise ValueError("step rejection and error control are not supported with multi-rate components "
                             f"({', '.join(f'{i.name}: {i.multiple}' for i in self._instances if i.multiple != 1)})")
        if self._multirate and self.loops:
            raise ValueError("algebraic loop iteration is not supported with multi-rate components")
        if on_discard == "retry" or step_control is not None:
            cannot = [i.name for i in self._instances if not i.info.model_description.coSimulation.canGetAndSetFMUstate]
            if cannot:
                raise ValueError(f"{system.label}: step rejection needs fmi2GetFMUstate/fmi2SetFMUstate, "
                                 f"which component{'s' if len(cannot) > 1 else ''} {', '.join(cannot)} cannot do")
        #: the plain fixed-step loop applies (fastest path)
        self._plain = not (self._multirate or self.loops or on_discard == "retry"
                           or step_control is not None or call_timeout is not None)
        #: fmi2DoStep's noSetFMUStatePriorToCurrentPoint: step doubling restores
        #: every FMU to t after the second half step from t + H/2, so it must
        #: promise nothing (discard retries only restore to a step's own start)
        self._no_set_prior = 0 if step_control is not None else 1
        self._strings: list[bytes] = [b""]  # String values in the buffer are ids into this table
        self._string_ids: dict[bytes, int] = {b"": 0}
        self._layout()
        self._k = 0
        #: set when a component asked to end the simulation (see :class:`~cosim.results.Termination`)
        self.termination: Termination | None = None
        self._term_request: tuple | None = None  # (instance, t, status) from an FMI 3.0 doStep
        self._n_rows = 0
        self._initialized = False
        self._closed = False
        self._wall = 0.0
        self._hot_cache: list[tuple] | None = None
        self._watchdog: Watchdog | None = None
        self._rejections: list[StepRejection] = []
        self._saved_buf: list = []
        self._loop_idx = {tuple(g): self._loop_slots(g) for g in self.loops}
        self._last_in_loop = {g[-1] if algorithm == "jacobi" else max(g, key=order.index): g for g in self.loops}

    # ------------------------------------------------------------------ layout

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
            if status >= 3:
                inst.errors_logged += 1

        return sink

    def _load(self, inst: _Instance) -> None:
        md = inst.info.model_description
        fmi3 = inst.fmi == "fmi3"
        try:
            fmu = (FMU3Slave if fmi3 else FMU2Slave)(
                guid=md.guid,
                unzipDirectory=str(extracted_dir(inst.path)),
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=inst.name,
            )
        except Exception as exc:  # fmpy raises plain Exception for a missing/unloadable library
            raise self._error(inst, "load shared library", None, self.start_time, str(exc)) from exc
        sink = self._make_sink(inst)
        inst.fmu = fmu
        try:
            if fmi3:
                def log_message(env, status, category, message, _sink=sink, _name=inst.name):
                    _sink(int(status), _name, (category or b"").decode("utf-8", "replace"),
                          (message or b"").decode("utf-8", "replace"))

                # no event mode, no early return: plain fixed communication steps
                fmu.instantiate(visible=False, loggingOn=self.logging_on, eventModeUsed=False,
                                earlyReturnAllowed=False, logMessage=log_message)
            else:
                # one process-wide logger routes messages by instance (see cosim.fmilog)
                cb, inst.log_key = make_callbacks(sink)
                inst.callbacks = cb
                fmu.instantiate(callbacks=cb, loggingOn=self.logging_on)
        except FMICallException as exc:
            raise self._error(inst, exc.function, exc.status, self.start_time, str(exc)) from exc
        except Exception as exc:  # fmpy: "Failed to instantiate model"
            inst.state = "loaded"
            raise self._error(inst, f"{inst.fmi}Instantiate", None, self.start_time, str(exc)) from exc
        inst.state = "instantiated"
        _dedupe_sys_path()
        f = fmu._functions
        inst.c = fmu.component
        if fmi3:
            get64, set64 = f["fmi3GetFloat64"], f["fmi3SetFloat64"]
            inst.get_real = lambda c, vr, n, v: get64(c, vr, n, v, n)
            inst.set_real = lambda c, vr, n, v: set64(c, vr, n, v, n)
            inst.do_step = self._fmi3_do_step(inst, f["fmi3DoStep"])
            inst.get_state, inst.set_state, inst.free_state = fmu.getFMUState, fmu.setFMUState, fmu.freeFMUState
        else:
            inst.do_step = f["fmi2DoStep"]
            inst.get_real, inst.set_real = f["fmi2GetReal"], f["fmi2SetReal"]
            inst.get_state, inst.set_state, inst.free_state = fmu.getFMUstate, fmu.setFMUstate, fmu.freeFMUstate
        for port in inst.out_ports:
            port.func = f[port.get_call]
        for port in inst.in_ports:
            port.func = f[port.set_call]

    def _fmi3_do_step(self, inst: _Instance, f: Callable) -> Callable:
        """fmi3DoStep with the argument list of fmi2DoStep; a terminateSimulation
        request is noted in ``self._term_request``."""
        event, term, early, last = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()
        pe, pt, pr, pl = ctypes.pointer(event), ctypes.pointer(term), ctypes.pointer(early), ctypes.pointer(last)

        def do_step(c, t, h, no_set_prior):
            term.value = False  # an FMU that does not write the flag asks nothing
            st = f(c, t, h, no_set_prior, pe, pt, pr, pl)
            if term.value and self._term_request is None:
                self._term_request = (inst, t, st)
            return st

        return do_step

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

    # ------------------------------------------------------------------ errors

    def _error(self, inst: _Instance, call: str, status: int | None, t: float, reason: str) -> FmuCallError:
        inst.failed_status = status
        if inst.fmi == "fmi3" and call.startswith("fmi2"):
            call = "fmi3" + _FMI3_NAMES.get(call[4:], call[4:])
        return FmuCallError(
            component=inst.name, fmu=inst.path, call=call, time=t, status=status,
            reason=reason, log=list(inst.log),
        )

    def _fail(self, inst: _Instance, call: str, status: int | None, t: float, reason: str | None = None):
        """Build the error, shut every instance down, attach the partial result, raise."""
        if reason is None:
            reason = f"returned {_status_name(status, inst.fmi)}"
        wd = self._watchdog
        if wd is not None and wd.fired is not None:
            name, call, t, waited = wd.fired
            inst = self._by_name[name]
            reason = (f"did not return within the call timeout of {wd.timeout:g} s "
                      f"(interrupted after {waited:.3g} s; then {reason})")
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

    # ------------------------------------------------------------------ public API

    @property
    def time(self) -> float:
        """Current communication point ``t0 + k h``."""
        return self.start_time + self._k * self.step_size

    @property
    def steps_taken(self) -> int:
        return self._k

    # ------------------------------------------------------------------ generic stepping

    def _mark(self, inst: _Instance, call: str, t: float) -> None:
        """Tell the watchdog which call starts (no-op without a call timeout)."""
        wd = self._watchdog
        if wd is not None:
            cur = wd.current
            cur[0], cur[1], cur[2] = inst.name, call, t
            wd.count[0] += 1

    def _timed_out(self, t: float):
        """A CallTimeout reached the master's own code: fail on the marked call."""
        wd = self._watchdog
        name, call, tc, _ = wd.fired if wd.fired is not None else (*wd.current, 0.0)
        self._fail(self._by_name[name], call, None, tc, "interrupted")

    def _loop_slots(self, group: Sequence[str]) -> np.ndarray:
        idx: list[int] = []
        for n in group:
            sl = self._by_name[n].out_real_slice
            idx.extend(range(sl.start, sl.stop))
        return np.array(idx, dtype=np.intp)

    def _put(self, inst: _Instance, t: float) -> None:
        if self._watchdog is not None:
            self._mark(inst, "fmi2SetReal", t)
        self._write_inputs(inst, t)

    def _get(self, inst: _Instance, t: float) -> None:
        if self._watchdog is not None:
            self._mark(inst, "fmi2GetReal", t)
        self._read_outputs(inst, t)

    def _do(self, inst: _Instance, t: float, h: float) -> bool:
        """fmi2DoStep; False for a fmi2Discard the caller handles, else fails
        (or ends the run if the FMU asked for it)."""
        if self._watchdog is not None:
            self._mark(inst, "fmi2DoStep", t)
        st = inst.do_step(inst.c, t, h, self._no_set_prior)
        if st > 1:
            if st == 2 and self._watchdog_quiet():
                # FMI 2.0 with on_discard="retry": every discard is a step
                # rejection (pythonfmu reports fmi2Terminated after every discard)
                if inst.fmi == "fmi3" or not self._handles_discard:
                    how = self._termination_asked(inst)
                    if how is not None:
                        raise _Terminated(inst, t, how)
                if self._handles_discard:
                    return False
            self._fail(inst, "fmi2DoStep", st, t)
        return True

    def _step_failed(self, inst: _Instance, st: int, t: float) -> None:
        """doStep returned fmi2Discard or worse: end the run if the FMU asked to, else fail."""
        if st == 2 and self._watchdog_quiet():
            how = self._termination_asked(inst)
            if how is not None:
                raise _Terminated(inst, t, how)
        self._fail(inst, "fmi2DoStep", st, t)

    def _termination_asked(self, inst: _Instance) -> str | None:
        """After a doStep that returned Discard: how the FMU asked to end the
        simulation (FMI 2.0 fmi2Terminated, FMI 3.0 terminateSimulation), or None.

        FMI 2.0: pythonfmu answers fmi2Terminated = true after every discard
        (its do_step returned False), as fmpy reads it too; a discard that
        came with a message of status fmi2Error (since the last check) is a
        failure all the same."""
        if inst.fmi == "fmi3":
            req = self._term_request
            if req is not None and req[0] is inst:
                return "fmi3DoStep returned fmi3Discard with terminateSimulation"
            return None
        fresh_errors = inst.errors_logged != inst.errors_seen
        inst.errors_seen = inst.errors_logged
        if fresh_errors:  # a discard with an error message is a failure, not a request
            return None
        flag = fmi2Boolean(0)
        try:
            st = inst.fmu.fmi2GetBooleanStatus(inst.c, fmi2Terminated, ctypes.byref(flag))
        except FMICallException:
            return None
        if st <= 1 and flag.value:
            return "fmi2DoStep returned fmi2Discard and fmi2GetBooleanStatus(fmi2Terminated) is true"
        return None

    def _terminated(self, end: _Terminated) -> None:
        """A component asked to end the simulation: the run ends at the last
        communication point reached (every row kept)."""
        self.termination = Termination(component=end.inst.name, time=end.t, reason=end.how)
        end.inst.log.append(f"[master] {self.termination.message}")

    def _watchdog_quiet(self) -> bool:
        return self._watchdog is None or self._watchdog.fired is None

    @property
    def _handles_discard(self) -> bool:
        return self.on_discard == "retry" or self.step_control is not None

    def _iterate_loop(self, group: Sequence[str], t: float) -> int:
        """Fixed-point sweeps over one algebraic loop at time t; returns sweeps."""
        idx = self._loop_idx[tuple(group)]
        members = [self._by_name[n] for n in group]
        buf = self._buf
        tol = self.loop_tolerance
        change = math.inf
        for sweep in range(1, self.loop_max_iterations + 1):
            before = buf[idx]  # fancy indexing: a copy
            for inst in members:
                self._put(inst, t)
                self._get(inst, t)
            after = buf[idx]
            scaled = np.abs(after - before) / (1.0 + np.abs(after))
            change = float(np.max(scaled, initial=0.0)) / tol if tol > 0 else (0.0 if np.all(scaled == 0) else math.inf)
            if change <= 1.0:
                return sweep
        err = AlgebraicLoopError(label=self.system.label, loop=group, time=t,
                                 iterations=self.loop_max_iterations, residual=change)
        err.result = self._make_result(complete=False)
        self.close()
        raise err

    def _attempt(self, t: float, h: float) -> _Instance | None:
        """One single-rate step from t to t+h; the component that discarded, or None."""
        if self.algorithm == "jacobi":
            for inst in self._ordered:
                self._put(inst, t)
            for inst in self._ordered:
                if not self._do(inst, t, h):
                    return inst
            for inst in self._ordered:
                self._get(inst, t)
            for g in self.loops:
                self._iterate_loop(g, t + h)
        else:
            last = self._last_in_loop
            for inst in self._ordered:
                self._put(inst, t)
                if not self._do(inst, t, h):
                    return inst
                self._get(inst, t)
                if inst.name in last:
                    self._iterate_loop(last[inst.name], t + h)
        s = np.add.reduce(self._buf)
        if s != s:
            for inst in self._ordered:
                self._check_nan(inst, t, "fmi2DoStep", t + h)
        return None

    def _multirate_step(self, k: int) -> None:
        """Macro step k -> k+1 with per-component step multiples."""
        h = self.step_size
        t = self.start_time + k * h
        ordered = self._ordered
        if self.algorithm == "jacobi":
            active = [i for i in ordered if k % i.multiple == 0]
            for inst in active:
                self._put(inst, t)
            for inst in active:
                self._do(inst, t, inst.multiple * h)
            for inst in ordered:
                if (k + 1) % inst.multiple == 0:
                    self._get(inst, t)
        else:
            for inst in ordered:
                if k % inst.multiple == 0:
                    self._put(inst, t)
                    self._do(inst, t, inst.multiple * h)
                if (k + 1) % inst.multiple == 0:
                    self._get(inst, t)
        s = np.add.reduce(self._buf)
        if s != s:
            for inst in ordered:
                self._check_nan(inst, t, "fmi2DoStep", t + h)

    def _save(self, depth: int) -> None:
        """fmi2GetFMUstate of every instance into slot ``depth`` (and the output buffer)."""
        t = self.time
        while len(self._saved_buf) <= depth:
            self._saved_buf.append(None)
        self._saved_buf[depth] = self._buf.copy()
        for inst in self._instances:
            while len(inst.states) <= depth:
                inst.states.append(None)
            old = inst.states[depth]
            self._mark(inst, "fmi2GetFMUstate", t)
            try:
                if old is not None:
                    inst.states[depth] = None
                    inst.free_state(old)
                inst.states[depth] = inst.get_state()
            except FMICallException as exc:
                self._fail(inst, exc.function, exc.status, t, str(exc))

    def _restore(self, depth: int, t: float) -> None:
        for inst in self._instances:
            self._mark(inst, "fmi2SetFMUstate", t)
            try:
                inst.set_state(inst.states[depth])
            except FMICallException as exc:
                self._fail(inst, exc.function, exc.status, t, str(exc))
        self._buf[:] = self._saved_buf[depth]

    def _advance(self, t0: float, h: float, n: int, size: int, depth: int) -> None:
        """Step from ``t0 + n h`` by ``size h`` (h here: the finest unit), halving on a discard."""
        t, H = t0 + n * h, size * h
        if self.on_discard == "retry":
            self._save(depth)
        culprit = self._attempt(t, H)
        if culprit is None:
            return
        if self.on_discard != "retry" or depth >= self.max_halvings or size < 2:
            self._fail(culprit, "fmi2DoStep", 2, t,
                       f"returned fmi2Discard" + (f" (still at h = {H:.9g} after {depth} halvings)" if depth else ""))
        self._restore(depth, t)
        self._rejections.append(StepRejection(time=t, step=H, component=culprit.name, reason="fmi2Discard"))
        half = size // 2
        self._advance(t0, h, n, half, depth + 1)
        self._advance(t0, h, n + half, size - half, depth + 1)

    def _run_controlled(self) -> None:
        """Step-doubling error control from the current time to the stop time."""
        sc = self.step_control
        u = self.step_size / 2 ** sc.max_halvings  # finest step
        t0 = self.start_time
        n = self._k * 2 ** sc.max_halvings
        n_stop = self.n_steps * 2 ** sc.max_halvings
        size_max = 2 ** (sc.max_halvings + sc.max_doublings)
        size = 2 ** sc.max_halvings
        real = np.concatenate([np.arange(i.out_real_slice.start, i.out_real_slice.stop) for i in self._instances]
                              ).astype(np.intp) if self._instances else np.empty(0, np.intp)
        buf = self._buf
        while n < n_stop:
            size = min(size, n_stop - n)
            t, H = t0 + n * u, size * u
            if size < 2:
                culprit = self._rejections[-1].component if self._rejections else None
                self._fail(self._by_name.get(culprit, self._ordered[0]), "fmi2DoStep", None, t,
                           f"step size control: no step down to h = {H:.3g} meets atol = {sc.atol:g}, "
                           f"rtol = {sc.rtol:g}")
            self._save(0)
            err = math.inf
            culprit = self._attempt(t, H)
            who = culprit.name if culprit is not None else None
            if culprit is None:
                y1 = buf[real]
                self._restore(0, t)
                half = size // 2
                c2 = self._attempt(t, half * u)
                if c2 is None:
                    mid = buf.copy()
                    c2 = self._attempt(t + half * u, (size - half) * u)
                if c2 is None:
                    y2 = buf[real]
                    scale = sc.atol + sc.rtol * np.maximum(np.abs(y1), np.abs(y2))
                    err = float(np.max(np.abs(y2 - y1) / scale, initial=0.0))
                else:
                    who = c2.name
            if err <= 1.0:
                self._record_row(mid, t + half * u)
                self._record_row(buf, t + H)
                n += size
                if self._term_request is not None:
                    self._k = n // 2 ** sc.max_halvings
                    raise _Terminated(self._term_request[0], t + H, "fmi3DoStep set terminateSimulation")
                if err <= 0.125 and 2 * size <= size_max:
                    size *= 2  # local error ~ H^2: doubling keeps err <= 0.5
                continue
            self._restore(0, t)
            reason = "fmi2Discard" if who is not None else f"error estimate {err:.3g} > 1"
            self._rejections.append(StepRejection(time=t, step=H, component=who, reason=reason))
            size //= 2
        self._k = self.n_steps

    def _record_row(self, row: np.ndarray, t: float) -> None:
        if self._n_rows == len(self._rows):
            self._rows = np.concatenate([self._rows, np.empty_like(self._rows)])
        self._rows[self._n_rows] = row
        self._rows[self._n_rows, 0] = t
        self._n_rows += 1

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
        if self.call_timeout is not None:
            self._watchdog = Watchdog(self.call_timeout)
            self._watchdog.active = True
        mark = self._mark
        try:
            for inst in self._instances:
                mark(inst, "fmi2Instantiate", t0)
                self._load(inst)
                mark(inst, "fmi2SetXXX (parameters)", t0)
                self._set_parameters(inst, comps[inst.name].parameters)
            for inst in self._instances:
                try:
                    if inst.fmi == "fmi3":
                        mark(inst, "fmi3EnterInitializationMode", t0)
                        inst.fmu.enterInitializationMode(startTime=t0)
                    else:
                        mark(inst, "fmi2SetupExperiment", t0)
                        inst.fmu.setupExperiment(startTime=t0, stopTime=None)
                        mark(inst, "fmi2EnterInitializationMode", t0)
                        inst.fmu.enterInitializationMode()
                except FMICallException as exc:
                    raise self._error(inst, exc.function, exc.status, t0, str(exc)) from exc
                inst.state = "initializing"
            self._propagate(t0)
            for inst in self._instances:
                try:
                    mark(inst, f"{inst.fmi}ExitInitializationMode", t0)
                    inst.fmu.exitInitializationMode()
                except FMICallException as exc:
                    raise self._error(inst, exc.function, exc.status, t0, str(exc)) from exc
                inst.state = "initialized"
        except FmuCallError as err:
            err.result = self._make_result(complete=False)
            self.close()
            err.log = list(self._by_name[err.component].log)
            raise
        except CallTimeout:
            self._timed_out(t0)
        try:
            self._propagate(t0)
            for g in self.loops:
                self._iterate_loop(g, t0)
        except CallTimeout:
            self._timed_out(t0)
        for inst in self._instances:
            self._check_nan(inst, t0, f"{inst.fmi}ExitInitializationMode", t0)
        self._record(t0)
        self._initialized = True
        if self._watchdog is not None:
            self._watchdog.active = False
        self._wall += _time.perf_counter() - wall0

    def _hot(self) -> list[tuple]:
        """Per instance, in stepping order, what the stepping loop needs, as a
        tuple (unpacking beats attribute lookups at this rate)."""
        hot = []
        for inst in self._ordered:
            other_in = bool(inst.in_ports)
            other_out = bool(inst.out_ports)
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
        if self.termination is not None:
            raise RuntimeError(f"the simulation has ended: {self.termination.message}")
        if not self._plain:
            return self._step_generic(n)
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
        step_failed = self._step_failed
        try:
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
                            step_failed(inst, st, t)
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
                            step_failed(inst, st, t)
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
                if self._term_request is not None:  # an FMI 3.0 FMU asked to end after a completed step
                    raise _Terminated(self._term_request[0], self.time, "fmi3DoStep set terminateSimulation")
        except _Terminated as end:
            self._terminated(end)
        self._wall += _time.perf_counter() - wall0
        return self.time

    def _step_generic(self, n: int) -> float:
        if self.step_control is not None:
            raise RuntimeError("with step_control the step size is chosen by run(); manual stepping is not available")
        wall0 = _time.perf_counter()
        h, t0 = self.step_size, self.start_time
        depth = self.max_halvings if self.on_discard == "retry" else 0
        unit, size = h / 2 ** depth, 2 ** depth
        wd = self._watchdog
        if wd is not None:
            wd.active = True
        try:
            for _ in range(n):
                k = self._k
                if self._multirate:
                    self._multirate_step(k)
                else:
                    self._advance(t0, unit, k * size, size, 0)
                self._k = k + 1
                self._record(t0 + self._k * h)
                if self._term_request is not None:  # an FMI 3.0 FMU asked to end after a completed step
                    raise _Terminated(self._term_request[0], self.time, "fmi3DoStep set terminateSimulation")
        except _Terminated as end:
            self._terminated(end)
        except CallTimeout:
            self._timed_out(self.time)
        finally:
            if wd is not None:
                wd.active = False
        self._wall += _time.perf_counter() - wall0
        return self.time

    def run(self) -> Result:
        """Initialize (if needed), step to the stop time, close; returns the result."""
        if self.stop_time is None:
            raise ValueError(f"{self.system.label}: no stop time given")
        try:
            if not self._initialized:
                self.initialize()
            if self.step_control is not None:
                wall0 = _time.perf_counter()
                wd = self._watchdog
                if wd is not None:
                    wd.active = True
                try:
                    self._run_controlled()
                except _Terminated as end:
                    self._terminated(end)
                except CallTimeout:
                    self._timed_out(self.time)
                self._wall += _time.perf_counter() - wall0
            else:
                remaining = self.n_steps - self._k
                if remaining > 0:
                    self.step(remaining)
            return self._make_result(complete=True)
        finally:
            self.close()

    def get(self, name: str) -> float | str:
        """Latest recorded value of output ``"component.variable"``."""
        i = self.names.index(name)
        if i in self._string_slots:
            return self._strings[int(self._buf[i])].decode("utf-8", "replace")
        return float(self._buf[i])

    def set_input(self, component: str, variable: str, value: float) -> None:
        """Set an input by hand (meant for unconnected inputs in manual stepping)."""
        inst = self._by_name[component]
        try:
            self._set_value(inst, variable, value)
        except FMICallException as exc:
            self._fail(inst, exc.function, exc.status, self.time)

    @property
    def result(self) -> Result:
        """The rows recorded so far (a copy)."""
        return self._make_result(complete=self._closed and self.stop_time is not None
                                 and (self._k >= self.n_steps or self.termination is not None))

    def _make_result(self, *, complete: bool) -> Result:
        n = self._n_rows
        dtype = np.dtype([(name, np.float64) for name in self.names])
        data = np.ascontiguousarray(self._rows[:n]).copy().view(dtype).reshape(n)
        if self._string_slots:  # String columns: ids -> str (object fields)
            strings = [v.decode("utf-8", "replace") for v in self._strings]
            text = {self.names[i] for i in self._string_slots}
            typed = np.empty(n, dtype=[(name, object if name in text else np.float64) for name in self.names])
            for name in self.names:
                typed[name] = [strings[int(i)] for i in data[name]] if name in text else data[name]
            data = typed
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
            rejections=list(self._rejections),
            multiples={i.name: i.multiple for i in self._instances if i.multiple != 1},
            termination=self.termination,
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
        wd = self._watchdog
        if wd is not None:
            wd.stop()
            if wd.fired is not None:
                wd.clear_pending()
        # FMI 2.0: after fmi2Fatal no function may be called for any instance
        # of that FMU (and pythonfmu's fmi2FreeInstance after a Python
        # exception corrupts the interpreter: a segfault at the next GC).
        fatal = {inst.path for inst in self._instances if inst.failed_status == 4}
        for inst in self._instances:
            fmu = inst.fmu
            if fmu is None:
                continue
            if inst.path in fatal:
                inst.log.append(f"[master] {inst.fmi}Fatal: instance left allocated, no further FMI calls")
                if inst.fmi == "fmi3":
                    _ABANDONED.append(fmu)  # its log callback may still be called
                inst.fmu = None
                inst.state = "abandoned"
                continue
            if inst.failed_status in (None, 2):
                for state in inst.states:
                    if state is not None:
                        try:
                            inst.free_state(state)
                        except FMICallException as exc:
                            inst.log.append(f"[master] fmi2FreeFMUstate failed: {exc}")
            inst.states = []
            # fmi2Terminate only from slaveInitialized (stepComplete/stepFailed):
            # not in Initialization Mode, not after fmi2Error (FMI 2.0, 4.2.4)
            if inst.state == "initialized" and inst.failed_status not in (3, 4):
                try:
                    fmu.terminate()
                except FMICallException as exc:
                    inst.log.append(f"[master] fmi2Terminate failed: {exc}")
            if inst.state != "loaded":
                try:
                    # not fmpy's freeInstance(): FMU3Slave's unloads the library (see below)
                    getattr(fmu, f"{inst.fmi}FreeInstance")(fmu.component)
                except FMICallException as exc:
                    inst.log.append(f"[master] {inst.fmi}FreeInstance failed: {exc}")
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
