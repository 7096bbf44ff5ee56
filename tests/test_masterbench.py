"""The master benchmark keeps our master's row honest.

Runs every case on this project's master (all cosim variants), and the fast
cases on libcosim, through the suite itself (one worker subprocess per cell),
then checks the rows against the closed-form references and the facts the
suite exists to show (issue 12):

* libcosim's fixed-step scheme is a Jacobi scheme: on two-mass its error
  equals cosim-jacobi's;
* both our schemes converge at order 1 on two-mass;
* Gauss-Seidel survives the stiff case at h = 0.02 s where Jacobi diverges.

The cofmupy adapter needs its own venv from PyPI (about 1.5 min the first
time): one test, skipped when the venv cannot be made.
"""
from __future__ import annotations

import importlib.util
import json
import math
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from masterbench import report
from masterbench.build import build as build_suite
from masterbench.case import Run, observed_order
from masterbench.cases import NAMES, load
from masterbench.masters import all_masters, load as load_master
from masterbench.suite import run_suite

HAVE_LIBCOSIM = importlib.util.find_spec("libcosimpy") is not None
if not HAVE_LIBCOSIM and os.environ.get("CI"):
    raise RuntimeError("CI must run the libcosim rows: install the dev extra (libcosimpy)")

COSIM = [m for m in all_masters() if m.name.startswith("cosim-")]
LIBCOSIM_CASES = ["two-mass", "two-mass-stiff", "multi-rate", "algebraic-loop", "discard", "terminate", "types",
                  "feedthrough-chain"]


@pytest.fixture(scope="module")
def suite_fmus(fmu_dir):
    """The suite's FMUs and SSPs beside the project's FMUs (quadrotor case)."""
    dest = fmu_dir / "masterbench"
    build_suite(dest, quiet=True)
    return dest


