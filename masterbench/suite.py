"""Run cases x masters and score them (the engine behind ``python -m masterbench``).

Every (case, master) runs in its own worker subprocess (:mod:`masterbench.worker`)
in its own session, killed with its whole process group after the case's
timeout.  Cell status: "not supported" when the master lacks a feature the
case needs or refuses the case (its reason in the note); "fail" for a wrong
answer, an error, a crash or a hang (the error in the note); "pass" when the
case's criterion holds.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .case import Case, Run, Score
from .masters import Master

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class CaseResult:
    case: Case
    scores: dict[str, Score] = field(default_factory=dict)
    wall: dict[str, float] = field(default_factory=dict)


def _run_worker(case: Case, master: Master, fmu_dir: Path, out_dir: Path, log=print) -> tuple[list[Run], float]:
    """Runs of ``master`` on ``case`` (a killed or crashed worker's last run carries the error)."""
    cell = out_dir / "runs" / case.name / master.name
    cell.mkdir(parents=True, exist_ok=True)
    out = cell / "runs.json"
    if out.exists():
        out.unlink()
    job = {"case": case.name, "master": master.name, "steps": list(case.steps),
           "ssp": str(fmu_dir / f"{case.name}.ssp"), "fmu_dir": str(fmu_dir), "workdir": str(cell / "work"),
           "out": str(out)}
    job_file = cell / "job.json"
    job_file.write_text(json.dumps(job, indent=1))
    env = dict(os.environ)
    extra = dict(master.env(case))
    paths = [str(ROOT)] + [p for p in (extra.pop("PYTHONPATH", None), env.get("PYTHONPATH")) if p]
    env.update(extra)
    env["PYTHONPATH"] = os.pathsep.join(paths)
    t0 = time.perf_counter()
    with open(cell / "stdout.txt", "w") as so, open(cell / "stderr.txt", "w") as se:
        p = subprocess.Popen([sys.executable, "-m", "masterbench.worker", str(job_file)], stdout=so, stderr=se,
                             env=env, cwd=str(cell), start_new_session=True)
        killed = False
        try:
            p.wait(timeout=case.timeout)
        except subprocess.TimeoutExpired:
            killed = True
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    wall = time.perf_counter() - t0
    runs = [Run.from_json(d) for d in json.loads(out.read_text())["runs"]] if out.exists() else []
    done = {r.h for r in runs}
    todo = [h for h in case.steps if h not in done]
    if killed and todo:
        runs.append(Run(todo[0], np.zeros(0), {}, error=f"killed after {case.timeout:g} s: the master did not finish "
                                                         f"(h = {todo[0]:g})"))
    elif todo and not any(r.unsupported for r in runs):
        tail = (cell / "stderr.txt").read_text().strip().splitlines()[-3:]
        how = f"signal {-p.returncode}" if p.returncode < 0 else f"exit code {p.returncode}"
        runs.append(Run(todo[0], np.zeros(0), {}, error=f"the master crashed ({how}) at h = {todo[0]:g}: "
                                                         f"{' | '.join(tail)}"))
    return runs, wall


def score_cell(case: Case, master: Master, runs: list[Run]) -> Score:
    for r in runs:
        if r.unsupported is not None:
            return Score("not supported", note=r.unsupported)
    try:
        score = case.score(case, runs)
    except Exception as exc:  # a bug in a case's scoring must not cost the others
        score = Score("fail", note=f"scoring error: {type(exc).__name__}: {exc}")
    if runs:  # at the finest step of a sweep: the most macro steps, the steadiest figure
        score.us_per_step = runs[-1].us_per_step
    notes = [r.note for r in runs if r.note]
    if notes:
        score.note += f" ({'; '.join(dict.fromkeys(notes))})"
    return score


def run_suite(cases: list[Case], masters: list[Master], out_dir: Path, fmu_dir: Path, log=print) -> list[CaseResult]:
    out_dir, fmu_dir = Path(out_dir).resolve(), Path(fmu_dir).resolve()  # workers run in their own folders
    out_dir.mkdir(parents=True, exist_ok=True)
    results = []
    by_name = {m.name: m for m in masters}
    unavailable: dict[str, str] = {}
    for m in masters:  # outside the case timeouts (cofmupy: a venv from PyPI)
        why = m.prepare(log=log)
        if why is not None:
            unavailable[m.name] = why
    for case in cases:
        res = CaseResult(case)
        cached: dict[str, tuple[list[Run], float]] = {}
        if case.reference_master:
            from .masters import load

            ref_master = by_name.get(case.reference_master) or load(case.reference_master)
            runs, wall = _run_worker(case, ref_master, fmu_dir, out_dir, log)
            cached[ref_master.name] = (runs, wall)
            case.dynamic_reference = runs[0] if runs else None
        for m in masters:
            if not m.applies(case):
                continue
            reason = unavailable.get(m.name) or m.unsupported(case)
            if reason is not None:
                res.scores[m.name] = Score("not supported", note=reason)
                log(f"{case.name:24s} {m.name:28s} not supported: {reason}")
                continue
            runs, wall = cached.get(m.name) or _run_worker(case, m, fmu_dir, out_dir, log)
            score = score_cell(case, m, runs)
            res.scores[m.name] = score
            res.wall[m.name] = wall
            err = "" if score.max_error is None else f" err {score.max_error:.3g}"
            log(f"{case.name:24s} {m.name:28s} {score.status}{err} ({wall:.1f} s) {score.note[:150]}")
        results.append(res)
    return results
