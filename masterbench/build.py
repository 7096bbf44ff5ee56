"""Build the suite: the native FMUs of every case and one ``.ssp`` per case.

``build(dest)`` writes ``dest/<Model>.fmu`` for every suite model (C, FMI 2.0,
built by ``fmu_support.native_build.build_native_fmu``) and ``dest/<case>.ssp``
(the case's SSP system file with its FMUs in ``resources/``).
``build_fmus.py`` calls it with ``dest = fmus/masterbench``.

``python -m masterbench.build --write-ssd`` also rewrites the committed
``<case>.ssd`` of every case folder (the ``SystemStructure.ssd`` of its
``.ssp``); a test checks they agree.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import time
import zipfile
from pathlib import Path

from .case import Case, Model
from .cases import all_cases, load

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DEST = ROOT / "fmus" / "masterbench"

__all__ = ["build", "build_models", "case_system", "write_case_ssp", "project_fmu_dir", "DEFAULT_DEST"]


def build_models(models: list[Model], dest: Path, quiet: bool = False) -> list[Path]:
    from fmu_support.native_build import build_native_fmu

    out = []
    for m in models:
        t0 = time.perf_counter()
        extra = {"model_exchange": True} if m.model_exchange else {}  # CS and ME in one FMU
        path = build_native_fmu(
            m.identifier,
            list(m.variables),
            [m.c_source],
            dest,
            description=m.description,
            include_dirs=(m.folder,),
            step_size=m.step_size,
            **extra,
        )
        out.append(Path(path))
        if not quiet:
            print(f"built {_rel(Path(path))}  ({time.perf_counter() - t0:.1f} s)")
    return out


def _rel(p: Path) -> str:
    return str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p)


def project_fmu_dir(names: list[str], fmus: Path = ROOT / "fmus") -> Path:
    """``fmus/native`` when it has every FMU in ``names`` (C flavour), else ``fmus``."""
    native = fmus / "native"
    if all((native / f"{n}.fmu").is_file() for n in names):
        return native
    return fmus


def case_system(case: Case, fmu_dir: Path = DEFAULT_DEST, h: float | None = None):
    """The case as a :class:`cosim.System` over the FMUs in ``fmu_dir``
    (project FMUs from :func:`project_fmu_dir`)."""
    from cosim import Component, Connection, System

    project = [p.fmu_name for p in case.parts if p.model is None]
    pdir = project_fmu_dir(project, fmu_dir.parent) if project else None
    comps = [Component(p.name, (fmu_dir if p.model is not None else pdir) / f"{p.fmu_name}.fmu",
                       dict(p.parameters), step_multiple=p.step_multiple, interface=p.interface)
             for p in case.parts]
    conns = []
    for a, b in case.connections:
        (ea, ca), (eb, cb) = a.split(".", 1), b.split(".", 1)
        conns.append(Connection(ea, ca, eb, cb))
    return System(case.name, comps, conns, start_time=case.start_time, stop_time=case.stop_time,
                  step_size=case.steps[0] if h is None else h)


def write_case_ssp(case: Case, path: Path, fmu_dir: Path = DEFAULT_DEST, h: float | None = None) -> Path:
    """Write the case's ``.ssp`` (step ``h``, default ``case.steps[0]``).

    cosim's writer gives every component, besides this project's ``cosim:StepMultiple``
    where it is multi-rate, libcosim's ``osp:StepSizeHint`` (its step in seconds)."""
    from cosim import write_ssp

    return write_ssp(case_system(case, fmu_dir, h), path)


def ssd_text(ssp: Path) -> str:
    from cosim.ssp import SSP_ENTRY

    with zipfile.ZipFile(ssp) as z:
        return z.read(SSP_ENTRY).decode()


def build(dest: Path = DEFAULT_DEST, cases: list[str] | None = None, quiet: bool = False,
          write_ssd: bool = False) -> list[Path]:
    """Build the suite's FMUs and case SSPs into ``dest``; returns the files written."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    selected = [load(n) for n in cases] if cases else all_cases()
    models: dict[str, Model] = {}
    for c in selected:
        for m in c.models:
            models.setdefault(m.identifier, m)
    out = build_models(list(models.values()), dest, quiet=quiet)
    for c in selected:
        project = [p.fmu_name for p in c.parts if p.model is None]
        if project:
            pdir = project_fmu_dir(project, dest.parent)
            missing = [n for n in project if not (pdir / f"{n}.fmu").is_file()]
            if missing:
                print(f"skipped {c.name}.ssp: build {', '.join(missing)} first (python build_fmus.py)")
                continue
        ssp = write_case_ssp(c, dest / f"{c.name}.ssp", dest)
        out.append(ssp)
        if write_ssd:
            (c.folder / f"{c.name}.ssd").write_text(ssd_text(ssp))
        if not quiet:
            print(f"wrote {_rel(ssp)}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dest", type=Path, default=DEFAULT_DEST)
    ap.add_argument("--cases", nargs="+", metavar="NAME")
    ap.add_argument("--write-ssd", action="store_true", help="rewrite the committed <case>.ssd files")
    args = ap.parse_args(argv)
    build(args.dest, args.cases, write_ssd=args.write_ssd)
    return 0


if __name__ == "__main__":
    sys.exit(main())
