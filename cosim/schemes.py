"""The stepping schemes of the master: Jacobi and Gauss-Seidel, single-rate
and multi-rate (see :mod:`cosim.master` for what each computes).

There are two paths.

The hot loop
------------
:meth:`Schemes.step` holds THE hot loop, for the plain fixed-step case (no
multi-rate, no loop iteration, no step rejection or error control, no call
timeout).  It runs a *plan*: a flat list of operations, built once per
simulation by :meth:`Schemes._plan`, each a tuple
``(kind, inst, c, func, vr, n, vals, idx, view, port)`` whose ``kind`` is

- ``PUT_REAL``: gather the Real inputs of ``inst`` from the shared buffer
  (``np.take(buf, idx, out=view)``) and set them (``func``: fmi2SetReal);
- ``DO``: ``func`` (fmi2DoStep) from t by h;
- ``GET_REAL``: get the Real outputs of ``inst`` (``func``: fmi2GetReal)
  straight into their slots of the buffer (``vals`` lies over it);
- ``PUT`` / ``GET``: any other port (Integer, Boolean, String, Float32,
  ...) through :meth:`~cosim.ports.PortIO._put_port` /
  :meth:`~cosim.ports.PortIO._get_port`.

The ORDER of the plan is the scheme, so one loop runs both:

- Jacobi: every put, then every doStep, then every get
  (``put a, put b, ..., do a, do b, ..., get a, get b, ...``);
- Gauss-Seidel: per component in stepping order put, doStep, get
  (``put a, do a, get a, put b, do b, get b, ...``).

Gauss-Seidel over components with one Real input port and one Real output
port at most (every shipped system) runs the same calls in the same order
from a *fused* plan, one tuple per component (:meth:`Schemes._fused_plan`):
a third of the loop's iterations.

Within a component its Real port comes first, then the others.  The plan is
flat, with an int kind and the C functions and ctypes arguments already in
the tuple, for speed: per operation one tuple unpacking and one or two int
comparisons, no attribute lookups, no per-step branching on the scheme.
After the plan, per macro step: one NaN test of the buffer (on a NaN the
first component in stepping order with a NaN output is named), the row
recorded inline, and an FMI 3.0 terminateSimulation request honoured.

The plan for a compiled executor
--------------------------------
:meth:`Schemes.executor_plan` gives the same plan with the raw C side of
every operation: the FMI function's name and C address and the instance
handle, from the component (:class:`cosim.component.FmuComponent`, the one
place that holds them), and the port's value references and value arrays
(the REAL outputs' arrays lie over the shared buffer, the REAL inputs are
gathered from the buffer slots ``idx``).  The compiled executor
(:mod:`cosim.executor`, ``cosim/executor.c``) runs the macro steps from it
(one plan per step, the row recorded after each) and hands back to
:meth:`Schemes._step_compiled` at any status above fmi2Warning, a NaN, an
FMI 3.0 terminateSimulation request or a full rows array, which does there
what the Python loop does (the same calls of ``_fail``, ``_step_failed``,
``_check_nan``); :meth:`Schemes.step` takes that path when
``Simulation(executor=...)`` allows it and the plan has DO, PUT_REAL and
GET_REAL operations only (other types, and Model Exchange, stay on the
Python loop).  A multi-rate plan (step multiples, no loop iteration, step
rejection, step control or call timeout) runs in C as well, each operation
with its component's multiple under the rule of :meth:`Schemes._attempt`;
without C it takes the generic path.  A DO of a Model Exchange component is the master's CVode
integration and its input sets may be events (``function`` 0: Python only).

The generic path
----------------
Every other case goes through :meth:`Schemes._step_generic`: one macro step,
single- or multi-rate, is :meth:`Schemes._attempt`, which is also the
attempt that step rejection and error control (:mod:`cosim.rollback`)
restore and repeat.  It runs the SAME plan, so the order of the calls is
written once, in :meth:`Schemes._plan`; per operation it adds what the hot
loop leaves out: the multi-rate tests (a component with step multiple m puts
and steps when ``k % m == 0`` and gets when ``(k + 1) % m == 0``), the
watchdog's mark of each call, a discard handed back to the caller
(``_do``), and LOOP operations, which iterate an algebraic loop (Jacobi:
after every get; Gauss-Seidel: after the get of the loop's last member in
stepping order).  A plain simulation has no loops, so the hot loop never
meets a LOOP operation.
"""
from __future__ import annotations

