"""cosim: a fixed-step FMI 2.0 / 3.0 co-simulation master built on fmpy.

One entry point per job::

    import cosim
    result = cosim.simulate("systems/closed_loop.ssp", stop_time=20.0, step=0.1)
    result.to_csv("out.csv"); result.plot("out.png")

Algorithms: Jacobi and Gauss-Seidel, multi-rate (``Component.step_multiple``),
algebraic loops iterated or refused, step rejection with FMU state
(``on_discard="retry"``), step doubling (``step_control=StepControl(...)``),
a per-call timeout; see :mod:`cosim.master`.  FMI 2.0 and FMI 3.0
(co-simulation, scalar variables) FMUs mix in one system; every FMI 2.0 type
and the FMI 3.0 Float/Int/UInt/Boolean/String scalars connect.  A component
that asks to end the simulation ends the run there (``Result.termination``).
Model Exchange FMUs (FMI 2.0 and 3.0) are integrated by the master with
CVode between communication points, with time, state and step events
(``interface={"plant": "me"}``, ``MeOptions``; :mod:`cosim.me`); the
default interface is Co-Simulation.  Manual stepping:
:class:`cosim.Simulation`.  Many runs of one system without reloading the
FMUs: a :class:`Pool` of instances (``pool=``) and
:meth:`Simulation.rerun` with new parameter and start values (fmi2Reset /
fmi3Reset between runs; :mod:`cosim.component`).  System files: :func:`load_system`,
:func:`write_ssd`, :func:`write_ssp`.  One container FMU of a loop:
:func:`export_container` (:mod:`cosim.container`).  Command line:
``python -m cosim run|validate|plot|container|ssp`` (:mod:`cosim.cli`).
The plain fixed-step loop runs in compiled C where it can
(:mod:`cosim.executor`, ``executor=``; same rows bit for bit as the Python plan).

Where things are: the system model (:mod:`~cosim.system`), its files
(:mod:`~cosim.ssp`) and checks (:mod:`~cosim.validation`, :mod:`~cosim.graph`,
:mod:`~cosim.fmuinfo`); the component layer, one object per loaded FMU
instance, and the pool that keeps them (:mod:`~cosim.component`); the master
(:mod:`~cosim.master`) is mixed from binding the instances to a run and
shutdown (:mod:`~cosim.instances`), the per-type ports of
the shared buffer (:mod:`~cosim.ports`), the stepping schemes and the one hot
loop (:mod:`~cosim.schemes`), step rejection and step control
(:mod:`~cosim.rollback`), loop iteration (:mod:`~cosim.loops`), failures and
requested termination (:mod:`~cosim.failures`, :mod:`~cosim.errors`), the call
timeout (:mod:`~cosim.watchdog`), FMU logging (:mod:`~cosim.fmilog`) and the
exit fix for plain pythonfmu FMUs (:mod:`~cosim.pythonfmu_host`); results in
:mod:`~cosim.results`.
"""
from __future__ import annotations

from pathlib import Path

from .component import FmuComponent, Pool
from .errors import (AlgebraicLoopError, FmuCallError, SystemValidationError, UnconnectedInputWarning,
                     UndeclaredDependencyWarning)
from .graph import algebraic_loops
from .master import ALGORITHMS, DISCARD_MODES, LOOP_MODES, Simulation, StepControl, stepping_order
from .me import MeOptions
from .results import Event, Result, StepRejection, Termination, match_names, plot_csv, plot_result, read_csv, write_csv
from .ssp import read_ssd, read_ssp, write_ssd, write_ssp
from .system import INTERFACES, Component, Connection, ParameterValue, System, connect_by_name
from .validation import check_system, unconnected_inputs, validate_system

