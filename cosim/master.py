"""The co-simulation master: fixed-step Gauss-Seidel or Jacobi over FMI 2.0
and FMI 3.0 co-simulation FMUs, each instance a
:class:`~cosim.component.FmuComponent` over fmpy's :class:`~fmpy.fmi2.FMU2Slave`
and :class:`~fmpy.fmi3.FMU3Slave` (FMI 3.0: no event mode, no early return;
scalars, arrays (one column per element) and Binary variables; clocks are
refused only when connected; an FMI 3.0 instance's functions are adapted to the
FMI 2.0 argument lists, so the stepping loop is the same for both).

Model Exchange (``interface={"plant": "me"}``, a component's
``cosim:Interface`` annotation, ``--interface plant=me``): the master
integrates the FMU between communication points with CVode, with time,
state and step events (:mod:`cosim.me`); to the schemes below it is a
component stepped by the master like any other (``Result.events`` lists its
events, ``Result.me_stats`` its solver work).

Types: every connected value travels through one small port per FMI type
and direction (:mod:`cosim.ports`): Real (Float64) outputs go straight into
the shared buffer, Real inputs are gathered from it; Integer, Enumeration,
Boolean, Float32, IntN/UIntN and String are copied; String values travel as
ids of a string table and are recorded as ``str`` (Result fields of dtype
object).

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

*libcosim's step hints*: a system read from an SSP with an
``osp:FixedStepAlgorithm baseStepSize`` different from its own step
(``cosim:StepSize``) and ``osp:StepSizeHint`` per component (``System.osp_base_step``,
``Component.step_hint``) runs under Jacobi on that base step with those multiples
(:meth:`System.libcosim_plan`), as libcosim does; Gauss-Seidel keeps the system's
own step.  The shipped testbed systems use this: a Jacobi master at the
controllers' 0.1 s adds one sample of delay to the plant-controller loop and
drives the testbed into its stops, on the 0.01 s base step the delay is 0.01 s.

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

Code layout
-----------
:class:`Simulation` (here) is the orchestrator: options, stepping order,
initialization, run, result.  The work is done in mixins, one concern each:

- :mod:`cosim.ports`: the shared output buffer, per-type ports, reading
  outputs and writing inputs, recording rows;
- :mod:`cosim.schemes`: Jacobi / Gauss-Seidel, single- and multi-rate
  macro steps, with the one hot loop in ``Schemes.step`` (a flat plan of
  put / doStep / get operations whose order is the scheme);
- :mod:`cosim.rollback`: state save/restore, step rejection, step doubling;
- :mod:`cosim.loops`: fixed-point iteration of algebraic loops;
- :mod:`cosim.instances`: taking the FMU instances (:mod:`cosim.component`:
  one :class:`~cosim.component.FmuComponent` per instance, kept in a
  :class:`~cosim.component.Pool`) for a run and giving them back;
- :mod:`cosim.failures`: failed calls, call timeouts, requested termination.
"""
from __future__ import annotations

import math
import time as _time
import warnings
from collections import deque

import numpy as np
from fmpy.fmi1 import FMICallException

from .errors import FmuCallError, SystemValidationError, UnconnectedInputWarning, UndeclaredDependencyWarning
from .failures import Failures, _Terminated
from .fmuinfo import fmu_info
from .graph import stepping_order
from .instances import Lifecycle
from .loops import Loops, _undeclared_message, plan_stepping
from .me import MeOptions
from .component import Pool
from .ports import _LOG_LINES, PortIO, _Instance
from .results import Result, StepRejection, Termination
from .rollback import Rollback, StepControl
from .schemes import Schemes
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


def _check_options(algorithm: str, algebraic_loops: str, on_discard: str, call_timeout: float | None) -> None:
    """Refuse unknown option values."""
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {ALGORITHMS}, not {algorithm!r}")
    if algebraic_loops not in LOOP_MODES:
        raise ValueError(f"algebraic_loops must be one of {LOOP_MODES}, not {algebraic_loops!r}")
    if on_discard not in DISCARD_MODES:
        raise ValueError(f"on_discard must be one of {DISCARD_MODES}, not {on_discard!r}")
    if call_timeout is not None and not call_timeout > 0:
        raise ValueError(f"call_timeout must be positive, not {call_timeout!r}")


