"""Command line of the master.

::

    python -m cosim run SYSTEM --out results.csv [--algorithm jacobi|gauss-seidel] ...
    python -m cosim validate SYSTEM
    python -m cosim plot results.csv pitch roll yaw [--out plot.png]
    python -m cosim container SYSTEM --out loop.fmu [--sequential]
    python -m cosim ssp SYSTEM --out system.ssp [--external-parameters]

``--fmu-dir DIR`` (run, validate, container, ssp): take every component's FMU
from DIR by file name, e.g. ``--fmu-dir fmus/native`` for the C flavour.

``--executor c|python|auto`` (run): the compiled hot loop or the Python plan
(:mod:`cosim.executor`; default ``$COSIM_EXECUTOR``, else auto).

``--interface NAME=me`` (run, validate, ssp; repeatable, or ``a=me,b=cs``):
run component NAME through Model Exchange (the master integrates it with
CVode; ``--me-rtol``, ``--me-atol``, ``--me-max-step``) instead of the
system file's choice (default Co-Simulation); ``ssp`` writes the choice into
the system file (``cosim:Interface`` annotation).

Exit codes: 0 success (also when a component asked to end the simulation
early: a note names it and the time, every row is written), 2 invalid system
or failure during the run (the rows recorded up to the failure are still
written to ``--out``).
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .errors import AlgebraicLoopError, FmuCallError, SystemValidationError
from .executor import MODES
from .master import ALGORITHMS, DISCARD_MODES, LOOP_MODES

EXIT_FAILURE = 2


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m cosim", description="FMI 2.0 / 3.0 co-simulation master")
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a system file (.ssd or .ssp)")
    run.add_argument("system", help="system file (.ssd or .ssp)")
    run.add_argument("--stop-time", type=float, default=None, help="stop time [s] (default: from the system file)")
    run.add_argument("--start-time", type=float, default=None, help="start time [s] (default: from the system file)")
    run.add_argument("--step", type=float, default=None,
                     help="communication step [s] (default: the file's own step; under Jacobi libcosim's base step and "
                          "step hints when the file has them)")
    run.add_argument("--out", required=True, help="CSV file for the results")
    run.add_argument("--plot", default=None, help="PNG file for a plot of the results")
    run.add_argument("--algorithm", choices=ALGORITHMS, default="gauss-seidel")
    run.add_argument("--loops", choices=LOOP_MODES, default="auto",
                     help="algebraic loops: auto (Gauss-Seidel refuses a declared one and iterates one through "
                          "undeclared dependencies, Jacobi delays), refuse, iterate")
    run.add_argument("--loop-tolerance", type=float, default=1e-12)
    run.add_argument("--loop-max-iterations", type=int, default=100)
    run.add_argument("--on-discard", choices=DISCARD_MODES, default="fail",
                     help="fmi2Discard: fail, or restore every FMU and retry with half steps")
    run.add_argument("--max-halvings", type=int, default=8)
    run.add_argument("--atol", type=float, default=None, help="error-controlled step (step doubling): absolute tolerance")
    run.add_argument("--rtol", type=float, default=None, help="error-controlled step: relative tolerance")
    run.add_argument("--max-doublings", type=int, default=0, help="error-controlled step: largest step h * 2**N")
    run.add_argument("--timeout", type=float, default=None, help="per FMI call timeout [s]")
    run.add_argument("--me-rtol", type=float, default=None,
                     help="Model Exchange components: CVode relative tolerance (default 1e-8)")
    run.add_argument("--me-atol", type=float, default=None,
                     help="Model Exchange components: absolute tolerance (default rtol * nominal of each state)")
    run.add_argument("--me-max-step", type=float, default=None,
                     help="Model Exchange components: largest internal CVode step [s] (default: none)")
    run.add_argument("--executor", choices=MODES, default=None,
                     help="who runs the plain fixed-step loop: c (compiled, same rows bit for bit), python, or auto "
                          "(c where it applies and a C compiler exists; default: $COSIM_EXECUTOR, else auto)")
    run.add_argument("--variables", nargs="+", default=None, help="CSV columns (names or suffixes, e.g. pitch)")
    run.add_argument("--every", type=int, default=1, help="write every N-th row (downsampling)")
    val = sub.add_parser("validate", help="check a system file and list every problem")
    val.add_argument("system")
    plot = sub.add_parser("plot", help="plot variables of a result CSV (names matched by suffix)")
    plot.add_argument("csv")
    plot.add_argument("variables", nargs="+")
    plot.add_argument("--out", default=None, help="PNG file (default: the CSV's name with .png)")
    cont = sub.add_parser("container", help="export a system as one container FMU (fmu-manipulation-toolbox)")
    cont.add_argument("system")
    cont.add_argument("--out", required=True, help="container FMU file")
    cont.add_argument("--sequential", action="store_true", help="container steps its FMUs one after another")
    cont.add_argument("--step", type=float, default=None, help="container step (default: baseStepSize)")
    ssp = sub.add_parser("ssp", help="write a system as .ssp (FMUs inside) or .ssd (by extension of --out)")
    ssp.add_argument("system")
    ssp.add_argument("--out", required=True, help=".ssp or .ssd file")
    ssp.add_argument("--external-parameters", action="store_true", help="parameter sets in .ssv files")
    for sp in (run, val, cont, ssp):
        sp.add_argument("--fmu-dir", default=None, metavar="DIR",
                        help="take every component's FMU from DIR by file name (e.g. fmus/native, fmus/fmi3)")
    for sp in (run, val, ssp):
        sp.add_argument("--interface", action="append", default=None, metavar="NAME=me|cs",
                        help="FMI interface of component NAME: me (Model Exchange, integrated by the master) or cs "
                             "(Co-Simulation, the default); repeatable, or comma-separated")
    return p


def parse_interfaces(values: Sequence[str] | None) -> dict[str, str]:
    """``["plant=me", "a=me,b=cs"]`` -> ``{"plant": "me", "a": "me", "b": "cs"}``.

    Raises
    ------
    ValueError
        For an entry that is not NAME=INTERFACE or an unknown interface.
    """
    from .system import normalize_interface

    out: dict[str, str] = {}
    for value in values or ():
        for item in value.split(","):
            item = item.strip()
            if not item:
                continue
            name, sep, interface = item.partition("=")
            if not sep or not name.strip():
                raise ValueError(f"--interface {item!r}: expected NAME=me or NAME=cs")
            try:
                out[name.strip()] = normalize_interface(interface)
            except ValueError as exc:
                raise ValueError(f"--interface {item!r}: {exc}") from None
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    from . import load_system, simulate
    from .master import StepControl
    from .validation import unconnected_inputs, validate_system

    args = _parser().parse_args(argv)
    if args.command == "plot":
        from .results import plot_csv

        try:
            png = plot_csv(args.csv, args.variables, args.out)
        except (OSError, ValueError, KeyError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return EXIT_FAILURE
        print(f"plotted {' '.join(args.variables)} -> {png}")
        return 0
    try:
        system = load_system(args.system, fmu_dir=args.fmu_dir)
        if getattr(args, "interface", None):
            system = system.with_interfaces(parse_interfaces(args.interface))
        if args.command == "validate":
            problems = validate_system(system)
            for p in problems:
                print(p, file=sys.stderr)
            for w in unconnected_inputs(system):
                print(f"warning: {w}", file=sys.stderr)
            print("ok" if not problems else f"{len(problems)} problem(s)")
            return EXIT_FAILURE if problems else 0
        if args.command == "ssp":
            from .ssp import write_ssd, write_ssp

            mode = "external" if args.external_parameters else "inline"
            writer = write_ssp if args.out.lower().endswith(".ssp") else write_ssd
            out = writer(system, args.out, parameters=mode)
            print(f"{system.name}: {out}")
            return 0
        if args.command == "container":
            from .container import export_container

            out = export_container(system, args.out, sequential=args.sequential, step=args.step)
            print(f"{system.name}: container FMU -> {out}")
            return 0
        me_options = None
        if args.me_rtol is not None or args.me_atol is not None or args.me_max_step is not None:
            from .me import MeOptions

            me_options = MeOptions(**{k: v for k, v in (("rtol", args.me_rtol), ("atol", args.me_atol),
                                                        ("max_step", args.me_max_step)) if v is not None})
        control = None
        if args.atol is not None or args.rtol is not None:
            control = StepControl(atol=args.atol or 0.0, rtol=args.rtol or 0.0,
                                  max_halvings=args.max_halvings, max_doublings=args.max_doublings)
        result = simulate(
            system,
            stop_time=args.stop_time,
            start_time=args.start_time,
            step=args.step,
            algorithm=args.algorithm,
            output=args.out,
            plot=args.plot,
            variables=args.variables,
            every=args.every,
            algebraic_loops=args.loops,
            loop_tolerance=args.loop_tolerance,
            loop_max_iterations=args.loop_max_iterations,
            on_discard=args.on_discard,
            max_halvings=args.max_halvings,
            step_control=control,
            call_timeout=args.timeout,
            me_options=me_options,
            executor=args.executor,
        )
    except SystemValidationError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_FAILURE
    except (FmuCallError, AlgebraicLoopError) as err:
        print(f"error: {err}", file=sys.stderr)
        n = len(err.result) if err.result is not None else 0
        print(f"wrote {n} rows recorded before the failure to {args.out}", file=sys.stderr)
        return EXIT_FAILURE
    except (RuntimeError, ValueError, KeyError) as err:  # container build, bad option
        print(f"error: {err}", file=sys.stderr)
        return EXIT_FAILURE
    if result.termination is not None:
        print(f"note: {result.termination.message}", file=sys.stderr)
    extra = f", {len(result.rejections)} rejected steps" if result.rejections else ""
    for name, st in result.me_stats.items():
        extra += (f", '{name}' Model Exchange (CVode rtol {st['rtol']:g}: {st['cvode_steps']} steps, "
                  f"{st['time_events']} time / {st['state_events']} state / {st['step_events']} step events)")
    if result.termination is not None:
        extra += f", ended early at t = {result.termination.time:g} by '{result.termination.component}'"
    print(
        f"{result.system}: {len(result)} rows, {result.algorithm}, h = {result.step:g} s{extra}, "
        f"{result.wall_time:.3f} s wall -> {args.out}"
    )
    return 0
