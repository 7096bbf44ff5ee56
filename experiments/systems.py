"""System files of the testbed experiments (SSP ``.ssd`` under ``systems/``).

A testbed experiment is four FMUs connected by name -- ``setpoints`` and
``disturbance`` feed ``plant`` and ``controller``, which close the loop --
plus its schedules as FMU parameters, so it runs without this project's
Python code (our master, libcosim, any SSP importer).

``python -m experiments.systems`` rewrites the shipped files (after
``python build_fmus.py``: the writer reads the FMUs' connectors); a test
checks that the committed files equal what this module writes.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from experiments.catalog import CONTROLLERS, all_experiments
from experiments.testbed import (  # noqa: F401 (re-exported: the system files' API)
    FMU_REL, PHYSICAL_LQR_STEPS, ROOT, SYSTEMS_DIR, TestbedExperiment)

FMU_SOURCES = ROOT / "fmu_sources"  # one pythonfmu shell per FMU that build_fmus.py builds


def shipped() -> list[TestbedExperiment]:
    """Every experiment whose system file ships in ``systems/``: the catalog's, for
    each controller that ``build_fmus.py`` builds (has a shell in ``fmu_sources/``)."""
    built = {p.stem for p in FMU_SOURCES.glob("*.py")}
    return [PHYSICAL_LQR_STEPS] + [e for _, _, e in all_experiments([c for c in CONTROLLERS if c.fmu in built])]


def write_systems(dest: Path = SYSTEMS_DIR, experiments=None, systems=None) -> list[Path]:
    """Write the ``.ssd`` of each experiment (or the given ``systems``) into ``dest``.

    cosim's writer declares connectors from the FMUs' model descriptions, so
    the FMUs must be built first (``python build_fmus.py``).
    """
    from cosim.ssp import write_ssd

    dest.mkdir(parents=True, exist_ok=True)
    out = []
    if systems is None:
        systems = [e.system() for e in (experiments if experiments is not None else shipped())]
    for s in systems:
        path = dest / f"{s.name}.ssd"
        write_ssd(s, path)
        out.append(path)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="write the shipped testbed system files")
    ap.add_argument("--dest", type=Path, default=SYSTEMS_DIR)
    args = ap.parse_args(argv)
    for p in write_systems(args.dest):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