import time as _time
from typing import NamedTuple

import numpy as np

from .executor import (EXEC_DONE, EXEC_FULL, EXEC_NAN, EXEC_TERM, OP_DO, OP_GET_REAL, OP_PUT_REAL, CompiledPlan,
                       ExecutorUnavailable, available, executor_mode, library)
from .failures import _Terminated
from .ports import REAL, _Instance
from .watchdog import CallTimeout

#: operation kinds of a plan (see the module docstring)
DO, GET_REAL, PUT_REAL, PUT, GET, LOOP = range(6)


class ExecutorOp(NamedTuple):
    """One operation of :meth:`Schemes.executor_plan` (see the module docstring)."""

    kind: int  # DO, GET_REAL, PUT_REAL, PUT or GET
    component: str
    call: str  # the FMI function, e.g. "fmi2DoStep", "fmi3GetFloat64"
    function: int  # its C address (0: done in Python, a Model Exchange DO)
    handle: int  # the instance pointer (fmi2Component / fmi3Instance)
    vr: object  # ctypes array of value references (None for DO)
    n: int
    vals: object  # ctypes value array (REAL outputs: over the shared buffer)
    idx: np.ndarray | None  # PUT_REAL: the buffer slots gathered into vals
    port: object  # the cosim.ports._Port (None for DO)


