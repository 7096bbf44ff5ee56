"""Model Exchange components: the master integrates an FMU between
communication points with CVode (fmpy's bundled SUNDIALS), so that to the
stepping schemes it looks like a Co-Simulation component stepped by the
master (FMI 2.0 and FMI 3.0).

What one macro step of an ME component does
-------------------------------------------
Inputs are set at communication points and held over the step.  An input
value that differs from the one set before is a discontinuity (a step
input): the FMU enters Event Mode at that communication point, the value is
set, the event iteration runs (``fmi2NewDiscreteStates`` /
``fmi3UpdateDiscreteStates`` until no new discrete states are needed) and
the solver is reset.  An unchanged input is not set again: no event, the
solver goes on.  Then ``do_step(t, h)`` integrates from t to t + h:

- CVode (BDF, Newton with a dense difference-quotient Jacobian) with a stop
  time at the next target, so the FMU is never evaluated beyond the
  communication point (its inputs are only known up to there) nor beyond a
  time event;
- time events: ``nextEventTime`` of the last event iteration; one inside
  the step is a target of its own, one within ``1e-9`` relative of the
  communication point (``|t_e - t_c| <= 1e-9 max(|t_e|, |t_c|, h)``, the
  ``math.isclose`` rule fmpy uses, with h as the floor near t = 0) is
  handled at that point;
- state events: roots of the event indicators, located by CVode's root
  finding;
- step events: ``completedIntegratorStep`` (when the FMU needs it) after
  every integration interval returns ``enterEventMode``;
- at any event: Event Mode, the event iteration (bounded, see
  :class:`MeOptions`), Continuous-Time Mode, and a solver reset
  (``CVodeReInit`` from the FMU's states; the tolerances are recomputed when
  ``nominalsOfContinuousStatesChanged``); every event with its time and kind
  goes to ``Result.events``.

``terminateSimulation`` (event iteration or completedIntegratorStep) ends
the run cleanly, as a Co-Simulation FMU's request does: a request at the
communication point t + h keeps that step (its row is the last one); a
request inside the step ends the run at t, the last communication point,
and the reason gives the exact time of the request.  Every row is kept
(``Result.termination`` names the component).

Tolerances (:class:`MeOptions`): relative ``rtol = 1e-8`` and absolute
``atol = rtol * nominal`` per state (fmpy's rule, nominals from the FMU).
Why so tight: the solver is reset at every input change, i.e. at nearly
every communication point of a closed loop, and every reset restarts CVode
at order 1 and costs about one local tolerance, so the global error grows
with the number of resets (measured: 6-DOF quadrotor, 4000 resets in 40 s,
7e-6 m at rtol 1e-8, 1e-7 m at 1e-10, 2e-4 m at 1e-6; a bouncing ball
without resets 5e-8 m).  The results are compared with closed forms and
with Co-Simulation plants whose RK4 error is 1e-9..1e-5
(tests/test_cosim_me.py), so the ME error must stay at or below that.
Cost per macro step of the ME plant (CVode, events, resets; measured):
6-DOF at h = 0.01 s 73 / 119 / 207 us at rtol 1e-6 / 1e-8 / 1e-10 (3 / 8 /
16 CVode steps), testbed at h = 0.1 s 239 / 364 / 584 us (25 / 44 / 75
steps); the Co-Simulation runs of those whole systems take 10-20 us per
step.

Rollback (``on_discard="retry"``, ``step_control``): ``fmi2GetFMUstate`` of
the FMU plus this component's own bookkeeping (time, mode, next time event,
recorded events); the FMU is brought to the saved mode before
``fmi2SetFMUstate`` (whether an FMU's state includes its mode differs between
FMUs); after a restore the solver is reset, and the next input set is always
treated as changed (an event at the restart point), so that the restored FMU
and the solver cannot disagree.  An ME FMU without
``canGetAndSetFMUstate`` is refused for rollback by name.

Bad input: a non-finite Real input value is refused before it reaches the
FMU, with an error naming the component, the variable, the value and the
time; a CVode failure (error test or convergence failures, too much work,
a callback that failed) names the component, the time reached and CVode's
message; a failed FMI call inside the integration names the call.
"""
from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass

