"""Failures and requested termination in the master: the FmuCallError of a
failed call (with the partial result), the watchdog marks of a call
timeout, and a component asking to end the simulation (FMI 2.0
fmi2Terminated, FMI 3.0 terminateSimulation; see :mod:`cosim.master`).
"""
from __future__ import annotations

from .errors import FmuCallError
from .ports import _Instance
from .results import Termination

_STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]

# FMI 2.0 function names used in messages -> their FMI 3.0 names
_FMI3_NAMES = {"GetReal": "GetFloat64", "SetReal": "SetFloat64", "GetFMUstate": "GetFMUState",
               "SetFMUstate": "SetFMUState", "FreeFMUstate": "FreeFMUState",
               "Instantiate": "InstantiateCoSimulation", "SetupExperiment": "EnterInitializationMode"}


def _status_name(status: int | None, prefix: str = "fmi2") -> str:
    if status is None:
        return "no status"
    return f"{prefix}{_STATUS[status]}" if 0 <= status < len(_STATUS) else f"illegal status {status}"


class _Terminated(Exception):
    """Internal: a component asked to end the simulation (see Simulation.termination)."""

    def __init__(self, inst: _Instance, t: float, how: str):
        super().__init__(inst.name)
        self.inst, self.t, self.how = inst, t, how


class Failures:
    """Mixin of :class:`~cosim.master.Simulation`: errors, call timeouts, termination requests."""

    def _error(self, inst: _Instance, call: str, status: int | None, t: float, reason: str) -> FmuCallError:
        inst.failed_status = status
        self._failed.add(inst.name)  # its instance is freed, never kept for another run
        if inst.me is not None and call == "fmi2DoStep":
            call = "Model Exchange integration"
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
        if self._components[inst.name].termination_requested():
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
