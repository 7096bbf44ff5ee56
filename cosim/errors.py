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

__all__ = ["SystemValidationError", "FmuCallError"]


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
