"""The main job (python -m experiments): the report it promises, reproducibility, a user's own controller.

The report checks read one run of the whole job (tests/conftest.py ``main_job``: every
controller, experiment and section on the native FMUs, one plant seed, a short campaign):
every section and table the README and docs/experiments.md promise is there with a row per
controller, the tables show what results.json holds, every claim has a verdict, the campaign
wrote its files, and every figure the pages show exists.
"""
import json
import math
from pathlib import Path

import pytest

from experiments.catalog import CONTROLLERS, KINDS, experiment
from experiments.claims import CLAIMS
from experiments.main import main
from experiments.report import fmt

USER_FIXTURE = Path(__file__).parent / "fmu_fixtures" / "user_controller" / "UserPID.py"
AXES = ("pitch", "roll", "yaw")

#: the report's sections, in order (## headings of tables.md)
SECTIONS = ["Testbed control: the paper's Tables 5-7", "One-by-one steps (the paper's Figs. 7, 18)",
            "Anti-disturbance (the paper's Figs. 22, 23)", "Control effort", "Sweep over the 16 working regions",
            "Identification: modelling accuracy (the paper's Tables 2-4)",
            "6-DOF quadrotor: Islam et al.'s LQR / 1-DOF LQG / 2-DOF LQG tracking study",
            "Robustness campaign: every controller over sampled plants", "Claims of the two papers, checked"]


def _run(out, fmu_dir, *extra):
    argv = ["--out", str(out), "--fmus", str(fmu_dir), "--only", "simultaneous", "--no-extra", *extra]
    assert main(argv) == 0
    return json.loads((out / "results.json").read_text())


def _md_tables(md: str) -> dict[str, tuple[list[str], list[list[str]]]]:
    """tables.md's tables: {title: (header, rows)}, the cells stripped."""
    tables, lines = {}, md.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("**") and line.endswith("**") and i + 2 < len(lines) and lines[i + 2].startswith("| "):
            rows = []
            for row in lines[i + 2:]:
                if not row.startswith("|"):
                    break
                rows.append([c.strip() for c in row.strip()[1:-1].split(" | ")])
            tables[line.strip("*")] = (rows[0], rows[2:])  # rows[1]: the |---| rule
    return tables


def _table(tables: dict, name: str) -> tuple[list[str], list[list[str]]]:
    """The table titled ``name``, or the one table titled ``name: ...``."""
    if name in tables:
        return tables[name]
    [hit] = [t for title, t in tables.items() if title.startswith(name + ":")]
    return hit


@pytest.fixture(scope="module")
def report(main_job):
    """(results.json, tables.md text, its tables) of the session's main-job run."""
    md = (main_job / "tables.md").read_text()
    return json.loads((main_job / "results.json").read_text()), md, _md_tables(md)


# ---------------------------------------------------------------------------------- what the report promises
def test_every_section_and_table_is_there_with_a_row_per_controller(report):
    res, md, tables = report
    assert [line[3:] for line in md.splitlines() if line.startswith("## ")] == SECTIONS
    labels = [c.label for c in CONTROLLERS]
    for n in range(2, 8):
        assert [t for t in tables if t.startswith(f"Table {n}:")], f"Table {n} missing from tables.md"
    for n in (5, 6, 7):
        assert [r[0] for r in _table(tables, f"Table {n}")[1]] == labels, f"Table {n}"
    assert [r[0] for r in _table(tables, "Control effort [V]")[1]] == labels
    assert {r[0] for r in _table(tables, "Disturbance rejection")[1]} == set(labels)
    assert {r[0] for r in _table(tables, "Every transition")[1]} == set(labels)
    header, rows = _table(tables, "Steady-state error by region [deg]")
    assert header[2:] == labels and {int(r[0]) for r in rows} == set(range(1, 17))  # every working region
    assert set(res) == {"testbed", "failed_runs", "identification", "quad6_study", "campaign", "claims"}
    assert res["failed_runs"] == []
    assert set(res["testbed"]) == {c.key for c in CONTROLLERS}
    for key, kinds in res["testbed"].items():
        assert set(kinds) == set(KINDS), key


