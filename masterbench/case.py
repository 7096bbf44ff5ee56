"""What a benchmark case is: native models, a system, a reference and a pass criterion.

A case lives in its own folder ``masterbench/cases/<name>/`` (``-`` in the case
name is ``_`` in the folder): the C model(s) it introduces, its
``__init__.py`` declaring ``CASE`` (a :class:`Case`), the SSP system file
``<name>.ssd`` (the ``SystemStructure.ssd`` of the ``.ssp`` that
``build_fmus.py`` writes to ``fmus/masterbench/<name>.ssp``), the reference
(a closed form, not a master) and the criterion, stated in words and coded.

Masters run the case at every step of ``Case.steps`` (h, h/2, h/4 where the
case has a step sweep) and return one :class:`Run` each; ``Case.score``
turns the runs into a :class:`Score`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from fmu_support.native_build import NativeVar

__all__ = ["Context", "Var", "Model", "Part", "Case", "Run", "Score", "observed_order", "max_abs_error"]

# Features a case may need from a master (masters declare which they have).
FEATURES = {
    "multi-rate": "components stepped at different communication steps",
    "loop-iteration": "algebraic loops iterated to their fixed point at every communication point",
    "rollback": "a discarded step retried shorter from saved FMU states",
    "model-exchange": "Model Exchange FMUs integrated by the master between communication points (events)",
}


#: One FMU variable of a suite model: the native build's own declaration type.
Var = NativeVar


@dataclass(frozen=True)
class Model:
    """A native (C) FMU of the suite: ``<identifier>.c`` and ``.h`` in ``folder``.

    ``model_exchange``: the FMU offers Model Exchange besides Co-Simulation
    (built with ``build_native_fmu(..., model_exchange=True)``; the model
    provides the ME hooks of ``native/include/qfmu.h``).
    """

    identifier: str
    folder: Path
    variables: tuple[Var, ...]
    description: str
    step_size: float | None = None
    model_exchange: bool = False

    @property
    def c_source(self) -> Path:
        return self.folder / f"{self.identifier}.c"


@dataclass(frozen=True)
class Part:
    """A component of a case's system: an instance of a suite model (or an FMU file).

    ``interface``: "cs" (Co-Simulation, default) or "me" (the master runs
    the part through Model Exchange; the system file says so with the
    ``cosim:Interface`` annotation, and the case needs the master feature
    "model-exchange").
    """

    name: str
    model: Model | None  # None: ``fmu`` names a project FMU
    parameters: dict = field(default_factory=dict)
    step_multiple: int = 1
    fmu: str | None = None  # project FMU (e.g. "QuadrotorTestbed"), for cases over the project's own FMUs
    interface: str = "cs"

    @property
    def fmu_name(self) -> str:
        return self.model.identifier if self.model is not None else str(self.fmu)


@dataclass
class Run:
    """What a master produced at one communication step ``h``.

    ``time`` and ``values`` hold every row the master recorded (a master
    without a row at the start time simply has none); ``error`` is the
    master's error text, None when the run completed; ``us_per_step`` the
    wall-clock microseconds per macro step of the stepping loop.
    ``events``: the events a master reports for its Model Exchange
    components, ``{"component": ..., "time": ..., "kind": "state" | ...}``
    each (empty when it reports none).
    """

    h: float
    time: np.ndarray
    values: dict[str, np.ndarray]
    error: str | None = None
    us_per_step: float | None = None
    n_steps: int = 0
    note: str = ""
    unsupported: str | None = None  # the master refused the case (its reason)
    events: list = field(default_factory=list)

    def column(self, name: str) -> np.ndarray:
        return np.asarray(self.values[name], dtype=float)

    @classmethod
    def from_json(cls, d: dict) -> "Run":
        return cls(h=float(d["h"]), time=np.asarray(d.get("time", []), dtype=float),
                   values={k: np.asarray(v, dtype=float) for k, v in d.get("values", {}).items()},
                   error=d.get("error"), us_per_step=d.get("us_per_step"), n_steps=int(d.get("n_steps", 0)),
                   note=d.get("note", ""), unsupported=d.get("unsupported"), events=list(d.get("events", [])))

    def to_json(self) -> dict:
        return {"h": self.h, "time": [float(x) for x in self.time],
                "values": {k: [float(x) for x in v] for k, v in self.values.items()},
                "error": self.error, "us_per_step": self.us_per_step, "n_steps": self.n_steps, "note": self.note,
                "unsupported": self.unsupported, "events": list(self.events)}


@dataclass(frozen=True)
class Context:
    """Where a master finds a case: its SSP (step ``case.steps[0]``), the suite's
    FMU folder (for an SSP at another step: ``masterbench.build.write_case_ssp``)
    and a scratch folder of its own."""

    ssp: Path
    fmu_dir: Path
    workdir: Path


@dataclass
class Score:
    """One cell of the matrix (the issue's summary.json schema)."""

    status: str  # "pass" | "fail" | "not supported"
    max_error: float | None = None
    order: float | None = None
    us_per_step: float | None = None
    note: str = ""

    def to_json(self) -> dict:
        def num(x):
            return None if x is None or not math.isfinite(x) else float(x)

        return {"status": self.status, "max_error": num(self.max_error), "order": num(self.order),
                "us_per_step": num(self.us_per_step), "note": self.note}


@dataclass
class Case:
    """A benchmark case.

    Parameters
    ----------
    name : str
        Case name (``two-mass``); its folder is ``cases/<name with _>``.
    title, description : str
        One line, and what the case tests and why the reference is exact.
    criterion : str
        The pass criterion, in words (the code is ``score``).
    parts, connections : sequence
        The system: components and ``("a.y", "b.u")`` connections.
    stop_time, steps : float, tuple of float
        The experiment; ``steps[0]`` is the system file's step, the others
        the sweep (h, h/2, h/4), or one step when the case has no sweep.
    needs : frozenset of str
        Master features the case needs (:data:`FEATURES`); a master without
        one gets "not supported" with the reason.
    tags : frozenset of str
        What the case is about ("algebraic-loop", "discard", "blocking"):
        a master's variant (e.g. cosim-jacobi-iterate) runs only on cases
        with its tag.
    score : callable
        ``score(case, runs) -> Score`` (``us_per_step`` is filled in by the suite).
    timeout : float
        Wall-clock seconds a master may take for all steps of the case.
    """

    name: str
    title: str
    description: str
    criterion: str
    parts: Sequence[Part]
    connections: Sequence[tuple[str, str]]
    stop_time: float
    steps: tuple[float, ...]
    score: Callable[["Case", list[Run]], Score]
    outputs: tuple[str, ...] = ()
    needs: frozenset[str] = frozenset()
    tags: frozenset[str] = frozenset()  # selects our master's variants (e.g. "algebraic-loop")
    timeout: float = 120.0
    start_time: float = 0.0
    reference_note: str = ""
    #: a master whose run on this case is its reference (only
    #: quadrotor-physical-lqr: our Gauss-Seidel trajectory), else None
    reference_master: str | None = None
    #: that run, set by the suite before scoring
    dynamic_reference: Run | None = None

    @property
    def folder(self) -> Path:
        return Path(__file__).resolve().parent / "cases" / self.name.replace("-", "_")

    @property
    def needs_all(self) -> frozenset[str]:
        """``needs`` plus "model-exchange" when a part runs as Model Exchange."""
        me = any(p.interface == "me" for p in self.parts)
        return frozenset(self.needs) | ({"model-exchange"} if me else frozenset())

    @property
    def models(self) -> list[Model]:
        seen: dict[str, Model] = {}
        for p in self.parts:
            if p.model is not None:
                seen.setdefault(p.model.identifier, p.model)
        return list(seen.values())


# ----------------------------------------------------------------------------- scoring helpers


def max_abs_error(run: Run, reference: Callable[[np.ndarray], dict[str, np.ndarray]],
                  names: Sequence[str]) -> float:
    """max over rows and ``names`` of |run - reference(run.time)|."""
    if len(run.time) == 0:
        return math.inf
    ref = reference(run.time)
    err = 0.0
    for n in names:
        d = np.abs(run.column(n) - ref[n])
        if np.any(~np.isfinite(d)):
            return math.inf
        err = max(err, float(np.max(d)))
    return err


def observed_order(errors: Sequence[float], steps: Sequence[float]) -> list[float]:
    """log(e_i / e_{i+1}) / log(h_i / h_{i+1}) for consecutive steps of a sweep."""
    out = []
    for (e1, h1), (e2, h2) in zip(zip(errors, steps), zip(errors[1:], steps[1:])):
        if e1 > 0 and e2 > 0 and math.isfinite(e1) and math.isfinite(e2):
            out.append(math.log(e1 / e2) / math.log(h1 / h2))
        else:
            out.append(math.nan)
    return out


def failed_run(runs: Sequence[Run]) -> Run | None:
    """The first run that ended with an error, if any."""
    for r in runs:
        if r.error is not None:
            return r
    return None


def incomplete(case: Case, run: Run) -> str | None:
    """Why ``run`` did not reach the stop time on the grid t0 + k h, or None."""
    if len(run.time) == 0:
        return "no rows"
    n = int(round((case.stop_time - case.start_time) / run.h))
    if abs(run.time[-1] - case.stop_time) > 1e-9 * max(1.0, abs(case.stop_time)):
        return f"last row at t = {run.time[-1]:.9g}, not the stop time {case.stop_time:g}"
    grid = case.start_time + np.arange(n + 1) * run.h
    t = run.time
    if len(t) not in (n, n + 1) or np.max(np.abs(t - grid[-len(t):])) > 1e-9:
        return f"rows not on the grid t0 + k h ({len(t)} rows for {n} steps)"
    return None
