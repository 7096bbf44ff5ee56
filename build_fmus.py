#!/usr/bin/env python3
"""Build every FMU of the project into ``fmus/`` (or ``--dest``).

Each FMU is a thin pythonfmu shell from ``fmu_sources/`` carrying exactly the
project modules its script imports (vendored under a package name of its own,
:mod:`fmu_support.bundle`), plus design data (controller gains, identified
models) computed here at build time. Every FMU is checked
with ``fmpy.validation.validate_fmu`` by :func:`fmu_support.build.build_fmu`.

Three flavours of the same FMUs (same file names, same variables):

* ``fmus/<Name>.fmu``: pythonfmu, FMI 2.0 CS (the Python cores);
* ``fmus/masterbench/``: the master benchmark's C FMUs and case SSPs
  (``masterbench.build``; full builds with the native flavour only);
* ``fmus/native/<Name>.fmu``: C, FMI 2.0 CS, for every FMU whose
  ``native/models/<Name>.c`` exists (built by `fmu_support.native_build`, with
  the pythonfmu twin's variables and the same resources); the plants also Model
  Exchange, in the same FMU (their extra variables: ``fmu_support.me_variables``);
* ``fmus/fmi3/<Name>.fmu``: the same C model behind the FMI 3.0 layer.

Native binaries: x86-64 Linux always; x86-64 Windows and (FMI 3.0) ARM64 Linux where
Debian's cross compilers are installed (``fmu_support.cross``; a note names each platform
skipped). Without a C compiler only the pythonfmu flavour is built (with a note).

Usage::

    python build_fmus.py [--dest fmus] [--only PhysicalLQR ...] [--flavour all|pythonfmu|native|fmi3] [--list]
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
    """What goes into one FMU besides its script's modules: resources and natural step.

    ``step_size`` is the model's sample period / natural communication step, written as
    ``DefaultExperiment stepSize`` into every flavour (0.1 s for the testbed models and
    controllers, 0.01 s for the 6-DOF family, as in ``systems/*.ssd``).
    """

    name: str
    resources: Callable[[], dict[str, bytes]] = field(default=lambda: {})
    step_size: float = 0.1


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
    from experiments.identification import identify

    ident = identify()  # cached: re-identifies only when its inputs change
    return {"gain_scheduled_arx_design.json": design_gain_scheduled(ident.arx).to_json().encode()}


def _rbfarx_lqr_resources() -> dict[str, bytes]:
    from controller_fmu.rbfarx_lqr import RbfArxLqrDesign
    from experiments.identification import identify

    ident = identify()  # cached: re-identifies only when its inputs change
    return {"rbfarx_lqr_design.json": RbfArxLqrDesign(ident.rbfarx).to_json().encode()}


FMUS: tuple[FmuSpec, ...] = (
    FmuSpec("QuadrotorTestbed"),
    FmuSpec("PhysicalLQR", _physical_lqr_resources),
    FmuSpec("Setpoints"),
    FmuSpec("Disturbance"),
    FmuSpec("GainScheduledARX", _gain_scheduled_arx_resources),
    FmuSpec("RBFARXLQR", _rbfarx_lqr_resources),
    FmuSpec("LQG", _testbed_lqg_resources),
    FmuSpec("Quadrotor6DOF", step_size=0.01),
    FmuSpec("Quad6LQR", _quad6_lqr_resources, step_size=0.01),
    FmuSpec("Quad6LQG", _quad6_lqg_resources, step_size=0.01),
    FmuSpec("Trajectory", step_size=0.01),
)

FLAVOURS = ("pythonfmu", "native", "fmi3")


def _rel(path: Path) -> Path:
    return path.relative_to(ROOT) if path.is_relative_to(ROOT) else path


def build(dest: Path = ROOT / "fmus", only: list[str] | None = None, quiet: bool = False,
          flavours: tuple[str, ...] | list[str] = FLAVOURS) -> list[Path]:
    """Build the FMUs (all, or those named in ``only``) into ``dest`` (pythonfmu),
    ``dest/native`` (C, FMI 2.0) and ``dest/fmi3`` (C, FMI 3.0); returns their paths.

    A native flavour is built for an FMU when ``native/models/<Name>.c`` exists; its
    variables come from the pythonfmu twin in ``dest`` (built first when missing).
    """
    from fmu_support.build import build_fmu

    names = {s.name for s in FMUS}
    unknown = sorted(set(only or ()) - names)
    if unknown:
        raise SystemExit(f"unknown FMU(s): {', '.join(unknown)}; known: {', '.join(sorted(names))}")
    bad = sorted(set(flavours) - set(FLAVOURS))
    if bad:
        raise SystemExit(f"unknown flavour(s): {', '.join(bad)}; known: {', '.join(FLAVOURS)}")
    native_wanted = [f for f in flavours if f != "pythonfmu"]
    cc = None
    if native_wanted:
        from fmu_support.native_build import find_c_compiler

        cc = find_c_compiler()
        if cc is None:
            print(f"note: no C compiler (gcc, cc, clang or $CC) on this machine: the native flavours "
                  f"({', '.join(native_wanted)}) were skipped; only the pythonfmu FMUs are built", file=sys.stderr)
            native_wanted = []
        else:
            from fmu_support import cross

            for version, flavour in ((2, "native"), (3, "fmi3")):
                if flavour not in native_wanted:
                    continue
                for t in cross.skipped(version):
                    print(f"note: no {t.compilers[0]} (Debian package {t.package}): the {flavour} FMUs carry no "
                          f"{t.folder(version)} binaries (x86-64 Linux and sources/ only for that platform)",
                          file=sys.stderr)
    out = []
    for spec in FMUS:
        if only and spec.name not in only:
            continue
        from fmu_support.native_build import model_sources

        c_sources = model_sources(spec.name) if native_wanted else []
        twin = dest / f"{spec.name}.fmu"
        if "pythonfmu" not in flavours and not (c_sources and not twin.is_file()):
            resources = spec.resources() if c_sources else {}
        else:
            t0 = time.perf_counter()
            resources = spec.resources()
            path = build_fmu(SOURCES / f"{spec.name}.py", dest,
                             resource_files=resources, step_size=spec.step_size)
            out.append(path)
            if not quiet:
                print(f"built {_rel(path)}  ({path.stat().st_size / 1024:.0f} KiB, "
                      f"{time.perf_counter() - t0:.1f} s, validate_fmu: ok)")
        if not c_sources:
            continue
        from fmu_support.native_build import build_native_fmu, variables_from_model_description

        from fmu_support.me_variables import me_variables

        variables = variables_from_model_description(twin)
        me_vars = me_variables(spec.name, variables)  # plants: Model Exchange too, in the same FMU
        if me_vars is not None:
            variables = variables + me_vars
        for flavour in native_wanted:
            t0 = time.perf_counter()
            version = 2 if flavour == "native" else 3
            path = build_native_fmu(spec.name, variables, c_sources, dest / flavour, fmi_version=version,
                                    resources=resources, step_size=spec.step_size,
                                    description=_description(twin), model_exchange=me_vars is not None)
            out.append(path)
            if not quiet:
                kind = "CS + ME" if me_vars is not None else "CS"
                print(f"built {_rel(path)}  (C, FMI {version}.0 {kind}, {path.stat().st_size / 1024:.0f} KiB, "
                      f"{time.perf_counter() - t0:.1f} s, validate_fmu: ok)")
    return out


def _description(fmu: Path) -> str:
    import zipfile
    from xml.etree import ElementTree

    with zipfile.ZipFile(fmu) as z:
        return ElementTree.fromstring(z.read("modelDescription.xml")).get("description") or ""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dest", type=Path, default=ROOT / "fmus", help="output folder (default fmus/)")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="build only these FMUs")
    ap.add_argument("--flavour", choices=("all", *FLAVOURS), default="all",
                    help="which flavour(s) to build: pythonfmu (fmus/), native (C, FMI 2.0, fmus/native/), "
                         "fmi3 (C, FMI 3.0, fmus/fmi3/) or all (default)")
    ap.add_argument("--list", action="store_true", help="list the FMUs and exit")
    args = ap.parse_args(argv)
    if args.list:
        from fmu_support.build import bundled_modules
        from fmu_support.native_build import model_sources

        for s in FMUS:
            native = "native/models/" + s.name + ".c" if model_sources(s.name) else "no C model yet"
            modules = bundled_modules(SOURCES / f"{s.name}.py")
            print(f"{s.name}.fmu  (step {s.step_size:g} s; {native}; bundles {', '.join(modules)})")
        return 0
    flavours = FLAVOURS if args.flavour == "all" else (args.flavour,)
    build(args.dest.resolve(), args.only, flavours=flavours)
    if not args.only and "native" in flavours:
        _build_masterbench(args.dest.resolve() / "masterbench")
    return 0


def _build_masterbench(dest: Path) -> None:
    """The master benchmark's own C FMUs and case SSPs (``masterbench.build``)."""
    from fmu_support.native_build import find_c_compiler

    if find_c_compiler() is None:
        print("note: no C compiler: the master benchmark's FMUs (fmus/masterbench/) were skipped", file=sys.stderr)
        return
    from masterbench.build import build as build_masterbench

    build_masterbench(dest)


if __name__ == "__main__":
    sys.exit(main())
