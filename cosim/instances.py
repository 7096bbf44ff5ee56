"""Loading and freeing the FMU instances of a simulation: fmpy's FMU2Slave /
FMU3Slave (Model Exchange: FMU2Model / FMU3Model behind a
:class:`cosim.me.MeComponent`), the log sink of each instance, the raw C functions the stepping
loop calls (FMI 3.0 adapted to the FMI 2.0 argument lists), and the
shutdown rules of FMI 2.0 (no call after fmi2Fatal, no fmi2Terminate after
fmi2Error, no dlclose).
"""
from __future__ import annotations

import ctypes
from typing import Callable

from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave

from .failures import _STATUS
from .fmilog import make_callbacks, release
from .fmuinfo import extracted_dir
from .ports import _Instance
from .pythonfmu_host import after_instantiate, dedupe_sys_path

_ABANDONED: list = []  # FMI 3.0 slaves left allocated after fmi3Fatal: keep their log callbacks alive


def _fmi2_arguments(func: Callable) -> Callable:
    """An FMI 3.0 get/set function ``(c, vr, nvr, values, nValues)`` with the
    FMI 2.0 argument list ``(c, vr, n, values)`` (scalars: nValues = n)."""
    return lambda c, vr, n, v: func(c, vr, n, v, n)


class Lifecycle:
    """Mixin of :class:`~cosim.master.Simulation`: load, instantiate, free."""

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
        me = inst.interface == "me"
        if me:
            from .me import MeComponent

            inst.me = MeComponent(self, inst, self.me_options)
            cls, element = (FMU3Model if fmi3 else FMU2Model), md.modelExchange
        else:
            cls, element = (FMU3Slave if fmi3 else FMU2Slave), md.coSimulation
        try:
            fmu = cls(
                guid=md.guid,
                unzipDirectory=str(extracted_dir(inst.path)),
                modelIdentifier=element.modelIdentifier,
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

                if me:
                    fmu.instantiate(visible=False, loggingOn=self.logging_on, logMessage=log_message)
                else:  # no event mode, no early return: plain fixed communication steps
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
        if fmi3:  # pythonfmu3 adds to sys.path too; valgrind shows no exit bug of its library
            dedupe_sys_path()
        else:
            after_instantiate(fmu)  # pythonfmu: sys.path duplicates, a clean process exit
        f = fmu._functions
        inst.c = fmu.component
        if me:  # the master integrates it: doStep, state and input setting are the MeComponent's
            m = inst.me
            m.attach(fmu)
            inst.do_step = m.do_step
            inst.get_state, inst.set_state, inst.free_state = m.get_state, m.set_state, m.free_state
            for port in inst.out_ports:
                port.func = _fmi2_arguments(f[port.get_call]) if fmi3 else f[port.get_call]
            for port in inst.in_ports:
                port.func = m.input_setter(port, _fmi2_arguments(f[port.set_call]) if fmi3 else f[port.set_call])
            return
        if fmi3:
            inst.do_step = self._fmi3_do_step(inst, f["fmi3DoStep"])
            inst.get_state, inst.set_state, inst.free_state = fmu.getFMUState, fmu.setFMUState, fmu.freeFMUState
        else:
            inst.do_step = f["fmi2DoStep"]
            inst.get_state, inst.set_state, inst.free_state = fmu.getFMUstate, fmu.setFMUstate, fmu.freeFMUstate
        for port in inst.out_ports:
            port.func = _fmi2_arguments(f[port.get_call]) if fmi3 else f[port.get_call]
        for port in inst.in_ports:
            port.func = _fmi2_arguments(f[port.set_call]) if fmi3 else f[port.set_call]

    def _enter_initialization(self, inst: _Instance, t0: float) -> None:
        """fmi2SetupExperiment + fmi2EnterInitializationMode (FMI 3.0: fmi3EnterInitializationMode)."""
        mark = self._mark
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
        if inst.me is not None:
            inst.me.entered_initialization()

    def _exit_initialization(self, inst: _Instance, t0: float) -> None:
        """fmi2ExitInitializationMode (FMI 3.0: fmi3ExitInitializationMode)."""
        try:
            self._mark(inst, f"{inst.fmi}ExitInitializationMode", t0)
            inst.fmu.exitInitializationMode()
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
            if inst.me is not None:
                inst.me.close()  # the solver first (its callbacks call the FMU)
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