import numpy as np
from fmpy.fmi1 import FMICallException

from .failures import _Terminated

__all__ = ["MeOptions", "MeComponent", "DEFAULT_RTOL"]

#: default relative tolerance of CVode (see the module docstring for why)
DEFAULT_RTOL = 1e-8
_CV_ROOT_RETURN = 2  # CVode's flag for "stopped at a root" (CV_TSTOP_RETURN = 1: reached the stop time)
_REL = 1e-9  # time events within this (relative) of a communication point are handled there


@dataclass(frozen=True)
class MeOptions:
    """Solver settings of the Model Exchange components of a simulation.

    Parameters
    ----------
    rtol : float
        CVode's relative tolerance (default 1e-8).
    atol : float, optional
        Absolute tolerance of every state; None (default): ``rtol`` times the
        state's nominal value (``fmi2GetNominalsOfContinuousStates``).
    max_step : float
        Largest internal step of CVode (default: no limit but the
        communication step, which is a stop time).
    max_num_steps : int
        CVode's bound on internal steps per integration interval.
    max_event_iterations : int
        Bound on the event iteration (``newDiscreteStatesNeeded``) at one event.
    """

    rtol: float = DEFAULT_RTOL
    atol: float | None = None
    max_step: float = math.inf
    max_num_steps: int = 100_000
    max_event_iterations: int = 100

    def __post_init__(self) -> None:
        if not (self.rtol > 0 and math.isfinite(self.rtol)):
            raise ValueError(f"MeOptions: rtol must be positive, not {self.rtol!r}")
        if self.atol is not None and not (self.atol > 0 and math.isfinite(self.atol)):
            raise ValueError(f"MeOptions: atol must be positive, not {self.atol!r}")
        if not self.max_step > 0:
            raise ValueError(f"MeOptions: max_step must be positive, not {self.max_step!r}")
        if self.max_num_steps < 1 or self.max_event_iterations < 1:
            raise ValueError("MeOptions: max_num_steps and max_event_iterations must be >= 1")


_SUNDIALS: dict = {}  # loaded once: fmpy.sundials, the extra CVode functions, the CVodeSolver subclass


def _cvode() -> dict:
    """Loaded once: fmpy's SUNDIALS bindings (``sd``), two CVode functions fmpy
    does not bind (``CVodeSetStopTime``, ``CVodeGetNumSteps``) and the subclass
    of fmpy's CVodeSolver whose callbacks are ours (``solver``)."""
    if _SUNDIALS:
        return _SUNDIALS
    from fmpy import sundials as sd
    from fmpy.sundials.libraries import sundials_cvode

    for name, argtypes in (("CVodeSetStopTime", [ctypes.c_void_p, sd.realtype]),
                           ("CVodeGetNumSteps", [ctypes.c_void_p, ctypes.POINTER(ctypes.c_long)])):
        f = getattr(sundials_cvode, name)
        f.argtypes, f.restype = argtypes, ctypes.c_int
        _SUNDIALS[name] = f

    class CosimCVode(sd.CVodeSolver):
        """CVodeSolver with the right-hand side and root function of its owner
        (fmpy's constructor binds them as ``CVRhsFn(self.f)``, ``CVRootFn(self.g)``)."""

        def __init__(self, owner, **kwargs):
            self.owner = owner
            super().__init__(**kwargs)

        def f(self, t, y, ydot, user_data):
            return self.owner._f(t, y, ydot, user_data)

        def g(self, t, y, gout, user_data):
            return self.owner._g(t, y, gout, user_data)

    _SUNDIALS.update(sd=sd, solver=CosimCVode)
    return _SUNDIALS


class _CallbackFailed(Exception):
    """An FMI call inside a CVode callback failed (call name, status)."""

    def __init__(self, call: str, status: int | None, message: str = ""):
        super().__init__(message or call)
        self.call, self.status = call, status


