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
time): one test, skipped when the venv cannot be made.  So does Ecos
(ecospy, about 30 s the first time, and Debian's libtbb12): one test that
checks its rows against the exact Jacobi recurrence of the two-mass
oscillator, skipped only when ecospy or libtbb12 cannot be installed.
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
def suite_fmus(masterbench_fmus):
    """The suite's FMUs and SSPs beside the project's FMUs (quadrotor case): tests/conftest.py."""
    return masterbench_fmus


@pytest.fixture(scope="module")
def suite_runs(suite_fmus, tmp_path_factory):
    """Every case on our masters and the fast ones on libcosim, as run_suite runs them; the
    cells are independent worker processes, so three run_suite calls go in parallel (half the
    cases each for ours, libcosim beside them): {"cosim": (results, out), "libcosim": results}."""
    from concurrent.futures import ThreadPoolExecutor

    cosim_out = tmp_path_factory.mktemp("masterbench_cosim")
    lib_out = tmp_path_factory.mktemp("masterbench_libcosim")
    quiet = lambda *a: None  # noqa: E731
    with ThreadPoolExecutor(3) as pool:
        halves = [pool.submit(run_suite, [load(n) for n in NAMES[i::2]], COSIM, cosim_out, suite_fmus, quiet)
                  for i in (0, 1)]
        lib = (pool.submit(run_suite, [load(n) for n in LIBCOSIM_CASES], [load_master("libcosim")], lib_out,
                           suite_fmus, quiet) if HAVE_LIBCOSIM else None)
        by_name = {r.case.name: r for h in halves for r in h.result()}
        return {"cosim": ([by_name[n] for n in NAMES], cosim_out), "libcosim": lib.result() if lib else None}


@pytest.fixture(scope="module")
def cosim_rows(suite_runs):
    results, out = suite_runs["cosim"]
    data = report.write(results, COSIM, out)
    return {c["name"]: c["masters"] for c in data["cases"]}, out


@pytest.fixture(scope="module")
def libcosim_rows(suite_runs):
    if suite_runs["libcosim"] is None:
        pytest.skip("libcosimpy not installed")
    return {r.case.name: {m: s.to_json() for m, s in r.scores.items()} for r in suite_runs["libcosim"]}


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


def test_cofmupy_in_its_own_venv(suite_fmus, cofmupy_python, tmp_path):
    """cofmupy from PyPI in build/cofmupy-venv (tests/conftest.py cofmupy_python: skipped when it cannot be made)."""
    masters = [load_master("cofmupy")]
    results = run_suite([load("two-mass")], masters, tmp_path, suite_fmus, log=lambda *a: None)
    cell = results[0].scores["cofmupy"]
    assert cell.status == "pass", cell
    assert 0.95 < cell.order < 1.05


def _jacobi_two_mass(h: float, n: int, m2_multiple: int = 1, gauss_seidel: bool = False) -> np.ndarray:
    """Rows (m1.x, m2.x) after each of ``n`` steps of an exact Jacobi master on the two-mass case.

    Each MbMass steps its own mass exactly for a held input, so a Jacobi
    step is z_i <- expm(M_i h_i) [z_i, x_other(t)] with the augmented matrix
    M_i of the mass and its held input: the scheme's own answer to rounding,
    O(h) away from both the closed form and a Gauss-Seidel master.  With
    ``m2_multiple`` = k, m2 steps k h every k-th base step and (Ecos's
    decimation) its new position is connected at once, one base step
    before the end of its step.  ``gauss_seidel``: m2 takes m1's new
    position instead (for the contrast).
    """
    from scipy.linalg import expm

    from masterbench.cases.two_mass import K1, K2, KC, M1, M2, X10

    def step_map(m, k, dt):
        return expm(np.array([[0.0, 1.0, 0.0], [-(k + KC) / m, 0.0, KC / m], [0.0, 0.0, 0.0]]) * dt)[:2]

    e1, e2 = step_map(M1, K1, h), step_map(M2, K2, m2_multiple * h)
    z1, z2 = np.array([X10, 0.0]), np.array([0.0, 0.0])
    rows = np.zeros((n, 2))
    for s in range(n):
        x1, x2 = z1[0], z2[0]  # the outputs at the start of the step: what Jacobi connects
        z1 = e1 @ np.array([z1[0], z1[1], x2])
        if s % m2_multiple == 0:
            z2 = e2 @ np.array([z2[0], z2[1], z1[0] if gauss_seidel else x1])
        rows[s] = z1[0], z2[0]
    return rows


def test_ecos_in_its_own_venv(suite_fmus, tmp_path):
    """Ecos (PyPI ecospy, its C++ engine) in build/ecos-venv (made here if missing: about 30 s).

    Its rows equal the exact Jacobi recurrence within 1e-12 m (measured:
    1.6e-15): on multi-rate through the suite (every step of the sweep; the
    case passes its closed-form criterion at order 1 and m2 steps at 2 h
    from osp:StepSizeHint), and on two-mass at h = 0.01 s through the
    adapter alone (within the case's 5e-3 m of the closed form).  Skipped
    only when the venv cannot be made or ``import ecospy`` fails (no
    PyPI, no libtbb12), with that reason.
    """
    from masterbench.case import Context, max_abs_error
    from masterbench.cases.two_mass import oscillator_reference
    from masterbench.masters.ecos import _log_note, ssd_signature

    ecos = load_master("ecos")
    why = ecos.prepare(log=lambda *a: None)
    if why is not None:
        pytest.skip(why)
    types, sets = ssd_signature(suite_fmus / "types.ssp")
    assert (types["src.count"], types["src.odd"], types["src.label"], types["sink.ok"]) == \
        ("Integer", "Boolean", "String", "Real") and sets == []
    assert ssd_signature(suite_fmus / "two-mass.ssp")[1] == ["parameters"]
    assert _log_note("[2026-01-01 00:00:00.000] [ecos] [debug] [/tmp/ecos_ssp_0a-1/resources/A.fmu] fmi2Warning "
                     "[a//tmp/ecos_ssp_0a-1/resources/A.fmu t=1] refused\n[x] [ecos] [debug] Initialized.") == \
        "Ecos log: [debug] [A.fmu] fmi2Warning [a/A.fmu t=1] refused"

    def check_rows(case, r, multiple):
        n = int(round((case.stop_time - case.start_time) / r.h))
        assert r.error is None and len(r.time) == n and abs(r.time[-1] - case.stop_time) < 1e-9, (case.name, r)
        got = np.column_stack([r.column("m1.x"), r.column("m2.x")])
        dev = np.max(np.abs(got - _jacobi_two_mass(r.h, n, multiple)))
        assert dev < 1e-12, (case.name, r.h, dev)

    case = load("multi-rate")
    cell = run_suite([case], [ecos], tmp_path, suite_fmus, log=lambda *a: None)[0].scores["ecos"]
    assert cell.status == "pass" and "m2 stepped at 2 h" in cell.note, cell
    assert 0.97 < cell.order < 1.03 and cell.us_per_step > 0, cell
    runs = [Run.from_json(d) for d in json.loads((tmp_path / "runs" / case.name / "ecos" / "runs.json")
                                                 .read_text())["runs"]]
    assert [r.h for r in runs] == list(case.steps)
    for r in runs:
        check_rows(case, r, 2)

    case = load("two-mass")
    ctx = Context(ssp=suite_fmus / "two-mass.ssp", fmu_dir=suite_fmus, workdir=tmp_path / "two-mass")
    ctx.workdir.mkdir()
    r = ecos.run(case, 0.01, ctx)  # not the file's step: the adapter writes the SSP at h
    check_rows(case, r, 1)
    assert max_abs_error(r, oscillator_reference(), ["m1.x", "m2.x"]) < 5e-3
    # a Gauss-Seidel master is O(h) away (3.6e-3 m here): 1e-12 tells the schemes apart
    assert np.max(np.abs(_jacobi_two_mass(0.01, 400) - _jacobi_two_mass(0.01, 400, gauss_seidel=True))) > 1e-4


def test_ecos_not_available_names_the_missing_library(tmp_path):
    """Without libtbb12 ``import ecospy`` fails; the column says so (a fake venv Python, no Ecos needed)."""
    from masterbench.masters.ecos import check_import

    fake = tmp_path / "python"
    fake.write_text("#!/bin/sh\necho 'OSError: libtbb.so.12: cannot open shared object file: No such file or "
                    "directory' >&2\nexit 1\n")
    fake.chmod(0o755)
    why = check_import(fake)
    assert why.startswith("Ecos not available: ecospy's libecosc.so needs Debian's libtbb12 "
                          "(apt-get install libtbb12): OSError: libtbb.so.12"), why
    fake.write_text("#!/bin/sh\necho 'ModuleNotFoundError: No module named ecospy' >&2\nexit 1\n")
    assert check_import(fake) == "Ecos not available: import ecospy failed: ModuleNotFoundError: No module named ecospy"
