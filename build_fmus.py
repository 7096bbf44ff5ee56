#!/usr/bin/env python3
"""Build every FMU of the project into ``fmus/`` (or ``--dest``).

Each FMU is a thin pythonfmu shell from ``fmu_sources/`` with the pure core
packages it needs bundled in its resources, plus design data (controller
gains, identified models) computed here at build time. Every FMU is checked
with ``fmpy.validation.validate_fmu`` by :func:`fmu_support.build.build_fmu`.

Usage::

    python build_fmus.py [--dest fmus] [--only PhysicalLQR ...] [--list]
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent
SOURCES = ROOT / "fmu_sources"
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


@dataclass(frozen=True)
class FmuSpec:
    """What goes into one FMU: its shell script, bundled packages and resources."""

    name: str
    packages: tuple[str, ...]
    resources: Callable[[], dict[str, bytes]] = field(default=lambda: {})


def _physical_lqr_resources() -> dict[str, bytes]:
    from controller_fmu.physical_lqr import design_physical_lqr

    return {"physical_lqr_design.json": design_physical_lqr().to_json().encode()}


def _testbed_lqg_resources() -> dict[str, bytes]:
    import json

    from controller_fmu.testbed_lqg import design_testbed_lqg

    designs = {str(dof): design_testbed_lqg(dof).to_dict() for dof in (1, 2)}
    return {"testbed_lqg_designs.json": json.dumps(designs).encode()}


def _quad6_lqr_resources() -> dict[str, bytes]:
    import json

    from controller_fmu.quad6 import design_quad6_lqr

    return {"quad6_lqr_design.json": json.dumps(design_quad6_lqr().to_dict()).encode()}


def _quad6_lqg_resources() -> dict[str, bytes]:
    import json

    from controller_fmu.quad6 import LQG_READINGS, design_quad6_lqg, reading_options

    designs = {name: {str(dof): design_quad6_lqg(dof=dof, **reading_options(name, dof)).to_dict()
                      for dof in (1, 2)}
               for name in LQG_READINGS}
    return {"quad6_lqg_designs.json": json.dumps(designs).encode()}


def _gain_scheduled_arx_resources() -> dict[str, bytes]:
    from controller_fmu.gain_scheduled_arx import design_gain_scheduled
    from sysid.experiments import identify

    ident = identify()  # cached: re-identifies only when its inputs change
    return {"gain_scheduled_arx_design.json": design_gain_scheduled(ident.arx).to_json().encode()}


def _rbfarx_lqr_resources() -> dict[str, bytes]:
    from controller_fmu.rbfarx_lqr import RbfArxLqrDesign
    from sysid.experiments import identify

    ident = identify()  # cached: re-identifies only when its inputs change
    return {"rbfarx_lqr_design.json": RbfArxLqrDesign(ident.rbfarx).to_json().encode()}


FMUS: tuple[FmuSpec, ...] = (
    FmuSpec("QuadrotorTestbed", ("plant_model",)),
    FmuSpec("PhysicalLQR", ("controller_fmu", "plant_model"), _physical_lqr_resources),
    FmuSpec("Setpoints", ("signals",)),
    FmuSpec("Disturbance", ("signals",)),
    FmuSpec("GainScheduledARX", ("controller_fmu", "sysid"), _gain_scheduled_arx_resources),
    FmuSpec("RBFARXLQR", ("controller_fmu", "sysid"), _rbfarx_lqr_resources),
    FmuSpec("LQG", ("controller_fmu", "plant_model"), _testbed_lqg_resources),
    FmuSpec("Quadrotor6DOF", ("plant_model", "prng")),
    FmuSpec("Quad6LQR", ("controller_fmu", "plant_model", "signals", "prng"), _quad6_lqr_resources),
    FmuSpec("Quad6LQG", ("controller_fmu", "plant_model", "signals", "prng"), _quad6_lqg_resources),
    FmuSpec("Trajectory", ("signals",)),
)


def build(dest: Path = ROOT / "fmus", only: list[str] | None = None, quiet: bool = False) -> list[Path]:
    """Build the FMUs (all, or those named in ``only``) into ``dest``; returns their paths."""
    from fmu_support.build import build_fmu

    names = {s.name for s in FMUS}
    unknown = sorted(set(only or ()) - names)
    if unknown:
        raise SystemExit(f"unknown FMU(s): {', '.join(unknown)}; known: {', '.join(sorted(names))}")
    out = []
    for spec in FMUS:
        if only and spec.name not in only:
            continue
        t0 = time.perf_counter()
        path = build_fmu(SOURCES / f"{spec.name}.py", dest,
                         project_dirs=[ROOT / p for p in spec.packages],
                         resource_files=spec.resources())
        out.append(path)
        if not quiet:
            print(f"built {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}"
                  f"  ({path.stat().st_size / 1024:.0f} KiB, {time.perf_counter() - t0:.1f} s, validate_fmu: ok)")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dest", type=Path, default=ROOT / "fmus", help="output folder (default fmus/)")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="build only these FMUs")
    ap.add_argument("--list", action="store_true", help="list the FMUs and exit")
    args = ap.parse_args(argv)
    if args.list:
        for s in FMUS:
            print(f"{s.name}.fmu  (bundles {', '.join(s.packages)})")
        return 0
    build(args.dest, args.only)
    return 0


if __name__ == "__main__":
    sys.exit(main())