class Simulation(PortIO, Schemes, Rollback, Loops, Lifecycle, Failures):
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
    interface : dict of str to str, optional
        FMI interface per component name, ``"cs"`` or ``"me"`` (e.g.
        ``{"plant": "me"}``), over the system's own (``Component.interface``,
        default Co-Simulation).  A Model Exchange component is integrated by
        the master with CVode (:mod:`cosim.me`).
    me_options : MeOptions, optional
        Solver settings of the Model Exchange components (default
        ``MeOptions()``: relative tolerance 1e-8, absolute ``1e-8 * nominal``).
    pool : Pool, optional
        Take the FMU instances from this :class:`~cosim.component.Pool` and
        give them back when the run closes, for the next run (of this or
        another simulation) to reuse after fmi2Reset / fmi3Reset instead of
        loading and instantiating again.  None (default): the simulation's
        own instances, freed when it closes.
    executor : {"auto", "c", "python"}, optional
        Who runs the plain fixed-step loop (:mod:`cosim.executor`): "c" the
        compiled executor (same rows bit for bit; ValueError for a simulation
        it cannot run, :class:`~cosim.executor.ExecutorUnavailable` on a
        machine without a C compiler), "python" the Python plan, "auto" C
        where it applies and builds, else Python.  None (default):
        ``$COSIM_EXECUTOR``, else "auto".

    Re-running
    ----------
    :meth:`rerun` runs the simulation again from the start, with other
    parameter and start values if given; with a ``pool`` it reuses the
    instances of the previous run (reset), otherwise it instantiates again.
    Both give the rows a new simulation of the same system gives, bit for
    bit.

    Examples
    --------
    >>> with Simulation(system, stop_time=10.0, step=0.1) as sim:   # doctest: +SKIP
    ...     sim.initialize()
    ...     while sim.time < 5.0:
    ...         sim.step()
    ...     partial = sim.result

    >>> with cosim.Pool() as pool:                                  # doctest: +SKIP
    ...     sim = Simulation(system, stop_time=20.0, pool=pool)
    ...     nominal = sim.run()
    ...     heavier = sim.rerun(parameters={"plant": {"Jp": 0.03}})   # the same instances, reset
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
        interface: dict[str, str] | None = None,
        me_options: MeOptions | None = None,
        pool: Pool | None = None,
        executor: str | None = None,
    ):
        _check_options(algorithm, algebraic_loops, on_discard, call_timeout)
        if pool is not None and not isinstance(pool, Pool):
            raise ValueError(f"pool must be a cosim.Pool, not {type(pool).__name__}")
        if me_options is not None and not isinstance(me_options, MeOptions):
            raise ValueError(f"me_options must be a cosim.MeOptions, not {type(me_options).__name__}")
        system = system.with_interfaces(interface)
        if algorithm == "jacobi" and step is None:
            # a system file written for libcosim's fixed-step (Jacobi) master carries its base
            # step and per-component step hints: Jacobi here runs the same plan, so both masters
            # give the same rows; Gauss-Seidel keeps the system's own step (cosim:StepSize)
            system = system.libcosim_plan()
        self.me_options = me_options if me_options is not None else MeOptions()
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
        self._own_pool = pool is None
        self._pool = Pool() if pool is None else pool
        self._components: dict = {}  # component name -> its FmuComponent in this run
        self._failed: set[str] = set()  # components whose call failed in this run (freed at close)
        self._overrides: dict[str, dict] = {}  # rerun's parameter and start values per component

        paths = [system.resolve(c) for c in system.components]
        self._instances = [
            _Instance(c.name, path, fmu_info(path), multiple=int(c.step_multiple), interface=c.interface)
            for c, path in zip(system.components, paths)
        ]
        for inst in self._instances:
            inst.fmi = f"fmi{inst.info.fmi_major}"
        self._by_name = {i.name: i for i in self._instances}
        infos = {i.name: i.info for i in self._instances}
        names = [i.name for i in self._instances]
        order, groups, undeclared = plan_stepping(names, infos, system.connections, system.label,
                                                  algorithm, algebraic_loops)
        #: loops that exist only through undeclared output dependencies, iterated in "auto"
        self.undeclared_loops: list[list[str]] = undeclared if undeclared is not None else []
        if undeclared is not None:
            warnings.warn(_undeclared_message(system.label, undeclared), UndeclaredDependencyWarning, stacklevel=2)
        self.order: list[str] = order
        self._ordered = [self._by_name[n] for n in order]
        #: algebraic loop groups iterated at every communication point
        self.loops: list[list[str]] = groups if algebraic_loops == "iterate" else self.undeclared_loops
        self._multirate = any(i.multiple != 1 for i in self._instances)
        self._check_combination()
        #: the plain fixed-step loop applies (fastest path)
        self._plain = not (self._multirate or self.loops or on_discard == "retry"
                           or step_control is not None or call_timeout is not None)
        #: the fixed plan, single- or multi-rate (the compiled executor runs both)
        self._fixed_plan = not (self.loops or on_discard == "retry" or step_control is not None
                                or call_timeout is not None)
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
        self._term_request: tuple | None = None  # (instance, t, status, reason): FMI 3.0 doStep, ME at a point
        self._n_rows = 0
        self._initialized = False
        self._closed = False
        self._wall = 0.0
        self._setup_wall = 0.0
        self._plan_cache: list[tuple] | None = None  # the macro step's plan (cosim.schemes)
        self._fused_cache: tuple | None = None  # (plan, its fused form) (cosim.schemes)
        self._watchdog: Watchdog | None = None
        self._rejections: list[StepRejection] = []
        self._saved_buf: list = []
        self._loop_idx = {tuple(g): self._loop_slots(g) for g in self.loops}
        self._last_in_loop = {g[-1] if algorithm == "jacobi" else max(g, key=order.index): g for g in self.loops}
        self._choose_executor(executor)  # the compiled hot loop or the Python plan (cosim.executor)

    def _check_combination(self) -> None:
        """Refuse option combinations the master does not support."""
        if self._multirate and (self.on_discard == "retry" or self.step_control is not None):
            raise ValueError("step rejection and error control are not supported with multi-rate components "
                             f"({', '.join(f'{i.name}: {i.multiple}' for i in self._instances if i.multiple != 1)})")
        if self._multirate and self.loops:
            raise ValueError("algebraic loop iteration is not supported with multi-rate components")
        if self.on_discard == "retry" or self.step_control is not None:
            cannot = [i.name + (" (Model Exchange)" if i.interface == "me" else "") for i in self._instances
                      if not i.info.interface_element(i.interface).canGetAndSetFMUstate]
            if cannot:
                raise ValueError(f"{self.system.label}: step rejection needs fmi2GetFMUstate/fmi2SetFMUstate, "
                                 f"which component{'s' if len(cannot) > 1 else ''} {', '.join(cannot)} cannot do")

    @property
    def n_steps(self) -> int:
        """Number of macro steps :meth:`run` takes: the smallest n with
        ``t0 + n h >= stop_time`` (within 1e-9 of a step)."""
        if self.stop_time is None:
            raise ValueError("no stop time")
        return max(0, int(math.ceil((self.stop_time - self.start_time) / self.step_size - 1e-9)))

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
        if self.call_timeout is not None:
            self._watchdog = Watchdog(self.call_timeout)
            self._watchdog.active = True
        mark = self._mark
        overrides = self._overrides
        self._plan_cache = None  # the plan holds the run's instance handles and functions
        try:
            for inst in self._instances:
                mark(inst, "fmi2Instantiate", t0)
                self._load(inst)
                mark(inst, "fmi2SetXXX (parameters)", t0)
                params = comps[inst.name].parameters
                if inst.name in overrides:
                    params = {**params, **overrides[inst.name]}
                self._set_parameters(inst, params)
            for inst in self._instances:
                self._enter_initialization(inst, t0)
            self._propagate(t0)
            for inst in self._instances:
                self._exit_initialization(inst, t0)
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
        for inst in self._instances:  # a Model Exchange FMU that asked to end in its initial event iteration
            if inst.me is not None and inst.me.pending_termination is not None and self.termination is None:
                self._terminated(_Terminated(inst, t0, inst.me.pending_termination))
        if self._watchdog is not None:
            self._watchdog.active = False
        self._prepare_executor()  # the compiled hot loop's plan (cosim.executor), with the setup
        self._setup_wall = _time.perf_counter() - wall0
        self._wall += self._setup_wall

    def run(self) -> Result:
        """Initialize (if needed), step to the stop time, close; returns the result."""
        if self.stop_time is None:
            raise ValueError(f"{self.system.label}: no stop time given")
        try:
            if not self._initialized:
                self.initialize()
            if self.termination is not None:
                pass  # a Model Exchange FMU asked to end in its initial event iteration: row 0 only
            elif self.step_control is not None:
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

    def rerun(self, *, parameters: dict[str, dict] | None = None,
              start_values: dict[str, dict] | None = None) -> Result:
        """Run again from the start (:meth:`run`), with other values if given.

        Parameters
        ----------
        parameters : dict of str to dict, optional
            ``{component: {parameter: value}}``: values of variables with
            causality ``parameter``, over the system's own bindings
            (``Component.parameters``) for this run only.
        start_values : dict of str to dict, optional
            ``{component: {variable: value}}``: start values of inputs (or
            parameters), likewise, set after ``parameters``.

        With a ``pool`` the instances of the previous run are reused after
        fmi2Reset / fmi3Reset (an instance on which the previous run failed
        is replaced by a new one); the rows are those of a new simulation of
        the system with the same values, bit for bit.  The first call may
        come before any :meth:`run`.

        Raises
        ------
        SystemValidationError
            Before anything runs, if a value names no component, no
            settable variable of it, or does not fit its type (every
            problem listed).
        FmuCallError, AlgebraicLoopError
            As :meth:`run`.
        """
        self._overrides = self._check_overrides(parameters, start_values)
        if self._initialized or self._closed:
            if not self._closed:
                self.close()
            self._reset_run()
        return self.run()

    def _check_overrides(self, parameters, start_values) -> dict[str, dict]:
        from .validation import _check_parameter

        problems: list[str] = []
        merged: dict[str, dict] = {}
        for what, given in (("parameters", parameters), ("start_values", start_values)):
            for comp, values in (given or {}).items():
                inst = self._by_name.get(comp)
                if inst is None:
                    problems.append(f"{self.system.label}: {what}: no component '{comp}' "
                                    f"(components: {', '.join(self._by_name)})")
                    continue
                for name, value in dict(values).items():
                    var = inst.info.variables.get(name)
                    if what == "parameters" and var is not None and var.causality != "parameter":
                        problems.append(f"{self.system.label}: parameters of component '{comp}': '{name}' has "
                                        f"causality '{var.causality}', not parameter (start values of inputs "
                                        "go in start_values)")
                        continue
                    _check_parameter(self.system.label, comp, inst.info, name, value, problems)
                    merged.setdefault(comp, {})[name] = value
        if problems:
            raise SystemValidationError(problems)
        return merged

    def _reset_run(self) -> None:
        """Back to the state before :meth:`initialize`: no instances, no rows (the layout,
        the stepping order and the buffers stay)."""
        self._k = 0
        self._n_rows = 0
        self.termination = None
        self._term_request = None
        self._initialized = False
        self._closed = False
        self._wall = self._setup_wall = 0.0
        self._plan_cache = None
        self._watchdog = None
        self._rejections = []
        self._saved_buf = []
        self._strings[:] = [b""]
        self._string_ids.clear()
        self._string_ids[b""] = 0
        self._buf[:] = 0.0
        self._components = {}
        self._failed = set()
        if self._own_pool:
            self._pool = Pool()
        for inst in self._instances:
            inst.fmu = None
            inst.log = deque(maxlen=_LOG_LINES)
            inst.callbacks = None
            inst.log_key = 0
            inst.state = "new"
            inst.failed_status = None
            inst.states = []
            inst.errors_logged = inst.errors_seen = 0
            inst.c = None
            inst.do_step = inst.get_state = inst.set_state = inst.free_state = None
            inst.me = None

    def component(self, name: str):
        """The :class:`~cosim.component.FmuComponent` that runs component ``name`` (from
        :meth:`initialize` on; after :meth:`close`, the one that ran it last)."""
        try:
            return self._components[name]
        except KeyError:
            raise KeyError(f"{self.system.label}: component {name!r} has no instance now "
                           f"(initialized: {self._initialized}, closed: {self._closed})") from None

    @property
    def wall_times(self) -> dict[str, float]:
        """Wall-clock seconds of the current (or last) run: ``setup`` (instances from the
        pool, parameters, initialization, row 0) and ``steps`` (the macro steps)."""
        return {"setup": self._setup_wall, "steps": self._wall - self._setup_wall}

    @property
    def pool(self) -> Pool:
        """The pool the instances come from (the simulation's own when none was given)."""
        return self._pool

    def get(self, name: str) -> float | str:
        """Latest recorded value of output ``"component.variable"``."""
        return self._value_at(self.names.index(name))  # String: str, Binary: bytes (cosim.ports)

    def set_input(self, component: str, variable: str, value: float) -> None:
        """Set an input by hand (meant for unconnected inputs in manual stepping)."""
        inst = self._by_name[component]
        try:
            if inst.me is not None and inst.state == "initialized":
                inst.me.set_by_name(self._set_value, variable, value)
            else:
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
        data = self._typed_rows(data)  # String / Binary columns: ids -> str / bytes (cosim.ports)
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
            events=sorted((e for i in self._instances if i.me is not None for e in i.me.events),
                          key=lambda e: e.time),
            me_stats={i.name: i.me.stats_dict() for i in self._instances if i.me is not None},
        )

    def __enter__(self) -> "Simulation":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
