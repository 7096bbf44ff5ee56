"""The instances of a simulation: one :class:`~cosim.component.FmuComponent`
per system component, taken from the simulation's pool
(:class:`~cosim.component.Pool`; Model Exchange behind a
:class:`cosim.me.MeComponent`), the raw C functions the stepping loop calls
bound to the run's ports (FMI 3.0 adapted to the FMI 2.0 argument lists),
and the shutdown rules of FMI 2.0 (no call after fmi2Fatal, no
fmi2Terminate after fmi2Error, no dlclose).
"""
from __future__ import annotations

import ctypes
from typing import Callable

from fmpy.fmi1 import FMICallException

from .component import CallFailed
from .ports import _Instance


def _fmi2_arguments(func: Callable, port) -> Callable:
    """An FMI 3.0 get/set function ``(c, vr, nvr, values, nValues)`` of ``port`` with the
    FMI 2.0 argument list ``(c, vr, n, values)``: ``nvr`` is the port's number of value
    references, ``n`` its number of values (more when it holds an array); Binary
    ``(c, vr, nvr, sizes, values, nValues)`` with the port's ``sizes`` array."""
    nvr, sizes = port.nvr, port.sizes
    if sizes is not None:
        return lambda c, vr, n, v: func(c, vr, nvr, sizes, v, n)
    return lambda c, vr, n, v: func(c, vr, nvr, v, n)


class Lifecycle:
    """Mixin of :class:`~cosim.master.Simulation`: take the components from the
    pool (:mod:`cosim.component`), bind them to the run, give them back."""

    def _load(self, inst: _Instance) -> None:
        """Take the component of ``inst`` from the pool (a new instance, or a kept one reset)
        and bind its C functions to the run's ports."""
        fmi3 = inst.fmi == "fmi3"
        me = inst.interface == "me"
        if me:
            from .me import MeComponent

            inst.me = MeComponent(self, inst, self.me_options)
        try:
            comp = self._pool.acquire(inst.name, inst.path, inst.info, inst.interface, logging_on=self.logging_on,
                                      record=inst)
        except CallFailed as exc:
            raise self._error(inst, exc.call, exc.status, self.start_time, exc.reason) from exc
        self._components[inst.name] = comp
        inst.fmu = comp.fmu
        inst.callbacks, inst.log_key = comp.callbacks, comp.log_key
        inst.state = "instantiated"
        inst.c = comp.handle
        function = comp.function
        if me:  # the master integrates it: doStep, state and input setting are the MeComponent's
            m = inst.me
            m.attach(comp)
            inst.do_step = m.do_step
            inst.get_state, inst.set_state, inst.free_state = m.get_state, m.set_state, m.free_state
            for port in inst.out_ports:
                port.func = _fmi2_arguments(function(port.get_call), port) if fmi3 else function(port.get_call)
            for port in inst.in_ports:
                port.func = m.input_setter(port, _fmi2_arguments(function(port.set_call), port) if fmi3
                                           else function(port.set_call))
            return
        if fmi3:
            inst.do_step = self._fmi3_do_step(inst, function("fmi3DoStep"))
        else:
            inst.do_step = function("fmi2DoStep")
        inst.get_state, inst.set_state, inst.free_state = comp.get_state, comp.set_state, comp.free_state
        for port in inst.out_ports:
            port.func = _fmi2_arguments(function(port.get_call), port) if fmi3 else function(port.get_call)
        for port in inst.in_ports:
            port.func = _fmi2_arguments(function(port.set_call), port) if fmi3 else function(port.set_call)

    def _enter_initialization(self, inst: _Instance, t0: float) -> None:
        """fmi2SetupExperiment + fmi2EnterInitializationMode (FMI 3.0: fmi3EnterInitializationMode)."""
        mark = self._mark
        comp = self._components[inst.name]
        try:
            if inst.fmi == "fmi3":
                mark(inst, "fmi3EnterInitializationMode", t0)
            else:
                mark(inst, "fmi2SetupExperiment", t0)
                comp.setup_experiment(t0)
                mark(inst, "fmi2EnterInitializationMode", t0)
            comp.enter_initialization(t0)
        except FMICallException as exc:
            raise self._error(inst, exc.function, exc.status, t0, str(exc)) from exc
        inst.state = "initializing"
        if inst.me is not None:
            inst.me.entered_initialization()

    def _exit_initialization(self, inst: _Instance, t0: float) -> None:
        """fmi2ExitInitializationMode (FMI 3.0: fmi3ExitInitializationMode)."""
        try:
            self._mark(inst, f"{inst.fmi}ExitInitializationMode", t0)
            self._components[inst.name].exit_initialization()
        except FMICallException as exc:
            raise self._error(inst, exc.function, exc.status, t0, str(exc)) from exc
        inst.state = "initialized"
        if inst.me is not None:  # Model Exchange: now in Event Mode, the initial event iteration
            self._mark(inst, f"{inst.fmi}{'NewDiscreteStates' if inst.fmi == 'fmi2' else 'UpdateDiscreteStates'}", t0)
            inst.me.exited_initialization(t0)

    def _fmi3_do_step(self, inst: _Instance, f: Callable) -> Callable:
        """fmi3DoStep with the argument list of fmi2DoStep; a terminateSimulation
        request is noted in ``self._term_request``."""
        event, term, early, last = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()
        pe, pt, pr, pl = ctypes.pointer(event), ctypes.pointer(term), ctypes.pointer(early), ctypes.pointer(last)

        def do_step(c, t, h, no_set_prior):
            term.value = False  # an FMU that does not write the flag asks nothing
            st = f(c, t, h, no_set_prior, pe, pt, pr, pl)
            if term.value and self._term_request is None:
                self._term_request = (inst, t, st, "fmi3DoStep set terminateSimulation")
            return st

        return do_step

    def close(self) -> None:
        """Terminate every instance and give it back to the pool (the
        simulation's own pool frees it; see :mod:`cosim.component`).

        After fmi2Error the failed instance gets fmi2FreeInstance only; after
        fmi2Fatal no call at all is made to instances of that FMU's library
        copy, as the standard requires.  An instance on which the run failed
        is freed, never kept.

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
        pool, own = self._pool, self._own_pool
        # FMI 2.0: after fmi2Fatal no function may be called for any instance
        # of that FMU (and pythonfmu's fmi2FreeInstance after a Python
        # exception corrupts the interpreter: a segfault at the next GC).
        fatal = {self._components[inst.name].library for inst in self._instances
                 if inst.failed_status == 4 and inst.name in self._components}
        for inst in self._instances:
            if inst.me is not None:
                inst.me.close()  # the solver first (its callbacks call the FMU)
            comp = self._components.get(inst.name)
            if comp is None:
                continue
            if comp.library in fatal or comp.poisoned:
                comp.abandon()  # logs "instance left allocated, no further FMI calls"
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
                    comp.terminate()
                except FMICallException as exc:
                    inst.log.append(f"[master] fmi2Terminate failed: {exc}")
            # The shared library is deliberately not unloaded (no dlclose):
            # a pythonfmu library unloaded while the interpreter still holds
            # objects it created crashes the process at the next garbage
            # collection.  Reloading the same file reuses the mapping.
            if own:
                comp.free()
            else:
                pool.release(comp, healthy=inst.name not in self._failed)
            inst.fmu = None
            inst.state = "freed"
        if own:
            pool.close()
