"""The stepping schemes of the master: Jacobi and Gauss-Seidel, single-rate
and multi-rate (see :mod:`cosim.master` for what each computes).

There are two paths.  :meth:`Schemes.step` holds THE hot loop: the plain
fixed-step case (no multi-rate, no loop iteration, no step rejection or
error control, no call timeout), written for speed - per instance one
precomputed tuple (:meth:`Schemes._hot`) unpacked in the loop, the raw C
functions called directly, Real values gathered from and written to the
shared buffer without copies, one NaN test per macro step, the row
recorded inline.  Every other case goes through :meth:`Schemes._step_generic`
and the per-instance helpers ``_put`` / ``_do`` / ``_get`` (which also mark
calls for the watchdog and hand a discard to the caller): one macro step,
single- or multi-rate, is :meth:`Schemes._attempt`, which is also the
attempt that step rejection and error control (:mod:`cosim.rollback`)
restore and repeat.
"""
from __future__ import annotations

import time as _time

import numpy as np

from .failures import _Terminated
from .ports import _Instance
from .watchdog import CallTimeout


class Schemes:
    """Mixin of :class:`~cosim.master.Simulation`: the macro step."""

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
                if self._multirate:  # (no step rejection with multi-rate)
                    self._attempt(t0 + k * h, h, k)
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
        if self.algorithm == "jacobi":
            active = [i for i in ordered if k % i.multiple == 0] if multi else ordered
            for inst in active:
                self._put(inst, t)
            for inst in active:
                if not self._do(inst, t, inst.multiple * h):
                    return inst
            for inst in ordered:
                if not multi or (k + 1) % inst.multiple == 0:
                    self._get(inst, t)
            for g in self.loops:
                self._iterate_loop(g, t + h)
        else:
            last = self._last_in_loop
            for inst in ordered:
                if not multi or k % inst.multiple == 0:
                    self._put(inst, t)
                    if not self._do(inst, t, inst.multiple * h):
                        return inst
                if not multi or (k + 1) % inst.multiple == 0:
                    self._get(inst, t)
                if inst.name in last:
                    self._iterate_loop(last[inst.name], t + h)
        s = np.add.reduce(self._buf)
        if s != s:
            for inst in ordered:
                self._check_nan(inst, t, "fmi2DoStep", t + h)
        return None
