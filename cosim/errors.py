"""Exceptions of the co-simulation master.

Both subclass builtins so that callers can catch them generically
(``except ValueError`` for a bad system, ``except RuntimeError`` for a run
that failed), in the manner of python-control's ``ControlArgument(TypeError)``.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Sequence

if TYPE_CHECKING:  # pragma: no cover
    from .results import Result

__all__ = ["SystemValidationError", "FmuCallError", "AlgebraicLoopError", "UnconnectedInputWarning",
           "UndeclaredDependencyWarning"]


class SystemValidationError(ValueError):
    """A system description has problems; raised before anything runs.

    Parameters
    ----------
    problems : sequence of str
        Every problem found, each naming the file, element and connector
        concerned.  The message lists all of them, one per line.
    """

    def __init__(self, problems: Sequence[str]):
        self.problems: list[str] = list(problems)
        n = len(self.problems)
        head = f"{n} problem{'s' if n != 1 else ''} in the system:"
        super().__init__("\n  - ".join([head, *self.problems]))


class FmuCallError(RuntimeError):
    """An FMI call failed during a run.

    Attributes
    ----------
    component : str
        Instance name of the component whose call failed.
    fmu : Path
        The FMU file of that component.
    call : str
        The FMI function, e.g. ``"fmi2DoStep"``.
    time : float
        Simulation time of the call (the current communication point).
    status : int or None
        FMI status returned (2 Discard, 3 Error, 4 Fatal); None for a NaN output.
    log : list of str
        The log messages the instance sent through the logger callback.
    result : Result or None
        Results recorded up to the last completed communication step.
    """

    #: How many of the last log lines the message quotes.
    LOG_LINES_IN_MESSAGE = 20

    def __init__(
        self,
        *,
        component: str,
        fmu: Path,
        call: str,
        time: float,
        status: int | None,
        reason: str,
        log: Sequence[str] = (),
        result: "Result | None" = None,
    ):
        self.component = component
        self.fmu = Path(fmu)
        self.call = call
        self.time = time
        self.status = status
        self.reason = reason
        self.log = list(log)
        self.result = result
        msg = (
            f"{call} failed for component '{component}' (FMU {self.fmu}) "
            f"at t = {time:.9g}: {reason}"
        )
        if self.log:
            shown = self.log[-self.LOG_LINES_IN_MESSAGE:]
            skipped = len(self.log) - len(shown)
            msg += "\nFMU log" + (f" (last {len(shown)} of {len(self.log)} lines, all in .log)" if skipped else "") + ":\n"
            msg += "\n".join("  " + line for line in shown)
        super().__init__(msg)


class AlgebraicLoopError(RuntimeError):
    """The fixed-point iteration of an algebraic loop did not converge.

    Attributes
    ----------
    loop : list of str
        The components of the loop (file order).
    time : float
        Communication point where the iteration failed.
    iterations : int
    residual : float
        Largest scaled change of a loop output in the last sweep
        (converged means <= 1).
    result : Result or None
        Results recorded up to the last completed communication step.
    """

    def __init__(self, *, label: str, loop: Sequence[str], time: float, iterations: int,
                 residual: float, result: "Result | None" = None):
        self.loop = list(loop)
        self.time = time
        self.iterations = iterations
        self.residual = residual
        self.result = result
        super().__init__(
            f"{label}: algebraic loop {' -> '.join(self.loop + self.loop[:1])} did not converge "
            f"at t = {time:.9g} in {iterations} fixed-point iterations (scaled change {residual:.3g} > 1)"
        )


class UnconnectedInputWarning(UserWarning):
    """An input of a component is fed by no connection: its start value is used."""


class UndeclaredDependencyWarning(UserWarning):
    """A loop exists only because outputs declare no dependencies (so, by the
    FMI standard, depend on every input); Gauss-Seidel iterates it."""