def test_tables_5_to_7_show_what_results_json_holds(report):
    res, _, tables = report
    for n, name in ((5, "ss_std"), (6, "overshoot"), (7, "transient_time")):
        rows = {r[0]: r for r in _table(tables, f"Table {n}")[1]}
        for c in CONTROLLERS:
            tab = res["testbed"][c.key]["simultaneous"]["tables"]
            for i, axis in enumerate(AXES):
                assert rows[c.label][1 + 2 * i] == fmt(tab[axis][name]), (n, c.key, axis)
            if name == "ss_std":
                assert all(0.02 < tab[a][name] < 2.0 for a in AXES), (c.key, tab)


def test_every_claim_has_a_verdict(report):
    res, _, tables = report
    claims = res["claims"]
    assert [c["key"] for c in claims] == [key for key, _, _ in CLAIMS]
    for c in claims:
        assert c["verdict"] in ("supported", "not supported"), c  # none "not evaluated": every input ran
        assert c["detail"]
    header, rows = _table(tables, "Claims")
    assert header[-2:] == ["campaign: holds on", "campaign: paired differences"]
    assert [(r[0], r[1]) for r in rows] == [(c["claim"], c["verdict"]) for c in claims]
    # where the campaign can test a claim (a scenario with steps: all but the pulses claim) the
    # table says on how many of its plants it holds, and the paired differences
    campaign = {c["key"]: c for c in res["campaign"]["claims"]}
    assert {k for k, c in campaign.items() if c["status"] == "evaluated"} == {"wu-control", "wu-faster", "lqg-noise"}
    assert "scenario" in campaign["wu-disturbance"]["detail"]
    for c, row in zip(claims, rows):
        if c["key"] not in campaign:
            assert row[3:] == ["-", "-"], row
        elif campaign[c["key"]]["status"] == "evaluated":
            assert f"of {campaign[c['key']]['n_plants']} plants" in row[3] and " minus " in row[4], row
        else:
            assert row[3] == "not evaluated" and row[4] == campaign[c["key"]]["detail"], row


def test_campaign_section_and_files(report, main_job):
    from experiments.campaign.report import read_csv

    res, _, tables = report
    camp = main_job / "campaign"
    for name in ("flights.csv", "summary.json", "campaign.json", "index.html"):
        assert (camp / name).is_file(), name
    n = res["campaign"]["settings"]["flights"]
    rows = read_csv(camp / "flights.csv")
    keys = [c.key for c in CONTROLLERS]
    assert sorted((r["controller"], r["flight"]) for r in rows) == sorted((k, f) for k in keys for f in range(n))
    assert set(res["campaign"]["controllers"]) == set(keys)
    assert [r[:2] for r in _table(tables, "Flights and success rate")[1]] == [[k, str(n)] for k in keys]
    metrics = _table(tables, "Median [95 % bootstrap interval] over the flights that ran to their end")
    assert metrics[0] == ["metric", *keys] and len(metrics[1]) >= 10


def test_every_figure_shown_exists(main_job):
    import re

    html = (main_job / "index.html").read_text()
    shown = re.findall(r"<img src='([^']+)'", html)
    assert len(shown) >= len(CONTROLLERS) * len(KINDS)
    for src in shown:
        assert (main_job / src).stat().st_size > 1000, src
    for c in CONTROLLERS:  # every run has its figure
        for kind in KINDS:
            assert f"figures/{experiment(c, kind).name}.png" in shown, (c.key, kind)
    for a in AXES:
        assert f"figures/compare_simultaneous_{a}.png" in shown


# ---------------------------------------------------------------------------------- reproducible, user controllers
def test_same_command_twice_gives_bit_identical_results_json(fmu_dir, tmp_path):
    a = tmp_path / "a"
    b = tmp_path / "b"
    _run(a, fmu_dir, "--controllers", "PhysicalLQR")
    _run(b, fmu_dir, "--controllers", "PhysicalLQR")
    assert (a / "results.json").read_bytes() == (b / "results.json").read_bytes()
    assert (a / "tables.md").read_bytes() == (b / "tables.md").read_bytes()


def test_user_controller_recipe(fmu_dir, tmp_path):
    """README recipe: build your FMU with the testbed controller interface, pass --controller KEY=PATH."""
    from pythonfmu.builder import FmuBuilder

    fmu = Path(FmuBuilder.build_FMU(USER_FIXTURE, dest=tmp_path))
    res = _run(tmp_path / "rep", fmu_dir, "--controllers", "PhysicalLQR", "--controller", f"UserPID={fmu}")
    mine = res["testbed"]["UserPID"]["simultaneous"]
    assert not mine["stop_contact"]
    for axis in AXES:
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
