"""cosim: a fixed-step FMI 2.0 co-simulation master built on fmpy.

One entry point per job::

    import cosim
    result = cosim.simulate("systems/closed_loop.ssp", stop_time=20.0, step=0.1)
    result.to_csv("out.csv"); result.plot("out.png")

Manual stepping: :class:`cosim.Simulation`.  System files: :func:`load_system`,
:func:`write_ssd`, :func:`write_ssp`.
"""
from __future__ import annotations

from pathlib import Path

from .errors import FmuCallError, SystemValidationError
from .master import ALGORITHMS, Simulation, stepping_order
from .results import Result, plot_result, write_csv
from .ssp import read_ssd, read_ssp, write_ssd, write_ssp
from .system import Component, Connection, ParameterValue, System, connect_by_name
from .validation import check_system, validate_system

__all__ = [
    "simulate",
    "load_system",
    "Simulation",
    "Result",
    "System",
    "Component",
    "Connection",
    "ParameterValue",
    "connect_by_name",
    "validate_system",
    "check_system",
    "read_ssd",
    "read_ssp",
    "write_ssd",
    "write_ssp",
    "write_csv",
    "plot_result",
    "stepping_order",
    "ALGORITHMS",
    "FmuCallError",
    "SystemValidationError",
]


def load_system(path: str | Path) -> System:
    """Read a system file (``.ssd`` or ``.ssp``); see :mod:`cosim.ssp`.

    Raises
    ------
    SystemValidationError
        If the file cannot be read or parsed (every problem listed).
    """
    from .ssp import read_system

    return read_system(path)


def simulate(
    system: System | str | Path,
    *,
    stop_time: float | None = None,
    step: float | None = None,
    start_time: float | None = None,
    algorithm: str = "gauss-seidel",
    output: str | Path | None = None,
    plot: str | Path | None = None,
) -> Result:
    """Run a system from start to stop time at a fixed communication step.

    Parameters
    ----------
    system : System or path-like
        A :class:`System`, or a ``.ssd``/``.ssp`` file.
    stop_time, step, start_time : float, optional
        Override the system's DefaultExperiment / ``baseStepSize``.
    algorithm : {"gauss-seidel", "jacobi"}
    output : path-like, optional
        Write the result as CSV here (also the partial result of a failed run).
    plot : path-like, optional
        Write a PNG plot here.

    Returns
    -------
    Result

    Raises
    ------
    SystemValidationError
        Before anything runs, listing every problem of the system.
    FmuCallError
        If an FMI call fails; ``err.result`` holds the rows recorded so far
        (and was written to ``output`` if given).
    """
    if not isinstance(system, System):
        system = load_system(system)
    sim = Simulation(system, start_time=start_time, stop_time=stop_time, step=step, algorithm=algorithm)
    try:
        result = sim.run()
    except FmuCallError as err:
        if output is not None and err.result is not None:
            err.result.to_csv(output)
        raise
    if output is not None:
        result.to_csv(output)
    if plot is not None:
        result.plot(plot)
    return result
