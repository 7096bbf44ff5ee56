"""Ecos (PyPI ``ecospy``), a C++ co-simulation engine, in its own virtual environment.

What Ecos is: a fixed-step co-simulation engine in C++ (``libecosc.so``:
FMI 1.0, 2.0 and 3.0 Co-Simulation import, an SSP 1.0 importer) and
``ecospy``, a ctypes binding to its C API.  The wheel ships the compiled
library; on Linux it links Debian's ``libtbb12`` (``libtbb.so.12``, oneTBB,
for its parallel loops), which is not in the wheel: without it ``import
ecospy`` fails and the column reads "Ecos not available: ..." with that
reason (``.ci/run`` installs it).

How it is run here: like cofmupy, in ``build/ecos-venv`` (made on first
use by :func:`ensure_venv`: about 30 s from PyPI here; ecospy has no Python
dependencies), and the adapter runs ``_ecos_runner.py`` there as a
subprocess: ``EcosSimulation(step_size=h, ssp_path=<the case's SSP at h>)``
(Ecos's own SSP importer), ``init(t0, "parameters")`` (the named parameter
set our SSPs carry), then ``step(1)`` per macro step, reading the case's
outputs (``"comp::var"``) after each step.

Its algorithm (the only one, ``fixed_step_algorithm``), as the rows show
(tests/test_masterbench.py): every instance steps from the inputs set at
the previous communication point (Jacobi), then all connections transfer
and every instance's inputs are set and outputs read once more without a
step, so an output with direct feedthrough of a freshly stepped producer
is current at the same point (one hop: ``types`` shows lag 0, the second
gain of ``feedthrough-chain`` still lags one step).  ``osp:StepSizeHint``
becomes a decimation factor ``ceil(hint / h)``: the component steps every
that many base steps with a step of hint, and its new outputs are
connected at once, before the end of its long step.  A discarded
``doStep``, with or without the FMU's request to terminate, is not
reported to the caller: Ecos logs the FMU's message (at debug: this
adapter runs Ecos at that level and puts the FMUs' messages in the note)
and the run goes on to the stop time (measured on ``discard`` run anyway:
|x| reaches 1.2e3 m, no error; on ``terminate``: rows to 2 s).  No
rollback, no loop iteration, no call timeout, no Model Exchange.
"""
from __future__ import annotations

import json
import re
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np

from ..case import Case, Context, Run
from . import Master
from ._venv import PinnedVenv, clean_env, run_runner

ROOT = Path(__file__).resolve().parents[2]
VENV = ROOT / "build" / "ecos-venv"
REQUIREMENT = "ecospy==0.7.2"
RUNNER = Path(__file__).resolve().parent / "_ecos_runner.py"
SSD = "SystemStructure.ssd"
_NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
       "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
       "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


def venv_python(venv: Path = VENV) -> Path:
    return PinnedVenv(venv, REQUIREMENT).python


def ensure_venv(venv: Path = VENV, log=print) -> Path:
    """The Ecos venv's Python, creating the venv (``pip install ecospy``) if missing or pinned to
    another version (:class:`._venv.PinnedVenv`).

    Raises
    ------
    RuntimeError
        If the venv cannot be made (no network to PyPI, ...), with pip's last lines.
    """
    return PinnedVenv(venv, REQUIREMENT, "first use; about 30 s").ensure(log)


def check_import(py: Path) -> str | None:
    """None when ``import ecospy`` works in the venv, else why not (the missing ``libtbb12`` named)."""
    p = subprocess.run([str(py), "-I", "-c", "import ecospy; print(ecospy.EcosLib.version())"],
                       capture_output=True, text=True, env=clean_env(), timeout=120)
    if p.returncode == 0:
        return None
    tail = " ".join(p.stderr.strip().splitlines()[-1:])
    if "libtbb" in p.stderr:
        return (f"Ecos not available: ecospy's libecosc.so needs Debian's libtbb12 "
                f"(apt-get install libtbb12): {tail}")
    return f"Ecos not available: import ecospy failed: {tail}"


def ssd_signature(ssp: Path) -> tuple[dict[str, str], list[str]]:
    """``({"comp.connector": SSP type}, [parameter set names])`` of an ``.ssp`` (zip) or ``.ssd`` file."""
    if zipfile.is_zipfile(ssp):
        with zipfile.ZipFile(ssp) as z:
            root = ET.fromstring(z.read(SSD))
    else:
        root = ET.parse(ssp).getroot()
    types: dict[str, str] = {}
    for comp in root.iter(f"{{{_NS['ssd']}}}Component"):
        for con in comp.iter(f"{{{_NS['ssd']}}}Connector"):
            typ = next((t for t in _TYPES if con.find(f"ssc:{t}", _NS) is not None), "Real")
            types[f"{comp.get('name')}.{con.get('name')}"] = typ
    sets = list(dict.fromkeys(p.get("name") for p in root.iter(f"{{{_NS['ssv']}}}ParameterSet")))
    return types, sets


