"""System files of the shipped experiments (SSP ``.ssd`` under ``systems/``).

A testbed experiment is four FMUs connected by name -- ``setpoints`` and
``disturbance`` feed ``plant`` and ``controller``, which close the loop --
plus its schedules as FMU parameters, so it runs without this project's
Python code (our master, libcosim, any SSP importer). The 6-DOF study's
cases (``systems/quad6_*.ssd``, :func:`experiments.quad6_study.quad6_system`)
are written here too.

Every String parameter that has a numeric form (:mod:`signals.numeric`: the
Setpoints ``schedule``, the Disturbance ``pulses``, the Trajectory ``kind``, the
Quad6LQG ``reading``) is written in that form when it fits (at most 32 setpoint
rows, 16 pulses), so the shipped loops run in a host that sets only numbers
(OMSimulator drops String parameters). The numeric values are the doubles the
String parses to: the trajectories are the same bit for bit.

``python -m experiments.systems`` rewrites the shipped files (after
``python build_fmus.py``: the writer reads the FMUs' connectors); a test
checks that the committed files equal what this module writes.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from experiments.catalog import CONTROLLERS, all_experiments
from signals.numeric import numeric_form
from experiments.testbed import (  # noqa: F401 (re-exported: the system files' API)
    FMU_REL, PHYSICAL_LQR_STEPS, ROOT, SYSTEMS_DIR, TestbedExperiment)

FMU_SOURCES = ROOT / "fmu_sources"  # one pythonfmu shell per FMU that build_fmus.py builds


def shipped() -> list[TestbedExperiment]:
    """Every experiment whose system file ships in ``systems/``: the catalog's, for
    each controller that ``build_fmus.py`` builds (has a shell in ``fmu_sources/``)."""
    built = {p.stem for p in FMU_SOURCES.glob("*.py")}
    return [PHYSICAL_LQR_STEPS] + [e for _, _, e in all_experiments([c for c in CONTROLLERS if c.fmu in built])]


def quad6_systems(fmu_dir: Path = ROOT / "fmus") -> list:
    """The 6-DOF study's systems (as :func:`experiments.quad6_study.write_systems` builds them)."""
    from experiments import quad6_study as st

    return [st.quad6_system(traj, case, label, fmu_dir=Path(fmu_dir).resolve())
            for traj in st.TRAJECTORIES for case in st.CASES for label, _, _ in st.CONTROLLERS]


def write_systems(dest: Path = SYSTEMS_DIR, experiments=None, systems=None,
                  fmu_dir: Path = ROOT / "fmus") -> list[Path]:
    """Write the ``.ssd`` of each experiment (or the given ``systems``) into ``dest``,
    String parameters in their numeric form (:func:`numeric_form`).

    Without ``experiments`` and ``systems``: every shipped system, the testbed
    experiments and the 6-DOF study's cases (FMUs in ``fmu_dir``). cosim's writer
    declares connectors from the FMUs' model descriptions, so the FMUs must be built
    first (``python build_fmus.py``).
    """
    from cosim.ssp import write_ssd

    dest.mkdir(parents=True, exist_ok=True)
    out = []
    if systems is None:
        systems = [e.system() for e in (experiments if experiments is not None else shipped())]
        if experiments is None:
            systems += quad6_systems(fmu_dir)
    for s in systems:
        path = dest / f"{s.name}.ssd"
        write_ssd(numeric_form(s), path)
        out.append(path)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="write the shipped system files")
    ap.add_argument("--dest", type=Path, default=SYSTEMS_DIR)
    args = ap.parse_args(argv)
    for p in write_systems(args.dest):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
