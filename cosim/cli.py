"""Command line: ``python -m cosim run SYSTEM --stop-time T --step H --out results.csv``.

Exit codes: 0 success, 2 invalid system or FMU failure during the run (the
rows recorded up to the failure are still written to ``--out``).
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .errors import FmuCallError, SystemValidationError
from .master import ALGORITHMS

EXIT_FAILURE = 2


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m cosim", description="Fixed-step FMI 2.0 co-simulation master")
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a system file (.ssd or .ssp)")
    run.add_argument("system", help="system file (.ssd or .ssp)")
    run.add_argument("--stop-time", type=float, default=None, help="stop time [s] (default: from the system file)")
    run.add_argument("--start-time", type=float, default=None, help="start time [s] (default: from the system file)")
    run.add_argument("--step", type=float, default=None, help="communication step [s] (default: baseStepSize)")
    run.add_argument("--out", required=True, help="CSV file for the results")
    run.add_argument("--plot", default=None, help="PNG file for a plot of the results")
    run.add_argument("--algorithm", choices=ALGORITHMS, default="gauss-seidel")
    val = sub.add_parser("validate", help="check a system file and list every problem")
    val.add_argument("system")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    from . import load_system, simulate
    from .validation import validate_system

    args = _parser().parse_args(argv)
    try:
        system = load_system(args.system)
        if args.command == "validate":
            problems = validate_system(system)
            for p in problems:
                print(p, file=sys.stderr)
            print("ok" if not problems else f"{len(problems)} problem(s)")
            return EXIT_FAILURE if problems else 0
        result = simulate(
            system,
            stop_time=args.stop_time,
            start_time=args.start_time,
            step=args.step,
            algorithm=args.algorithm,
            output=args.out,
            plot=args.plot,
        )
    except SystemValidationError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_FAILURE
    except FmuCallError as err:
        print(f"error: {err}", file=sys.stderr)
        n = len(err.result) if err.result is not None else 0
        print(f"wrote {n} rows recorded before the failure to {args.out}", file=sys.stderr)
        return EXIT_FAILURE
    print(
        f"{result.system}: {len(result)} rows, {result.algorithm}, h = {result.step:g} s, "
        f"{result.wall_time:.3f} s wall -> {args.out}"
    )
    return 0