@pytest.fixture(scope="module")
def cosim_rows(suite_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("masterbench_cosim")
    results = run_suite([load(n) for n in NAMES], COSIM, out, suite_fmus, log=lambda *a: None)
    data = report.write(results, COSIM, out)
    return {c["name"]: c["masters"] for c in data["cases"]}, out


@pytest.fixture(scope="module")
def libcosim_rows(suite_fmus, tmp_path_factory):
    if not HAVE_LIBCOSIM:
        pytest.skip("libcosimpy not installed")
    out = tmp_path_factory.mktemp("masterbench_libcosim")
    masters = [load_master("libcosim")]
    results = run_suite([load(n) for n in LIBCOSIM_CASES], masters, out, suite_fmus, log=lambda *a: None)
    return {r.case.name: {m: s.to_json() for m, s in r.scores.items()} for r in results}


def test_summary_json_has_the_issue_schema(cosim_rows):
    rows, out = cosim_rows
    data = json.loads((out / "summary.json").read_text())
    assert set(data) == {"cases"} and [c["name"] for c in data["cases"]] == list(NAMES)
    for case in data["cases"]:
        assert set(case) == {"name", "masters"}
        assert case["masters"], case["name"]
        for name, cell in case["masters"].items():
            assert set(cell) == {"status", "max_error", "order", "us_per_step", "note"}, (case["name"], name)
            assert cell["status"] in ("pass", "fail", "not supported")
            for key in ("max_error", "order", "us_per_step"):
                assert cell[key] is None or isinstance(cell[key], float)
            assert isinstance(cell["note"], str) and cell["note"]
    md = (out / "summary.md").read_text()
    html = (out / "index.html").read_text()
    for name in NAMES:
        assert f"## {name}:" in md and f"id='{name}'" in html


def test_two_mass_first_order_for_both_schemes(cosim_rows):
    rows, _ = cosim_rows
    for master in ("cosim-jacobi", "cosim-gauss-seidel"):
        cell = rows["two-mass"][master]
        assert cell["status"] == "pass", cell
        assert 0.97 < cell["order"] < 1.03, cell
        assert cell["max_error"] < 1e-2
        assert cell["us_per_step"] > 0


def test_gauss_seidel_survives_the_stiff_step_where_jacobi_diverges(cosim_rows):
    from masterbench.cases.two_mass_stiff import spectral_radius

    rows, _ = cosim_rows
    gs, ja = rows["two-mass-stiff"]["cosim-gauss-seidel"], rows["two-mass-stiff"]["cosim-jacobi"]
    assert gs["status"] == "pass", gs
    assert ja["status"] == "fail" and "grows beyond" in ja["note"] and "h = 0.02" in ja["note"], ja
    assert ja["max_error"] > 10 and gs["max_error"] < 0.5  # at h = 0.02
    assert spectral_radius("jacobi", 0.02) > 1.006 and abs(spectral_radius("gauss-seidel", 0.02) - 1) < 1e-9


def test_cosim_rows_against_the_references(cosim_rows):
    rows, _ = cosim_rows
    expect = {
        ("multi-rate", "cosim-jacobi"): "pass",
        ("multi-rate", "cosim-gauss-seidel"): "pass",
        ("algebraic-loop", "cosim-jacobi"): "fail",  # one step of delay in the loop
        ("algebraic-loop", "cosim-gauss-seidel"): "not supported",  # refused without iteration
        ("algebraic-loop", "cosim-jacobi-iterate"): "pass",
        ("algebraic-loop", "cosim-gauss-seidel-iterate"): "pass",
        ("discard", "cosim-jacobi"): "not supported",
        ("discard", "cosim-jacobi-retry"): "pass",
        ("discard", "cosim-gauss-seidel-retry"): "pass",
        ("feedthrough-chain", "cosim-gauss-seidel"): "pass",
        ("feedthrough-chain", "cosim-jacobi"): "fail",
        ("timeout", "cosim-gauss-seidel"): "fail",  # no call timeout by default: waits and goes on
        ("timeout", "cosim-gauss-seidel-watchdog"): "pass",
        ("quadrotor-physical-lqr", "cosim-gauss-seidel"): "pass",  # its own reference, reproduced
    }
    for (case, master), status in expect.items():
        assert rows[case][master]["status"] == status, (case, master, rows[case][master])
    assert rows["algebraic-loop"]["cosim-gauss-seidel-iterate"]["max_error"] < 1e-9
    assert rows["feedthrough-chain"]["cosim-gauss-seidel"]["max_error"] < 1e-12
    assert "did not return within the call timeout" in rows["timeout"]["cosim-gauss-seidel-watchdog"]["note"]
    # what the master on this branch does for termination and String connections, whatever it is,
    # is reported as a status with a note, never a crash of the suite
    for case in ("terminate", "types"):
        for master in ("cosim-jacobi", "cosim-gauss-seidel"):
            assert rows[case][master]["status"] in ("pass", "fail", "not supported") and rows[case][master]["note"]


def test_libcosim_rows_and_the_jacobi_fact(cosim_rows, libcosim_rows):
    rows, _ = cosim_rows
    lc = libcosim_rows
    # libcosim's fixed-step algorithm is a Jacobi scheme: the same error as ours on two-mass
    ours, theirs = rows["two-mass"]["cosim-jacobi"], lc["two-mass"]["libcosim"]
    assert theirs["status"] == "pass"
    assert math.isclose(theirs["max_error"], ours["max_error"], rel_tol=1e-9), (theirs, ours)
    assert math.isclose(theirs["order"], ours["order"], rel_tol=1e-6)
    assert lc["two-mass-stiff"]["libcosim"]["status"] == "fail"
    assert math.isclose(lc["two-mass-stiff"]["libcosim"]["max_error"], rows["two-mass-stiff"]["cosim-jacobi"]["max_error"],
                        rel_tol=1e-9)
    # multi-rate through osp:StepSizeHint: equal to our Jacobi multi-rate
    assert lc["multi-rate"]["libcosim"]["status"] == "pass"
    assert math.isclose(lc["multi-rate"]["libcosim"]["max_error"], rows["multi-rate"]["cosim-jacobi"]["max_error"],
                        rel_tol=1e-9)
    assert lc["discard"]["libcosim"]["status"] == "not supported"
    assert lc["feedthrough-chain"]["libcosim"]["status"] == "fail"  # Jacobi: each connection one step late


def test_committed_ssd_files_are_the_built_ones(suite_fmus):
    for name in NAMES:
        case = load(name)
        with zipfile.ZipFile(suite_fmus / f"{name}.ssp") as z:
            built = z.read("SystemStructure.ssd").decode()
        committed = (case.folder / f"{name}.ssd").read_text()
        if name == "quadrotor-physical-lqr":  # FMU flavour may differ (fmus/native when built)
            continue
        assert committed == built, f"{name}: run python -m masterbench.build --write-ssd"


def test_a_hanging_master_is_killed_at_the_case_timeout(suite_fmus, tmp_path):
    from dataclasses import replace

    case = replace(load("timeout"), timeout=2.0)  # the FMU blocks for 4 s
    results = run_suite([case], [load_master("cosim-gauss-seidel")], tmp_path, suite_fmus, log=lambda *a: None)
    cell = results[0].scores["cosim-gauss-seidel"]
    assert cell.status == "fail" and "killed after 2 s" in cell.note, cell


def test_command_line_with_a_relative_out(suite_fmus, tmp_path):
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    p = subprocess.run([sys.executable, "-m", "masterbench", "--masters", "cosim-gauss-seidel", "--cases",
                        "feedthrough-chain", "--out", "rel", "--fmus", str(suite_fmus)], cwd=tmp_path,
                       capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=str(root)), timeout=300)
    assert p.returncode == 0, p.stderr
    data = json.loads((tmp_path / "rel" / "summary.json").read_text())
    assert data["cases"][0]["masters"]["cosim-gauss-seidel"]["status"] == "pass"
    assert "1 pass, 0 fail" in p.stdout


def test_scoring_helpers():
    assert observed_order([4e-3, 2e-3, 1e-3], [0.04, 0.02, 0.01]) == pytest.approx([1.0, 1.0])
    case = load("two-mass")
    bad = case.score(case, [Run(h, np.zeros(0), {}, error="boom") for h in case.steps])
    assert bad.status == "fail" and "boom" in bad.note


def test_cofmupy_in_its_own_venv(suite_fmus, tmp_path):
    """cofmupy from PyPI in build/cofmupy-venv (made here if missing); skipped when it cannot be made."""
    from masterbench.masters.cofmupy import ensure_venv

    try:
        ensure_venv(log=lambda *a: None)
    except Exception as exc:  # no network to PyPI, ...
        pytest.skip(f"cofmupy venv unavailable: {exc}")
    masters = [load_master("cofmupy")]
    results = run_suite([load("two-mass")], masters, tmp_path, suite_fmus, log=lambda *a: None)
    cell = results[0].scores["cofmupy"]
    assert cell.status == "pass", cell
    assert 0.95 < cell.order < 1.05
