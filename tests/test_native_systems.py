"""Every shipped system file gives the same trajectories in the three flavours (issue 9 item 3).

pythonfmu (fmus/), native FMI 2.0 (fmus/native/) and native FMI 3.0 (fmus/fmi3/),
noise and turbulence on as the files set them, whole experiments, every recorded
variable: largest difference <= 1e-9.  The cores draw noise from `prng`, which C
reproduces bit for bit; the C models follow the Python cores' order of operations.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import cosim

ROOT = Path(__file__).resolve().parents[1]
SYSTEMS = sorted((ROOT / "systems").glob("*.ssd"))
TOL = 1e-9
pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="no C compiler: the native flavours are not built")


def _largest_difference(a: cosim.Result, b: cosim.Result) -> tuple[float, str]:
    worst, where = 0.0, ""
    assert len(a["time"]) == len(b["time"]), "different numbers of rows"
    for name in a.names:
        x, y = np.asarray(a[name], dtype=float), np.asarray(b[name], dtype=float)
        d = float(np.max(np.abs(x - y)))
        if not d <= worst:
            worst, where = d, name
    return worst, where


def _run(system: cosim.System, fmu_dir: Path) -> tuple[cosim.Result, tuple[str, float] | None]:
    """The result of a run and, for a run an FMU stopped, (component, time) of the failure.

    Some MATLAB readings of the 6-DOF LQG are unstable (``*_matlab_qxu_neg`` with
    noise): the plant diverges, which is an error in every flavour; the flavours
    must then fail alike, at the same step, after the same rows."""
    try:
        return cosim.simulate(system, fmu_dir=fmu_dir), None
    except cosim.FmuCallError as err:
        return err.result, (err.component, err.time)


@pytest.mark.parametrize("path", SYSTEMS, ids=[p.stem for p in SYSTEMS])
def test_three_flavours_agree(path, fmu_dir):
    system = cosim.load_system(path)
    ref, ref_failure = _run(system, fmu_dir)
    for flavour in ("native", "fmi3"):
        other, failure = _run(system, fmu_dir / flavour)
        assert failure == ref_failure, f"{path.stem}: pythonfmu ended with {ref_failure}, {flavour} with {failure}"
        worst, where = _largest_difference(ref, other)
        print(f"{path.stem}: pythonfmu vs {flavour}: {worst:.3g} ({where}), failure {failure}")
        assert worst <= TOL, f"{path.stem}: {flavour} differs from pythonfmu by {worst:.3g} in {where}"