__all__ = [
    "simulate",
    "load_system",
    "Simulation",
    "Pool",
    "FmuComponent",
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
    "algebraic_loops",
    "unconnected_inputs",
    "read_csv",
    "plot_csv",
    "match_names",
    "StepControl",
    "StepRejection",
    "Termination",
    "Event",
    "MeOptions",
    "INTERFACES",
    "ALGORITHMS",
    "LOOP_MODES",
    "DISCARD_MODES",
    "FmuCallError",
    "AlgebraicLoopError",
    "SystemValidationError",
    "UnconnectedInputWarning",
    "UndeclaredDependencyWarning",
    "export_container",
]


def load_system(path: str | Path, *, fmu_dir: str | Path | None = None) -> System:
    """Read a system file (``.ssd`` or ``.ssp``); see :mod:`cosim.ssp`.

    With ``fmu_dir``, every component's FMU is the file of the same name in that
    folder (`System.with_fmu_dir`): one system file runs on any FMU flavour.

    Raises
    ------
    SystemValidationError
        If the file cannot be read or parsed (every problem listed), or an FMU
        is missing from ``fmu_dir`` (naming the component and the file).
    """
    from .ssp import read_system

    system = read_system(path)
    return system.with_fmu_dir(fmu_dir) if fmu_dir is not None else system


def simulate(
    system: System | str | Path,
    *,
    stop_time: float | None = None,
    step: float | None = None,
    start_time: float | None = None,
    algorithm: str = "gauss-seidel",
    output: str | Path | None = None,
    plot: str | Path | None = None,
    variables: list[str] | None = None,
    every: int = 1,
    fmu_dir: str | Path | None = None,
    **options,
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
    variables : list of str, optional
        Columns of the CSV (exact names or dotted suffixes, e.g. "pitch").
    every : int
        Write every ``every``-th row to the CSV (downsampling; last row kept).
    fmu_dir : path-like, optional
        Take every component's FMU from this folder, by file name (e.g.
        ``fmus/native`` for the C flavour); a missing file is a
        `SystemValidationError` naming the component.
    **options
        Passed to :class:`Simulation`: ``algebraic_loops``, ``loop_tolerance``,
        ``loop_max_iterations``, ``on_discard``, ``max_halvings``,
        ``step_control``, ``call_timeout``, ``validate``, ``logging_on``,
        ``interface`` (e.g. ``{"plant": "me"}``: run that component through
        Model Exchange), ``me_options`` (:class:`MeOptions`), ``pool``
        (:class:`Pool`: take the instances from it and give them back, to be
        reused by the next run after fmi2Reset), ``executor`` ("auto", "c",
        "python": the compiled hot loop or the Python plan, :mod:`cosim.executor`).

    Returns
    -------
    Result

    Raises
    ------
    SystemValidationError
        Before anything runs, listing every problem of the system.
    FmuCallError, AlgebraicLoopError
        If an FMI call fails (or a loop does not converge); ``err.result``
        holds the rows recorded so far (and was written to ``output`` if given).
    """
    if not isinstance(system, System):
        system = load_system(system)
    if fmu_dir is not None:
        system = system.with_fmu_dir(fmu_dir)
    sim = Simulation(system, start_time=start_time, stop_time=stop_time, step=step, algorithm=algorithm,
                     **options)
    if variables:  # a typo must not cost the run (nor the partial CSV of a failed one)
        from .results import match_names

        try:
            match_names(["time", *sim.names], variables)
        except KeyError as exc:
            sim.close()
            raise SystemValidationError([f"{system.label}: --variables: {exc.args[0]}"]) from None
    try:
        result = sim.run()
    except (FmuCallError, AlgebraicLoopError) as err:
        if output is not None and err.result is not None:
            err.result.to_csv(output, variables=variables, every=every)
        raise
    if output is not None:
        result.to_csv(output, variables=variables, every=every)
    if plot is not None:
        result.plot(plot)
    return result


def export_container(system, path, **kwargs):
    """Export a closed loop as one container FMU; see :func:`cosim.container.export_container`."""
    from .container import export_container as _export

    return _export(system, path, **kwargs)