class _Solver:
    """fmpy's :class:`fmpy.sundials.CVodeSolver` (context, vectors, BDF,
    dense linear solver, root finding, error handler) with a stop time per
    integration interval, callbacks that report a failed FMI call instead of
    losing it inside ctypes, and a step counter."""

    def __init__(self, me: "MeComponent"):
        lib = _cvode()
        sd = self.sd = lib["sd"]
        self._set_stop_time, self._get_num_steps = lib["CVodeSetStopTime"], lib["CVodeGetNumSteps"]
        self.me = me
        opt = me.options
        nx, nz = me.nx, me.nz
        c = me.c
        raw = me.raw
        pre = me.prefix
        der = "fmi3GetContinuousStateDerivatives" if pre == "fmi3" else "fmi2GetDerivatives"
        names = {"set_time": f"{pre}SetTime", "set_x": f"{pre}SetContinuousStates",
                 "get_x": f"{pre}GetContinuousStates", "get_dx": der, "get_z": f"{pre}GetEventIndicators",
                 "get_nom": f"{pre}GetNominalsOfContinuousStates"}
        self.names = names
        self._set_time, self._set_x = raw[names["set_time"]], raw[names["set_x"]]
        self._get_dx, self._get_z = raw[names["get_dx"]], raw[names["get_z"]]
        self.failure: _CallbackFailed | None = None
        self._vectors: dict = {}  # N_Vector address -> its data pointer
        self.n_rhs = 0
        self.n_steps = 0
        self.discrete = nx == 0
        self.nx = 1 if self.discrete else nx  # fmpy integrates a dummy state when there is none
        self.nz = nz

        def checked(key):
            func, name = raw[names[key]], names[key]

            def call(ptr, n):
                st = func(c, ptr, n)
                if st > 1:
                    raise _CallbackFailed(name, st)
            return call

        nominals = checked("get_nom")
        self.solver = lib["solver"](
            self, nx=nx, nz=nz, get_x=checked("get_x"), set_x=checked("set_x"), get_dx=checked("get_dx"),
            get_z=checked("get_z"), get_nominals=(lambda p, n: None) if self.discrete else nominals,
            set_time=lambda t: self._set_time(c, t), input=None, startTime=me.time, maxStep=opt.max_step,
            relativeTolerance=opt.rtol, maxNumSteps=opt.max_num_steps)
        self._quiet(self.solver)
        self._tolerances()
        self._tret = sd.realtype(0.0)
        self._roots = np.zeros(max(nz, 1), dtype=np.int32)
        self._p_roots = self._roots.ctypes.data_as(ctypes.POINTER(ctypes.c_int))
        self._count = ctypes.c_long(0)
        self._counted = 0  # CVode's step counter at the last read (it restarts at every reset)

    @staticmethod
    def _quiet(s) -> None:
        """SUNDIALS prints its errors and warnings itself; they reach the master through fmpy's error
        handler (the message of a failure), so the printing handler and the logger's output go."""
        from fmpy.sundials.libraries import sundials_core as core

        core.SUNContext_ClearErrHandlers.argtypes = [ctypes.c_void_p]
        core.SUNContext_PushErrHandler.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        ctx = ctypes.cast(s.sunctx, ctypes.c_void_p)
        if core.SUNContext_ClearErrHandlers(ctx) == 0:
            core.SUNContext_PushErrHandler(ctx, ctypes.cast(s.ehfun_, ctypes.c_void_p), None)
        logger = ctypes.c_void_p()
        core.SUNContext_GetLogger.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_void_p)]
        if core.SUNContext_GetLogger(ctx, ctypes.byref(logger)) == 0 and logger.value:
            import os

            for name in ("SUNLogger_SetWarningFilename", "SUNLogger_SetErrorFilename"):
                f = getattr(core, name)
                f.argtypes = [ctypes.c_void_p, ctypes.c_char_p]
                f(logger, os.devnull.encode())

    def _assert(self, flag: int, what: str) -> None:
        if flag < 0:
            raise RuntimeError(f"{what} failed (flag {flag})")

    def _tolerances(self) -> None:
        """abstol = atol, or rtol * nominals (fmpy's rule); CVode copies the vector."""
        s, opt = self.solver, self.me.options
        if self.discrete:
            s.npabstol[:] = 1.0
        elif opt.atol is not None:
            s.npabstol[:] = opt.atol
        else:
            s.get_nominals(s.pabstol, self.nx)
            s.npabstol[:] = np.abs(s.npabstol) * opt.rtol
            s.npabstol[s.npabstol <= 0] = opt.rtol
        self._assert(self.sd.CVodeSVtolerances(s.cvode_mem, opt.rtol, s.abstol), "CVodeSVtolerances")

    def _data(self, v):
        """NV_DATA_S(v), cached per vector: CVode passes the same few vectors it
        allocated at CVodeInit (they live as long as the solver); fmpy's
        NV_DATA_S costs a cast per call."""
        key = ctypes.addressof(v.contents)
        data = self._vectors.get(key)
        if data is None:
            if len(self._vectors) > 64:  # never expected: CVode has about ten vectors
                self._vectors.clear()
            data = self._vectors[key] = self.sd.NV_DATA_S(v)
        return data

    def _fail_in_callback(self, exc: Exception) -> int:
        if self.failure is None:
            self.failure = exc if isinstance(exc, _CallbackFailed) else _CallbackFailed("CVode callback", None, repr(exc))
        return -1  # unrecoverable: CVode returns CV_RHSFUNC_FAIL / CV_RTFUNC_FAIL

    def _f(self, t, y, ydot, user_data):
        """Right-hand side: set time and states, get the derivatives.  A
        Discard from the FMU is a recoverable failure (CVode retries a
        shorter step); Error and worse stop the integration."""
        self.n_rhs += 1
        try:
            c = self.me.c
            st = self._set_time(c, t)
            if st > 1:
                raise _CallbackFailed(self.names["set_time"], st)
            if self.discrete:
                np.ctypeslib.as_array(self._data(ydot), (1,))[:] = 0.0
                return 0
            st = self._set_x(c, self._data(y), self.nx)
            if st > 1:
                raise _CallbackFailed(self.names["set_x"], st)
            st = self._get_dx(c, self._data(ydot), self.nx)
            if st == 2:
                return 1
            if st > 1:
                raise _CallbackFailed(self.names["get_dx"], st)
            return 0
        except Exception as exc:  # noqa: BLE001 - reported when CVode returns
            return self._fail_in_callback(exc)

    def _g(self, t, y, gout, user_data):
        """Root function: the event indicators at (t, y)."""
        try:
            c = self.me.c
            st = self._set_time(c, t)
            if st > 1:
                raise _CallbackFailed(self.names["set_time"], st)
            if not self.discrete:
                st = self._set_x(c, self._data(y), self.nx)
                if st > 1:
                    raise _CallbackFailed(self.names["set_x"], st)
            st = self._get_z(c, gout, self.nz)
            if st > 1:
                raise _CallbackFailed(self.names["get_z"], st)
            return 0
        except Exception as exc:  # noqa: BLE001
            return self._fail_in_callback(exc)

    def _count_steps(self) -> None:
        self._get_num_steps(self.solver.cvode_mem, ctypes.byref(self._count))
        self.n_steps += self._count.value - self._counted
        self._counted = self._count.value

    def advance(self, t: float, tout: float) -> tuple[bool, np.ndarray | None, float]:
        """Integrate from the solver's time (``t``) to ``tout`` (a stop time);
        the FMU is left at the time and states reached.  Returns (root found,
        root info, time reached).  Raises _CallbackFailed or RuntimeError."""
        s, sd, c = self.solver, self.sd, self.me.c
        mem = s.cvode_mem
        self.failure = None
        s.error_info = None
        self._set_stop_time(mem, tout)
        flag = sd.CVode(mem, tout, s.x, ctypes.byref(self._tret), sd.CV_NORMAL)
        tret = self._tret.value
        self._count_steps()
        if flag < 0:
            if self.failure is not None:
                raise self.failure
            info = s.error_info
            msg = f"{info[3]} (CVode flag {flag}, in {info[1]})" if info else f"CVode flag {flag}"
            raise RuntimeError(msg)
        # the FMU holds the last evaluated point: give it the one returned
        st = self._set_time(c, tret)
        if st > 1:
            raise _CallbackFailed(self.names["set_time"], st)
        if not self.discrete:
            st = self._set_x(c, s.px, self.nx)
            if st > 1:
                raise _CallbackFailed(self.names["set_x"], st)
        if flag == _CV_ROOT_RETURN:
            self._roots[:] = 0
            sd.CVodeGetRootInfo(mem, self._p_roots)
            return True, self._roots[:self.nz].copy(), tret
        return False, None, tret

    def reset(self, t: float, nominals_changed: bool = False) -> None:
        """CVodeReInit at t from the FMU's states (after an event or a restore)."""
        s = self.solver
        if not self.discrete:
            s.get_x(s.px, self.nx)
        if nominals_changed:
            self._tolerances()
        self._count_steps()
        self._assert(self.sd.CVodeReInit(s.cvode_mem, t, s.x), "CVodeReInit")
        self._counted = 0

    def close(self) -> None:
        self.solver = None  # fmpy's __del__ frees the CVode memory