class Schemes:
    """Mixin of :class:`~cosim.master.Simulation`: the macro step."""

    def executor_plan(self) -> list[ExecutorOp]:
        """The plain fixed-step plan with the raw C side of every operation, for a
        compiled executor (see the module docstring); after :meth:`initialize`.

        Raises
        ------
        RuntimeError
            Before initialization or after close, or when the simulation does not
            run the fixed plan (loop iteration, step rejection, step control or a
            call timeout need the generic path; multi-rate runs the fixed plan,
            each operation with its component's step multiple).
        """
        if not self._initialized or self._closed:
            raise RuntimeError("executor_plan() needs an initialized simulation that is not closed")
        if not self._fixed_plan:
            raise RuntimeError(f"{self.system.label}: this simulation needs the generic path (loop iteration, "
                               "step rejection, step control or a call timeout): no executor plan")
        plan = self._plan_cache
        if plan is None:
            plan = self._plan_cache = self._plan()
        ops = []
        for kind, inst, _c, _f, _vr, _n, _vals, _idx, _view, port in plan:
            comp = self._components[inst.name]
            if kind == DO:
                call = f"{inst.fmi}DoStep"
                ops.append(ExecutorOp(kind, inst.name, call, 0 if inst.me is not None else comp.address(call),
                                      comp.handle, None, 0, None, None, None))
            else:
                put = kind in (PUT_REAL, PUT)
                call = port.set_call if put else port.get_call
                python = put and inst.me is not None  # an ME input set may be an event (cosim.me)
                ops.append(ExecutorOp(kind, inst.name, call, 0 if python else comp.address(call), comp.handle,
                                      port.vr, port.n, port.vals, port.where if put else None, port))
        return ops

    def _plan(self) -> list[tuple]:
        """The operations of one macro step, in scheme order (see the module
        docstring); with algebraic loops a LOOP operation (its group in the
        last field) iterates a loop where the scheme has all its members stepped."""
        def puts(inst: _Instance) -> list[tuple]:
            return [(PUT_REAL, inst, inst.c, p.func, p.vr, p.n, p.vals, p.where, p.view, p) if p.kind == REAL
                    else (PUT, inst, None, None, None, 0, None, None, None, p) for p in inst.in_ports]

        def gets(inst: _Instance) -> list[tuple]:
            return [(GET_REAL, inst, inst.c, p.func, p.vr, p.n, p.vals, None, None, p) if p.kind == REAL
                    else (GET, inst, None, None, None, 0, None, None, None, p) for p in inst.out_ports]

        def do(inst: _Instance) -> list[tuple]:
            return [(DO, inst, inst.c, inst.do_step, None, 0, None, None, None, None)]

        def loop(group) -> tuple:
            return (LOOP, None, None, None, None, 0, None, None, None, group)

        ordered = self._ordered
        if self.algorithm == "jacobi":
            return ([op for i in ordered for op in puts(i)] + [op for i in ordered for op in do(i)]
                    + [op for i in ordered for op in gets(i)] + [loop(g) for g in self.loops])
        last = self._last_in_loop
        return [op for i in ordered
                for op in puts(i) + do(i) + gets(i) + ([loop(last[i.name])] if i.name in last else [])]

    def _fused_plan(self, plan: list[tuple]) -> list[tuple]:
        cached = self._fused_cache
        if cached is not None and cached[0] is plan:
            return cached[1]
        fused = self._fuse()
        self._fused_cache = (plan, fused)
        return fused

    def _fuse(self) -> list[tuple]:
        """Gauss-Seidel over components whose ports are one Real input port and one
        Real output port at most (the usual case): the plan with each component's
        put, doStep and get in one tuple (the same calls in the same order, fewer
        iterations of the hot loop); empty when that does not apply."""
        if self.algorithm != "gauss-seidel":
            return []
        fused = []
        for inst in self._ordered:
            if any(p.kind != REAL for p in inst.in_ports + inst.out_ports) or len(inst.in_ports) > 1 \
                    or len(inst.out_ports) > 1:
                return []
            pin = inst.in_ports[0] if inst.in_ports else None
            pout = inst.out_ports[0] if inst.out_ports else None
            fused.append((inst, inst.c, inst.do_step,
                          pin.n if pin else 0, pin and pin.func, pin and pin.vr, pin and pin.vals,
                          pin and pin.where, pin and pin.view,
                          pout.n if pout else 0, pout and pout.func, pout and pout.vr, pout and pout.vals,
                          pin and pin.set_call, pout and pout.get_call))
        return fused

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
            compiled = None
            if self._fixed_plan:
                if self._plan_cache is None:
                    self._plan_cache = self._plan()
                compiled = self._compiled_plan(self._plan_cache)
            if compiled is not None:  # multi-rate in C (cosim.executor)
                return self._step_compiled(n, *compiled)
            return self._step_generic(n)
        wall0 = _time.perf_counter()
        h = self.step_size
        t0 = self.start_time
        buf = self._buf
        take = buf.take
        nan_sum = np.add.reduce
        plan = self._plan_cache
        if plan is None:
            plan = self._plan_cache = self._plan()
        compiled = self._compiled_plan(plan)
        if compiled is not None:  # the same loop in C (cosim.executor)
            return self._step_compiled(n, *compiled)
        fused = self._fused_plan(plan)
        ordered = self._ordered
        fail = self._fail
        step_failed = self._step_failed
        put_port, get_port = self._put_port, self._get_port
        try:
            for _ in range(n):
                t = t0 + self._k * h
                # the hot loop: the plan's order is the scheme (module docstring)
                for (inst, c, do_step, n_in, set_real, in_vr, in_vals, idx, view, n_out, get_real, out_vr,
                     out_vals, set_call, get_call) in fused:
                    if n_in:
                        take(idx, out=view)
                        st = set_real(c, in_vr, n_in, in_vals)
                        if st > 1:
                            fail(inst, set_call, st, t)
                    st = do_step(c, t, h, 1)
                    if st > 1:
                        step_failed(inst, st, t)
                    if n_out:
                        st = get_real(c, out_vr, n_out, out_vals)
                        if st > 1:
                            fail(inst, get_call, st, t)
                for kind, inst, c, func, vr, nv, vals, idx, view, port in plan if not fused else ():
                    if kind == DO:
                        st = func(c, t, h, 1)
                        if st > 1:
                            step_failed(inst, st, t)
                    elif kind == GET_REAL:
                        st = func(c, vr, nv, vals)
                        if st > 1:
                            fail(inst, port.get_call, st, t)
                    elif kind == PUT_REAL:
                        take(idx, out=view)
                        st = func(c, vr, nv, vals)
                        if st > 1:
                            fail(inst, port.set_call, st, t)
                    elif kind == PUT:
                        put_port(inst, port, t)
                    else:
                        get_port(inst, port, t)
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
                if self._term_request is not None:  # an FMU asked to end after a completed step (FMI 3.0 CS, ME)
                    raise _Terminated(self._term_request[0], self.time, self._term_request[3])
        except _Terminated as end:
            self._terminated(end)
        self._wall += _time.perf_counter() - wall0
        return self.time

    # ------------------------------------------------------------------ the compiled executor

    def _choose_executor(self, executor: str | None) -> None:
        """Set ``self.executor`` (``Simulation(executor=...)``, see :mod:`cosim.executor`);
        ``"c"`` refuses here a simulation or a machine it cannot run on."""
        self.executor = executor_mode(executor)
        self._compiled_cache: tuple | None = None  # (plan, (CompiledPlan, ops) or None)
        if self.executor == "python":
            return
        why = self._executor_refusal()
        if self.executor == "auto":
            if why is None:
                available()  # load (or build) the library now, with the setup, not in the first step
            return
        if why is not None:
            raise ValueError(f"{self.system.label}: executor='c' cannot run this simulation: {why} "
                             "(executor='auto' runs it on the Python plan)")
        try:
            library()
        except ExecutorUnavailable as exc:
            raise ExecutorUnavailable(f"{self.system.label}: executor='c': the compiled executor is not available "
                                      f"here: {exc}") from None

    def _executor_refusal(self) -> str | None:
        """Why the compiled executor cannot run this simulation's plan (None: it can)."""
        if not self._fixed_plan:
            return "it needs the generic path (loop iteration, step rejection, step control or a call timeout)"
        me = [i.name for i in self._instances if i.interface == "me"]
        if me:
            return f"{', '.join(me)} run{'s' if len(me) == 1 else ''} through Model Exchange (integrated in Python)"
        # (C passes nValues = nValueReferences: scalar Real ports only, no arrays)
        other = [f"{i.name} {p.type} {'input' if p in i.in_ports else 'output'}s" for i in self._instances
                 for p in i.in_ports + i.out_ports if p.kind != REAL or len(p.vr) != p.n]
        if other:
            return f"it runs Real (Float64) connections only, not {', '.join(other)}"
        return None

    def _prepare_executor(self) -> None:
        """At the end of :meth:`initialize`: pack the plan for C now (setup, not the first step)."""
        if self.executor != "python" and self._executor_refusal() is None:
            if self._plan_cache is None:
                self._plan_cache = self._plan()
            self._compiled_plan(self._plan_cache)

    def _compiled_plan(self, plan: list[tuple]) -> tuple | None:
        """(CompiledPlan, executor ops) of ``plan`` when the compiled executor runs it, else None."""
        cached = self._compiled_cache
        if cached is not None and cached[0] is plan:
            return cached[1]
        compiled = None
        if self.executor != "python" and self._executor_refusal() is None and (self.executor == "c" or available()):
            kinds = {DO: OP_DO, GET_REAL: OP_GET_REAL, PUT_REAL: OP_PUT_REAL}
            ops = self.executor_plan()
            packed = [(kinds[o.kind], o.call.startswith("fmi3"), o.function, o.handle, o.vr, o.n, o.vals, o.idx,
                       self._by_name[o.component].multiple) for o in ops]
            compiled = (CompiledPlan(packed, self._buf, self.start_time, self.step_size),
                        [(self._by_name[o.component], o.kind, o.call) for o in ops])
        self._compiled_cache = (plan, compiled)
        return compiled

    def _step_compiled(self, n: int, compiled: CompiledPlan, ops: list[tuple]) -> float:
        """:meth:`step` through the compiled executor: the C loop runs the steps; here what
        the Python loop does where C hands back (a failed call, a termination request, a
        NaN, a full rows array), with the same calls and messages."""
        wall0 = _time.perf_counter()
        h, t0 = self.step_size, self.start_time
        k_end = self._k + n
        op, stop = 0, False
        run = compiled.run
        try:
            while True:
                ev = compiled.execute(self._rows, self._n_rows, self._k, k_end, op, stop)
                self._k, self._n_rows, op = run.k, run.n_rows, run.op
                if ev == EXEC_DONE:
                    if self._term_request is not None:  # an FMU asked to end after a completed step
                        raise _Terminated(self._term_request[0], self.time, self._term_request[3])
                    break
                if ev == EXEC_FULL:
                    self._rows = np.concatenate([self._rows, np.empty_like(self._rows)])
                    continue
                t = t0 + self._k * h
                if ev == EXEC_NAN:  # the rest of the step as the Python loop does it
                    for inst in self._ordered:
                        self._check_nan(inst, t, "fmi2DoStep")
                    self._k += 1
                    self._record(t0 + self._k * h)
                    if self._term_request is not None:
                        raise _Terminated(self._term_request[0], self.time, self._term_request[3])
                    if self._k == k_end:
                        break
                    op = 0
                    continue
                inst, kind, call = ops[op]
                st = run.status
                if ev == EXEC_TERM:  # as cosim.instances._fmi3_do_step notes it
                    if self._term_request is None:
                        self._term_request = (inst, t, st, "fmi3DoStep set terminateSimulation")
                    stop = True
                    if st <= 1:
                        op += 1  # the rest of the step, then back here
                        continue
                if kind == DO:  # EXEC_STATUS (or a termination request with it)
                    self._step_failed(inst, st, t)
                self._fail(inst, call, st, t)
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
                if self._multirate:  # (no step rejection with multi-rate)
                    self._attempt(t0 + k * h, h, k)
                else:
                    self._advance(t0, unit, k * size, size, 0)
                self._k = k + 1
                self._record(t0 + self._k * h)
                if self._term_request is not None:  # an FMU asked to end after a completed step (FMI 3.0 CS, ME)
                    raise _Terminated(self._term_request[0], self.time, self._term_request[3])
        except _Terminated as end:
            self._terminated(end)
        except CallTimeout:
            self._timed_out(self.time)
        finally:
            if wd is not None:
                wd.active = False
        self._wall += _time.perf_counter() - wall0
        return self.time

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

    def _attempt(self, t: float, h: float, k: int = 0) -> _Instance | None:
        """One macro step from t by h: set inputs, step, get outputs, in the
        order of the algorithm; the component that discarded, or None.

        Multi-rate: ``k`` is the macro step index; a component with step
        multiple m steps (by ``m h``) only when ``k % m == 0`` and shows its
        outputs only when ``(k + 1) % m == 0``.  Single-rate every multiple
        is 1, so every component steps by h (any k, e.g. the sub-steps of
        step rejection and error control).
        """
        ordered = self._ordered
        multi = self._multirate  # single-rate: skip the tests (every multiple is 1)
        plan = self._plan_cache
        if plan is None:
            plan = self._plan_cache = self._plan()
        for kind, inst, _c, _f, _vr, _n, _vals, _idx, _view, port in plan:
            if kind == LOOP:
                self._iterate_loop(port, t + h)
            elif kind == DO:
                if not multi or k % inst.multiple == 0:
                    if not self._do(inst, t, inst.multiple * h):
                        return inst
            elif kind == PUT_REAL or kind == PUT:
                if not multi or k % inst.multiple == 0:
                    self._put_marked(inst, port, t)
            elif not multi or (k + 1) % inst.multiple == 0:
                self._get_marked(inst, port, t)
        s = np.add.reduce(self._buf)
        if s != s:
            for inst in ordered:
                self._check_nan(inst, t, "fmi2DoStep", t + h)
        return None
