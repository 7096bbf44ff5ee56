"""cofmupy (PyPI ``cofmupy``, IRT Saint Exupery) in its own virtual environment.

cofmupy 1.0 pins fmpy 0.3.20 and pythonfmu 0.6.3 and pulls streamlit, flask,
kafka and scikit-learn: installed into the project's environment it
silently downgrades fmpy and breaks our master.  So it lives in
``build/cofmupy-venv`` (made on first use by :func:`ensure_venv`: about
1.5 min from PyPI here) and the adapter runs ``_cofmupy_runner.py`` there
as a subprocess with a cofmupy JSON configuration written from the case.

``cofmupy``: its default master (``cosim_method="jacobi"``; components in
the topological order of the connection graph, loops (strongly connected
groups) stepped Jacobi-style inside); ``cofmupy-iterate`` (algebraic-loop
cases): ``iterative=True`` (its loop iteration: at most 10 sweeps, tolerance 1e-3).
"""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np

from ..case import Case, Context, Run
from . import Master
from ._venv import PinnedVenv, run_runner

ROOT = Path(__file__).resolve().parents[2]
VENV = ROOT / "build" / "cofmupy-venv"
REQUIREMENT = "cofmupy==1.0.0"
RUNNER = Path(__file__).resolve().parent / "_cofmupy_runner.py"


def venv_python(venv: Path = VENV) -> Path:
    return PinnedVenv(venv, REQUIREMENT).python


def ensure_venv(venv: Path = VENV, log=print) -> Path:
    """The cofmupy venv's Python, creating the venv (``pip install cofmupy``) if missing or pinned
    to another version (:class:`._venv.PinnedVenv`).

    Raises
    ------
    RuntimeError
        If the venv cannot be made (no network to PyPI, ...), with pip's last lines.
    """
    return PinnedVenv(venv, REQUIREMENT, "first use; about 1.5 min").ensure(log)


def system_config(system, iterative: bool = False) -> dict:
    """cofmupy's JSON configuration of a :class:`cosim.System` (its parameters as initial values)."""
    fmus = [{"id": c.name, "name": c.name, "path": str(system.resolve(c)),
             "initialization": {k: v for k, v in c.parameters.items()}} for c in system.components]
    by_source: dict[tuple[str, str], list] = {}
    for k in system.connections:
        by_source.setdefault((k.start_element, k.start_connector), []).append(
            {"id": k.end_element, "variable": k.end_connector, "type": "fmu", "unit": ""})
    conns = [{"source": {"id": a, "variable": b, "type": "fmu", "unit": ""}, "target": t}
             for (a, b), t in by_source.items()]
    return {"root": "", "edge_sep": " -> ", "cosim_method": "jacobi", "iterative": iterative,
            "fmus": fmus, "connections": conns}


def run_config(config: dict, h: float, n_steps: int, outputs: list[str], workdir: Path) -> dict:
    """Run a cofmupy configuration in its venv: ``{"time": [...], "values": {name: [...]}, "error": ...}``."""
    py = venv_python()
    cfg, out, job = workdir / "cofmupy.json", workdir / "cofmupy_out.json", workdir / "cofmupy_job.json"
    cfg.write_text(json.dumps(config, indent=1))
    job.write_text(json.dumps({"config": str(cfg), "h": h, "n_steps": n_steps, "outputs": outputs,
                               "out": str(out)}))
    # run from workdir on a copy: from here, ``import cofmupy`` would find this adapter
    p = run_runner(py, RUNNER, job, workdir)
    if not out.is_file():
        tail = " | ".join(p.stderr.strip().splitlines()[-3:])
        how = f"signal {-p.returncode}" if p.returncode < 0 else f"exit code {p.returncode}"
        return {"time": [], "values": {}, "error": f"cofmupy crashed ({how}): {tail}", "us_per_step": None}
    return json.loads(out.read_text())


class Cofmupy(Master):
    features = frozenset()
    missing_reasons = {
        "model-exchange": "cofmupy imports Co-Simulation FMUs only (fmpy FMU2Slave)",
        "multi-rate": "cofmupy steps every FMU with the one step size given to do_step",
        "rollback": "cofmupy does not retry a discarded step",
        "loop-iteration": "cofmupy's default master does not iterate loops",
    }

    def __init__(self, name: str, iterative: bool, tags=None):
        self.name = name
        self.iterative = iterative
        self.tags = tags
        self.description = (f"cofmupy 1.0 Coordinator (own venv, subprocess), cosim_method='jacobi', "
                            f"iterative={iterative}")

    def prepare(self, log=print) -> str | None:
        """Make the venv; None when ready, else why cofmupy is unavailable."""
        try:
            ensure_venv(log=log)
            return None
        except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
            return f"cofmupy unavailable: {exc}"

    def config(self, case: Case, fmu_dir: Path, h: float) -> dict:
        from ..build import case_system

        return system_config(case_system(case, fmu_dir, h), self.iterative)

    def run(self, case: Case, h: float, ctx: Context) -> Run:
        py = venv_python()
        if not py.is_file():
            return Run(h, np.zeros(0), {}, unsupported="cofmupy unavailable: its venv was not made "
                                                        "(masterbench.masters.cofmupy.ensure_venv)")
        work = ctx.workdir / f"{self.name}_h{h:g}"
        work.mkdir(parents=True, exist_ok=True)
        n = int(round((case.stop_time - case.start_time) / h))
        d = run_config(self.config(case, ctx.fmu_dir, h), h, n, list(case.outputs), work)
        if not d["time"] and d["error"] and d["error"].startswith("cofmupy crashed"):
            return Run(h, np.zeros(0), {}, error=d["error"])
        t = np.asarray(d["time"], dtype=float)
        return Run(h, t, {k: np.asarray(v, dtype=float) for k, v in d["values"].items()}, error=d["error"],
                   us_per_step=d["us_per_step"], n_steps=len(t))


MASTERS = [Cofmupy("cofmupy", iterative=False),
           Cofmupy("cofmupy-iterate", iterative=True, tags=frozenset({"algebraic-loop"}))]