@dataclass
class _Saved:
    """An ME component's saved state (rollback): the FMU state and the master's bookkeeping."""

    fmu_state: object
    time: float
    next_defined: bool
    next_time: float
    n_events: int
    mode: str  # "event" or "continuous" when saved


@dataclass
class MeStats:
    """Work of one ME component over a run (``Result.me_stats``)."""

    interface: str = "me"
    rtol: float = DEFAULT_RTOL
    macro_steps: int = 0
    integrations: int = 0  # CVode calls (intervals between events / communication points)
    cvode_steps: int = 0
    rhs_evaluations: int = 0
    resets: int = 0
    input_events: int = 0  # communication points where an input changed
    time_events: int = 0
    state_events: int = 0
    step_events: int = 0
    wall: float = 0.0  # seconds inside do_step

    def to_dict(self) -> dict:
        return dict(self.__dict__)


class MeComponent:
    """The master's side of one Model Exchange instance: mode bookkeeping,
    event handling and the CVode integration behind ``do_step``.

    Made by :meth:`cosim.instances.Lifecycle._load` for a component with
    ``interface="me"``, one per run (the FMU instance, a
    :class:`~cosim.component.FmuComponent`, may serve many runs);
    ``inst.do_step``, ``inst.get_state`` / ``set_state`` / ``free_state``
    and the input ports' set functions are its methods, so
    the schemes (:mod:`cosim.schemes`) and rollback (:mod:`cosim.rollback`)
    drive it like a Co-Simulation FMU.
    """

    def __init__(self, sim, inst, options: MeOptions):
        self.sim = sim
        self.inst = inst
        self.options = options
        md = inst.info.model_description
        self.prefix = inst.fmi
        self.nx = int(md.numberOfContinuousStates)
        self.nz = int(md.numberOfEventIndicators)
        self.needs_completed = bool(md.modelExchange.needsCompletedIntegratorStep)
        self.fmu = None
        self.c = None
        self.raw: dict = {}
        self.mode = "instantiated"  # instantiated, initialization, event, continuous
        self.time = sim.start_time
        self.next_defined = False
        self.next_time = math.inf
        self.solver: _Solver | None = None
        self.need_reset = True
        self.nominals_changed = False
        self.events: list = []  # cosim.results.Event of this component
        self.pending_termination: str | None = None  # asked during initialization
        self.stats = MeStats(rtol=options.rtol)
        self._snapshots: list[list] = []  # per wrapped input port: last values set
        self._enter = ctypes.c_int(0) if self.prefix == "fmi2" else ctypes.c_bool(False)
        self._term = ctypes.c_int(0) if self.prefix == "fmi2" else ctypes.c_bool(False)

    # ------------------------------------------------------------------ loading

    def attach(self, component) -> None:
        """The instantiated :class:`~cosim.component.FmuComponent` (fmpy FMU2Model / FMU3Model)."""
        self.fmu = component.fmu
        self.c = component.handle
        self.raw = component.functions
        self.mode = "instantiated"

    def input_setter(self, port, raw_set):
        """The set function of an input port (FMI 2.0 argument list): a value
        that differs from the last one set is an event at this communication
        point (see the module docstring); an unchanged one is not set again."""
        last: list = [None]
        self._snapshots.append(last)
        strings = port.type == "String"
        real = port.type in ("Real", "Float64", "Float32")
        view = port.view
        info = self.inst.info
        names = None

        def setter(c, vr, n, vals):
            snap = tuple(vals) if strings else bytes(vals)
            if snap == last[0]:
                return 0
            if real and not np.all(np.isfinite(view)):
                nonlocal names
                if names is None:
                    by_vr = {v.value_reference: v.name for v in info.variables.values() if v.causality == "input"}
                    names = [by_vr.get(r, f"#{r}") for r in list(vr)[:n]]
                bad = [f"'{names[i]}' = {float(view[i])!r}" for i in range(n) if not math.isfinite(view[i])]
                self._fail(port.set_call, None, f"input {', '.join(bad)} is not finite; a Model Exchange "
                           "component cannot integrate it (the value is refused before it reaches the FMU)")
            changed_in_run = self.mode in ("event", "continuous")
            if self.mode == "continuous":
                self._enter_event_mode()
            st = raw_set(c, vr, n, vals)
            if st > 1:
                return st
            last[0] = snap
            if changed_in_run:
                self.stats.input_events += 1
                self._iterate("input")
            return st

        return setter

    def set_by_name(self, set_value, name: str, value) -> None:
        """A hand-set input (``Simulation.set_input``): an event as a changed
        connected input is; ``set_value`` is the master's setter by name."""
        var = self.inst.info.variables[name]
        if var.base == "Real" and not (isinstance(value, (int, float)) and math.isfinite(float(value))):
            self._fail(f"{self.prefix}Set{'Float64' if self.prefix == 'fmi3' else 'Real'}", None,
                       f"input '{name}' = {value!r} is not finite; a Model Exchange component cannot integrate it")
        in_run = self.mode in ("event", "continuous")
        if self.mode == "continuous":
            self._enter_event_mode()
        set_value(self.inst, name, value)
        for snap in self._snapshots:  # connected ports re-set their values next time
            snap[0] = None
        if in_run:
            self.stats.input_events += 1
            self._iterate("input")

    # ------------------------------------------------------------------ modes

    def entered_initialization(self) -> None:
        self.mode = "initialization"

    def exited_initialization(self, t0: float) -> None:
        """After exitInitializationMode the FMU is in Event Mode: the initial event iteration."""
        self.mode = "event"
        self.time = t0
        self._iterate("initial")

    def _call(self, name: str, *args):
        """An fmpy wrapper call; a failure becomes the master's FmuCallError."""
        try:
            return getattr(self.fmu, name)(*args)
        except FMICallException as exc:
            self._fail(exc.function, exc.status, f"returned {_status(exc.status, self.prefix)}")

    def _enter_event_mode(self) -> None:
        self._call("enterEventMode")
        self.mode = "event"

    def _iterate(self, why: str) -> None:
        """The event iteration at the FMU's current time (in Event Mode)."""
        update = "newDiscreteStates" if self.prefix == "fmi2" else "updateDiscreteStates"
        for _ in range(self.options.max_event_iterations):
            needed, terminate, nominals, _values, defined, next_time = self._call(update)
            if nominals:
                self.nominals_changed = True
            self.next_defined, self.next_time = bool(defined), (float(next_time) if defined else math.inf)
            if terminate:
                self._terminate(f"{self.prefix}{update[0].upper()}{update[1:]} set terminateSimulation "
                                f"at t = {self.time:.9g} ({why} event)")
                return
            if not needed:
                break
        else:
            self._fail(f"{self.prefix}{update[0].upper()}{update[1:]}", None,
                       f"the event iteration at t = {self.time:.9g} ({why} event) did not converge: "
                       f"newDiscreteStatesNeeded after {self.options.max_event_iterations} iterations")
        self.need_reset = True

    def _leave_event_mode(self) -> None:
        self._call("enterContinuousTimeMode")
        self.mode = "continuous"
        self.need_reset = True

    # ------------------------------------------------------------------ termination and failure

    def _terminate(self, reason: str) -> None:
        """The FMU asked to end the simulation at ``self.time`` (see the module docstring)."""
        sim = self.sim
        if not sim._initialized:
            self.pending_termination = reason
            return
        step_start = self._step_start
        if step_start is not None and self._at_end(self.time):
            if sim._term_request is None:  # the step to the communication point is complete
                sim._term_request = (self.inst, step_start, 0, reason)
            self._ended_at_point = True
            return
        # inside the step: the run ends at its start, the last communication
        # point; at an input event (no step under way): at this point
        raise _Terminated(self.inst, step_start if step_start is not None else self.time, reason)

    def _fail(self, call: str, status: int | None, reason: str):
        t = self._step_start if self._step_start is not None else self.time
        self.sim._fail(self.inst, call, status, t, reason)

    # ------------------------------------------------------------------ stepping

    _step_start: float | None = None
    _step_end: float = 0.0
    _tol: float = 0.0
    _ended_at_point = False

    def _at_end(self, t: float) -> bool:
        return t >= self._step_end - self._tol

    def do_step(self, c, t: float, h: float, no_set_prior: int = 1) -> int:
        """Integrate from t to t + h with held inputs (the module docstring);
        0 (fmi2OK).  Failures raise the master's FmuCallError; termination
        raises the master's _Terminated (or, at t + h, notes the request)."""
        import time as _time

        wall0 = _time.perf_counter()
        self._step_start = t
        t_end = t + h
        self._step_end = t_end
        tol = self._tol = _REL * max(abs(t), abs(t_end), h)
        stats = self.stats
        stats.macro_steps += 1
        nsp = 1 if (no_set_prior and self.sim.on_discard != "retry" and self.sim.step_control is None) else 0
        try:
            if abs(self.time - t) > tol:  # the master's time and the FMU's agree (1e-9 relative)
                self._fail(f"{self.prefix}SetTime", None, f"the Model Exchange component is at t = {self.time:.17g}, "
                           f"asked to step from t = {t:.17g}")
            if self.mode == "event":
                self._leave_event_mode()
            if self.solver is None or self.need_reset:
                self._reset(max(t, self.time))
            time = max(t, self.time)  # (a time event just after t was handled at t, at its own time)
            while True:
                target, time_event = t_end, False
                if self.next_defined and self.next_time <= t_end + tol:
                    time_event = True  # within tol of the communication point: handled there
                    if self.next_time < t_end - tol:
                        target = max(self.next_time, time)
                root, roots, reached = False, None, target
                if target - time > _tiny(target):
                    stats.integrations += 1
                    try:
                        root, roots, reached = self.solver.advance(time, target)
                    except _CallbackFailed as exc:
                        self._fail(exc.call, exc.status, f"returned {_status(exc.status, self.prefix)} during the "
                                   f"integration from t = {time:.9g} towards t = {target:.9g}")
                    except RuntimeError as exc:
                        self._fail("CVode", None, f"the integration from t = {time:.9g} towards t = {target:.9g} "
                                   f"failed: {exc}")
                    time = reached if root else target
                else:
                    time = target
                    self._raw_set_time(time)
                if root and reached < target:
                    time_event = False  # the root comes first; the time event stays due
                elif time_event and self.next_time > time:
                    # due just after the communication point (within tol): handled there, at the time the
                    # FMU asked for (the states are not moved over that interval, at most 1e-9 relative)
                    time = self.next_time
                    self._raw_set_time(time)
                self.time = time
                step_event = False
                if self.needs_completed:
                    step_event, terminate = self._completed(nsp)
                    if terminate:
                        self._terminate(f"{self.prefix}CompletedIntegratorStep set terminateSimulation "
                                        f"at t = {time:.9g}")
                        break  # (a request inside the step has raised)
                if root or time_event or step_event:
                    kinds = [k for k, on in (("time", time_event), ("state", root), ("step", step_event)) if on]
                    stats.time_events += time_event
                    stats.state_events += root
                    stats.step_events += step_event
                    self._record_event(time, kinds, roots if root else None)
                    self._enter_event_mode()
                    self._iterate("+".join(kinds))
                    if self._ended_at_point:
                        break
                    if t_end - time <= _tiny(t_end):
                        break  # at the communication point: Event Mode is left (and the solver reset) by the next step
                    self._leave_event_mode()
                    self._reset(time)
                if t_end - time <= _tiny(t_end):
                    break
            if self.time < t_end and not self._ended_at_point:
                self._raw_set_time(t_end)  # within a few ulp of it: the FMU's time is the point
                self.time = t_end
            return 0
        finally:
            self._step_start = None
            self._ended_at_point = False
            stats.wall += _time.perf_counter() - wall0

    def _reset(self, t: float) -> None:
        """A new solver, or CVodeReInit, at t from the FMU's states."""
        try:
            if self.solver is None:
                self.time = t
                self.solver = _Solver(self)
            else:
                self.solver.reset(t, self.nominals_changed)
                self.stats.resets += 1
        except _CallbackFailed as exc:
            self._fail(exc.call, exc.status, f"returned {_status(exc.status, self.prefix)} at t = {t:.9g} "
                       "(reading the continuous states for the solver)")
        except RuntimeError as exc:
            self._fail("CVode", None, f"the solver could not be (re)initialized at t = {t:.9g}: {exc}")
        self.need_reset = self.nominals_changed = False

    def _raw_set_time(self, t: float) -> None:
        st = self.raw[f"{self.prefix}SetTime"](self.c, t)
        if st > 1:
            self._fail(f"{self.prefix}SetTime", st, f"returned {_status(st, self.prefix)} at t = {t:.9g}")

    def _completed(self, nsp: int) -> tuple[bool, bool]:
        f = self.raw[f"{self.prefix}CompletedIntegratorStep"]
        st = f(self.c, nsp, ctypes.byref(self._enter), ctypes.byref(self._term))
        if st > 1:
            self._fail(f"{self.prefix}CompletedIntegratorStep", st, f"returned {_status(st, self.prefix)}")
        return bool(self._enter.value), bool(self._term.value)

    def _record_event(self, t: float, kinds: list[str], roots) -> None:
        from .results import Event

        indicators = () if roots is None else tuple(int(i) for i in np.flatnonzero(roots))
        directions = () if roots is None else tuple(int(roots[i]) for i in indicators)
        self.events.append(Event(component=self.inst.name, time=t, kind="+".join(kinds),
                                 indicators=indicators, directions=directions))

    # ------------------------------------------------------------------ FMU state (rollback)

    def get_state(self) -> _Saved:
        getter = "getFMUstate" if self.prefix == "fmi2" else "getFMUState"
        state = getattr(self.fmu, getter)()
        return _Saved(state, self.time, self.next_defined, self.next_time, len(self.events), self.mode)

    def set_state(self, saved: _Saved) -> None:
        """Restore a saved state.  FMUs differ in whether the mode (Event /
        Continuous-Time) is part of their state, so the FMU is first brought to
        the mode it was saved in (legal both ways: in Event Mode the event
        iteration is always complete here); after the restore it is in that
        mode either way."""
        if saved.mode != self.mode:
            if saved.mode == "event":
                self._enter_event_mode()
            else:
                self._leave_event_mode()
        setter = "setFMUstate" if self.prefix == "fmi2" else "setFMUState"
        getattr(self.fmu, setter)(saved.fmu_state)
        self.mode = saved.mode
        self.time = saved.time
        self.next_defined, self.next_time = saved.next_defined, saved.next_time
        del self.events[saved.n_events:]
        for snap in self._snapshots:  # the next input set is an event at the restart point
            snap[0] = None
        self.need_reset = True

    def free_state(self, saved: _Saved) -> None:
        freer = "freeFMUstate" if self.prefix == "fmi2" else "freeFMUState"
        getattr(self.fmu, freer)(saved.fmu_state)

    def close(self) -> None:
        if self.solver is not None:
            self.stats.cvode_steps = self.solver.n_steps
            self.stats.rhs_evaluations = self.solver.n_rhs
            self.solver.close()
            self.solver = None

    def stats_dict(self) -> dict:
        if self.solver is not None:
            self.stats.cvode_steps = self.solver.n_steps
            self.stats.rhs_evaluations = self.solver.n_rhs
        return self.stats.to_dict()


def _tiny(t: float) -> float:
    """Intervals shorter than this are not integrated (CVode refuses
    ``tout`` too close to ``t``)."""
    return 8 * np.finfo(float).eps * max(1.0, abs(t))


def _status(status: int | None, prefix: str) -> str:
    from .failures import _status_name

    return _status_name(status, prefix)
