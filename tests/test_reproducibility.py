"""Issue 19: the same numbers whatever the BLAS kernel, its thread count or the x86-64 CPU.

OpenBLAS picks its kernel by CPU; ``OPENBLAS_CORETYPE`` forces one (Prescott:
SSE only, no FMA; Nehalem: SSE4.2) and ``OPENBLAS_NUM_THREADS`` the thread
count, so one machine can run what another x86-64 machine would. The reduced
identification (:mod:`experiments.identification.repro`) runs here under the
default kernel and in subprocesses under Prescott with 1 thread and Nehalem
with 2: the same orders, AICs to 1e-9 relative and model parameters to 1e-8
(in fact the same bits). The main job's tables and results.json then follow
(on the pythonfmu FMUs, whose controllers call BLAS at every step; the
simultaneous experiment of the three controllers that do). The full
check (the whole identification, FMU build, main job and campaign under two
kernels) is ``make repro-check`` (docs/reproducibility.md).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from experiments.identification.repro import AIC_RTOL, PARAM_RTOL, blas_info, compare, reduced
from experiments.numbers import numbers_close

ROOT = Path(__file__).resolve().parent.parent
#: the other kernels and thread counts (any x86-64-v2 CPU, which numpy 2 requires, runs both)
OTHER = ({"OPENBLAS_CORETYPE": "Prescott", "OPENBLAS_NUM_THREADS": "1"},
         {"OPENBLAS_CORETYPE": "Nehalem", "OPENBLAS_NUM_THREADS": "2"})


def _env(extra: dict[str, str]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OPENBLAS_", "OMP_"))}
    env.update(extra)
    env["PYTHONPATH"] = str(ROOT)
    return env


def test_identification_is_the_same_under_other_blas_kernels_and_thread_counts(tmp_path):
    outs = [tmp_path / f"reduced_{i}.json" for i in range(len(OTHER))]
    procs = [subprocess.Popen([sys.executable, "-m", "experiments.identification.repro", "reduced", "--out", str(o)],
                              cwd=ROOT, env=_env(extra), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for o, extra in zip(outs, OTHER)]
    ref = reduced()  # this process: the default kernel and thread count, meanwhile
    for p in procs:
        out, _ = p.communicate(timeout=600)
        assert p.returncode == 0, out
    recs = [json.loads(o.read_text()) for o in outs]
    kernels = {(r["blas"]["corename"]["numpy"], r["blas"]["OPENBLAS_NUM_THREADS"]) for r in [ref] + recs}
    assert len(kernels) == 3, kernels  # three different (kernel, threads) really ran
    if ref["blas"]["corename"]["numpy"] is not None:
        assert {r["blas"]["corename"]["numpy"] for r in recs} == {"Katmai", "Nehalem"}  # OpenBLAS's names
    # the multi-minimum candidate: its seeded starts end at different costs, the same on every kernel
    multi = ref["rbfarx"]["candidates"][0]
    assert multi["orders"] == [3, 1, 2, 2] and len(set(multi["costs"])) == len(multi["costs"]) == 3
    chosen = ref["rbfarx"]["candidates"][1]
    assert chosen["status"] != [0], "the chosen candidate converges (a step or gradient test, not the cap)"
    for rec in recs:
        problems, worst = compare(ref, rec, AIC_RTOL, PARAM_RTOL)
        assert not problems, f"{rec['blas']}: " + "\n".join(problems)
        assert worst == {"aic": 0.0, "params": 0.0}, worst  # nothing went through BLAS: the same bits
        assert rec["data"] == ref["data"]  # the experiments too


def test_blas_info_names_the_kernel_of_this_process():
    info = blas_info()
    assert set(info) == {"corename", "OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS"}
    assert info["corename"]["numpy"] is None or isinstance(info["corename"]["numpy"], str)


def test_main_job_is_the_same_under_another_blas_kernel(fmu_dir, tmp_path):
    """The pythonfmu controllers call BLAS at every step (the RBF-ARX LQR solves a DARE per sample):
    under Prescott with 1 thread the tables are the same bytes and results.json the same numbers to 1e-9."""
    from experiments.main import main

    # the controllers that call BLAS at run time or whose designs come from LAPACK
    args = ["--fmus", str(fmu_dir), "--only", "simultaneous", "--seeds", "3", "--no-extra",
            "--controllers", "GainScheduledARX", "RBFARXLQR", "LQG2"]
    other = tmp_path / "prescott"
    p = subprocess.Popen([sys.executable, "-m", "experiments", "--out", str(other), *args], cwd=ROOT,
                         env=_env(OTHER[0]), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    here = tmp_path / "default"
    assert main(["--out", str(here), *args]) == 0
    out, _ = p.communicate(timeout=600)
    assert p.returncode == 0, out
    a, b = (json.loads((d / "results.json").read_text()) for d in (here, other))
    assert set(a["testbed"]) == {"GainScheduledARX", "RBFARXLQR", "LQG2"}
    assert not numbers_close(a, b, 1e-9)
    assert (here / "tables.md").read_bytes() == (other / "tables.md").read_bytes()


@pytest.mark.parametrize("x", [0.1, 2.0 / 3.0, -123456.789012345, 1e-300, 6.02214076e23, 1.0 + 2 ** -52])
def test_written_numbers_have_ten_significant_digits_and_round_trip(x):
    from experiments.numbers import round_sig, rounded

    r = round_sig(x)
    assert abs(r - x) <= 5e-10 * abs(x)
    assert len(repr(r).split("e")[0].replace("-", "").replace(".", "").strip("0")) <= 10
    assert float(repr(r)) == r == round_sig(r)  # idempotent: reading a written file back changes nothing
    assert json.loads(json.dumps(rounded({"a": [x, 1, True, None, "s"]}))) == {"a": [r, 1, True, None, "s"]}


def test_numbers_close_names_every_difference():
    a = {"x": [1.0, 2.0], "n": 3, "s": "a", "f": float("nan")}
    assert numbers_close(a, {"x": [1.0 + 1e-12, 2.0], "n": 3, "s": "a", "f": float("nan")}) == []
    diff = numbers_close(a, {"x": [1.1, 2.0, 3.0], "n": 4, "s": "a", "g": 1.0})
    assert diff == ["/f: only in the first", "/g: only in the second", "/n: 3 != 4", "/x: lengths 2 != 3"]
    assert numbers_close({"v": 1.0}, {"v": 1.0 + 2e-9}) == ["/v: 1.0 != 1.000000002"]


def test_less_decides_ties_on_the_written_numbers():
    from experiments.numbers import less

    a = 0.1 + 0.2          # 0.30000000000000004
    b = 0.3
    assert a > b and not less(b, a) and not less(a, b)  # the same number at 10 digits: a tie both ways
    assert less(0.3, 0.3000001)