def run_job(ssp: Path, h: float, n_steps: int, start_time: float, outputs: list[tuple[str, str]],
            parameter_set: str | None, workdir: Path) -> dict:
    """Run an SSP on Ecos in its venv: ``{"time", "values", "error", "us_per_step", "version"}``."""
    py = venv_python()
    out, job = workdir / "ecos_out.json", workdir / "ecos_job.json"
    if out.exists():
        out.unlink()
    job.write_text(json.dumps({"ssp": str(Path(ssp).resolve()), "h": h, "n_steps": n_steps, "start_time": start_time,
                               "parameter_set": parameter_set, "outputs": [list(o) for o in outputs],
                               "out": str(out)}))
    # run from workdir on a copy: from here, ``import ecospy`` must not find this adapter's package
    p = run_runner(py, RUNNER, job, workdir)
    (workdir / "ecos_stderr.txt").write_text(p.stdout + p.stderr)
    if not out.is_file():
        tail = " | ".join((p.stdout + p.stderr).strip().splitlines()[-3:])
        how = f"signal {-p.returncode}" if p.returncode < 0 else f"exit code {p.returncode}"
        return {"time": [], "values": {}, "error": f"Ecos crashed ({how}): {tail}", "us_per_step": None,
                "log": ""}
    d = json.loads(out.read_text())
    d["log"] = (p.stdout + p.stderr).strip()
    return d


_STAMP = re.compile(r"^\[[0-9: .-]+\] \[ecos\] ")
_TMP = re.compile(r"/[^\s\[\]]*?/ecos_ssp_[0-9a-f-]+/resources/")  # Ecos's unzipped SSP


def _log_note(log: str) -> str:
    """Ecos's warnings and errors and the FMUs' own messages (Ecos logs them at debug), deduplicated, short."""
    lines = []
    for line in log.splitlines():
        line = _TMP.sub(lambda m: "/" if m.group().startswith("//") else "", _STAMP.sub("", " ".join(line.split())))
        if line.startswith(("[warning]", "[error]", "[critical]")) or re.search(r"\bfmi[23](Warning|Discard|Error|Fatal)", line):
            lines.append(line)
    lines = list(dict.fromkeys(lines))
    if not lines:
        return ""
    more = f" (+{len(lines) - 2} more)" if len(lines) > 2 else ""
    return "Ecos log: " + " / ".join(lines[:2])[:300] + more


class Ecos(Master):
    name = "ecos"
    description = ("Ecos 0.7.2 C++ engine via ecospy (own venv, subprocess): EcosSimulation from the case's SSP, "
                   "its fixed-step algorithm (Jacobi; osp:StepSizeHint as a decimation factor)")
    features = frozenset({"multi-rate"})
    missing_reasons = {
        "model-exchange": "Ecos imports Co-Simulation FMUs only (FMI 1.0/2.0/3.0 CS; no Model Exchange, no solver)",
        "rollback": "Ecos's fixed-step algorithm does not save FMU states or retry a discarded step",
        "loop-iteration": "Ecos's fixed-step algorithm does not iterate algebraic loops",
    }

    def prepare(self, log=print) -> str | None:
        """Make the venv and check ``import ecospy``; None when ready, else why Ecos is unavailable."""
        try:
            py = ensure_venv(log=log)
        except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
            return f"Ecos not available: its venv could not be made: {exc}"
        try:
            return check_import(py)
        except (OSError, subprocess.TimeoutExpired) as exc:
            return f"Ecos not available: {exc}"

    def run(self, case: Case, h: float, ctx: Context) -> Run:
        from ..build import write_case_ssp

        if not venv_python().is_file():
            return Run(h, np.zeros(0), {}, unsupported="Ecos not available: its venv was not made "
                                                        "(masterbench.masters.ecos.ensure_venv)")
        work = ctx.workdir / f"{self.name}_h{h:g}"
        work.mkdir(parents=True, exist_ok=True)
        ssp = ctx.ssp
        if h != case.steps[0]:  # osp:StepSizeHint is in seconds: the system file at this step
            ssp = write_case_ssp(case, work / f"{case.name}_h{h:g}.ssp", ctx.fmu_dir, h)
        types, sets = ssd_signature(ssp)
        outputs = []
        for name in case.outputs:
            typ = types.get(name)
            if typ not in ("Real", "Integer", "Boolean"):
                return Run(h, np.zeros(0), {}, error=f"output {name} is {'not a connector' if typ is None else typ}"
                                                      f" in {ssp.name}: the Ecos adapter reads Real, Integer, Boolean")
            outputs.append((name, typ))
        n = int(round((case.stop_time - case.start_time) / h))
        d = run_job(ssp, h, n, case.start_time, outputs, sets[0] if sets else None, work)
        note = _log_note(d.get("log", ""))
        if not d["time"] and d["error"] and d["error"].startswith("Ecos crashed"):
            return Run(h, np.zeros(0), {}, error=d["error"], note=note)
        t = np.asarray(d["time"], dtype=float)
        return Run(h, t, {k: np.asarray(v, dtype=float) for k, v in d["values"].items()}, error=d["error"],
                   us_per_step=d["us_per_step"], n_steps=len(t), note=note)


MASTERS = [Ecos()]
