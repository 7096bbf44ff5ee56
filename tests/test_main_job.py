"""The main job (python -m experiments): reproducibility and a user's own controller."""
import json
import math
from pathlib import Path

import pytest

from experiments.main import main

USER_FIXTURE = Path(__file__).parent / "fmu_fixtures" / "user_controller" / "UserPID.py"


def _run(out, fmu_dir, *extra):
    argv = ["--out", str(out), "--fmus", str(fmu_dir), "--only", "simultaneous", "--no-extra", *extra]
    assert main(argv) == 0
    return json.loads((out / "results.json").read_text())


def test_same_command_twice_gives_bit_identical_results_json(fmu_dir, tmp_path):
    a = tmp_path / "a"
    b = tmp_path / "b"
    _run(a, fmu_dir, "--controllers", "PhysicalLQR")
    _run(b, fmu_dir, "--controllers", "PhysicalLQR")
    assert (a / "results.json").read_bytes() == (b / "results.json").read_bytes()
    assert (a / "tables.md").read_bytes() == (b / "tables.md").read_bytes()


def test_results_json_holds_the_table_numbers(fmu_dir, tmp_path):
    res = _run(tmp_path / "r", fmu_dir, "--controllers", "PhysicalLQR")
    tab = res["testbed"]["PhysicalLQR"]["simultaneous"]["tables"]
    md = (tmp_path / "r" / "tables.md").read_text()
    table5 = md[md.index("**Table 5"):md.index("**Table 6")]
    row = next(line for line in table5.splitlines() if line.startswith("| physical-model LQR |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    for i, axis in enumerate(("pitch", "roll", "yaw")):
        v = tab[axis]["ss_std"]
        assert 0.05 < v < 2.0
        assert cells[1 + 2 * i] == f"{v:.3f}"  # Table 5 shows what results.json holds
    html = (tmp_path / "r" / "index.html").read_text()
    fig = "figures/testbed_physicallqr_simultaneous.png"
    assert fig in html and (tmp_path / "r" / fig).is_file()


def test_user_controller_recipe(fmu_dir, tmp_path):
    """README recipe: build your FMU with the testbed controller interface, pass --controller KEY=PATH."""
    from pythonfmu.builder import FmuBuilder

    fmu = Path(FmuBuilder.build_FMU(USER_FIXTURE, dest=tmp_path))
    res = _run(tmp_path / "rep", fmu_dir, "--controllers", "PhysicalLQR", "--controller", f"UserPID={fmu}")
    mine = res["testbed"]["UserPID"]["simultaneous"]
    assert not mine["stop_contact"]
    for axis in ("pitch", "roll", "yaw"):
        assert mine["tables"][axis]["ss_std"] is not None and math.isfinite(mine["tables"][axis]["ss_std"])
    md = (tmp_path / "rep" / "tables.md").read_text()
    assert "UserPID (user)" in md and "physical-model LQR" in md
    ssd = tmp_path / "rep" / "systems" / "testbed_userpid_simultaneous.ssd"
    assert ssd.is_file()  # the user's experiment as a system file, runnable elsewhere
    import cosim

    again = cosim.simulate(ssd)
    assert again.data["plant.pitch"][-1] == pytest.approx(22.0, abs=2.0)  # back at horizontal


def test_relative_fmu_folder(fmu_dir, tmp_path, monkeypatch):
    """`make demo` passes --fmus fmus: relative to the working directory, not to systems/."""
    monkeypatch.chdir(fmu_dir.parent)
    _run(tmp_path / "rel", Path("fmus"), "--controllers", "PhysicalLQR", "--seeds", "3")


def test_bad_user_controller_argument_is_refused(fmu_dir, tmp_path, capsys):
    assert main(["--out", str(tmp_path), "--fmus", str(fmu_dir), "--controller", "nofmu"]) == 2
    assert "expected KEY=PATH.fmu" in capsys.readouterr().err


def test_a_failing_user_controller_is_reported_and_the_rest_goes_on(fmu_dir, tmp_path):
    from pythonfmu.builder import FmuBuilder

    fmu = Path(FmuBuilder.build_FMU(USER_FIXTURE.parent / "UserBroken.py", dest=tmp_path))
    res = _run(tmp_path / "rep", fmu_dir, "--controllers", "PhysicalLQR", "--seeds", "3",
               "--controller", f"UserBroken={fmu}")
    assert "UserBroken" not in res["testbed"] and "PhysicalLQR" in res["testbed"]
    [f] = res["failed_runs"]
    assert (f["controller"], f["kind"], f["seed"]) == ("UserBroken", "simultaneous", 3)
    assert "controller" in f["error"] and "fmi2DoStep" in f["error"]
    md = (tmp_path / "rep" / "tables.md").read_text()
    assert "Failed runs" in md and "UserBroken" in md
    # the rows recorded until the failure were kept
    partial = (tmp_path / "rep" / "runs" / "testbed_userbroken_simultaneous_seed3.csv").read_text().splitlines()
    assert 15 <= len(partial) - 1 <= 25
