"""One batch of campaign flights, each a ``cosim`` run, with the FMUs loaded once per process.

A flight is one closed-loop run of a testbed experiment (the main job's
system ``setpoints, disturbance -> plant <-> controller``, see
:mod:`experiments.systems`) on one drawn plant (:mod:`experiments.campaign.plants`),
followed by the main job's metrics (:func:`experiments.analysis.analyse`).

The run is the master's: :class:`FlightRunner` keeps, per process, one
:class:`cosim.Pool` of FMU instances and one :class:`cosim.Simulation` per
system, and a flight is :meth:`cosim.Simulation.rerun` with the plant's
parameters.  The shared libraries are loaded and the instances made once
per process; every later flight starts from fmi2Reset / fmi3Reset
(:mod:`cosim.component`).  So a flight is what ``cosim.simulate`` of the
same system gives, bit for bit (tested), with every stepping scheme, type,
FMI version and interface of the master, and the master's handling of
failures and requested termination.

A flight never raises; its row says how it went:

- ``status = "ok"``, ``reason = ""``: it ran to its end;
- a component asked to end the simulation (FMI 2.0: fmi2Discard with
  fmi2Terminated; FMI 3.0: terminateSimulation): as in the main job a
  result, not a failure: ``status = "ok"``, the metrics of the rows up to
  that point, and ``reason`` the master's message
  (:attr:`cosim.Termination.message`: who asked, when, how);
- ``status = "failed"`` with its ``reason``: an FMU call failed (fmi2Error,
  say the plant refusing a diverging state; a discard without a request to
  end; a NaN output): the component, the call, the time and the FMU's last
  error message; or the flight touched a mechanical stop (plant output
  ``stop_contact``).  An instance on which a flight failed is freed and made
  anew for the next flight; after fmi2Fatal the FMU file is extracted again
  (FMI 2.0 allows no further call into that copy of the library).
"""
from __future__ import annotations

import copy
import math
import warnings
from dataclasses import dataclass

import numpy as np

from experiments.analysis import AXES, analyse
from experiments.campaign.plants import PARAM_NAMES, draw

#: the pulses scenario's window after a pulse [s] (8 s apart, 1 s long): a pulse not
#: recovered from counts with it, as in :mod:`experiments.claims`
RECOVERY_WINDOW = 7.0

METRICS = (
    [f"transient_{a}" for a in AXES] + [f"overshoot_{a}" for a in AXES] + [f"ss_std_{a}" for a in AXES]
    + [f"recovery_{a}" for a in AXES] + [f"peak_{a}" for a in AXES]
    + ["effort", "max_abs_u", "stop_contact"]
)
#: columns of flights.csv, in order
COLUMNS = ["flight", "controller", "seed", "status", "reason"] + list(PARAM_NAMES) + METRICS

#: Simulations kept per process (one per system flown; a campaign has one per controller)
_KEPT_SYSTEMS = 16


@dataclass(frozen=True)
class FlightJob:
    """What a worker needs to fly one controller's flights (picklable).

    ``system`` is the main job's :class:`cosim.System` of the experiment for
    this controller, with absolute FMU paths; ``pulses`` its pulse schedule.
    """

    controller: str
    system: object
    pulses: str
    seed: int
    spread: float


class FlightRunner:
    """The flights of one process: a :class:`cosim.Pool` of FMU instances and one
    re-runnable :class:`cosim.Simulation` per system flown.

    ``options`` go to every :class:`cosim.Simulation` (e.g. ``algorithm``,
    ``interface``); the default is the main job's (Gauss-Seidel, Co-Simulation).
    """

    def __init__(self, **options) -> None:
        import cosim

        self.pool = cosim.Pool()
        self.options = options
        self._sims: list[tuple[object, object]] = []  # (copy of the system, its Simulation)
        self.flights = 0

    @property
    def instantiations(self) -> int:
        """FMU instances made so far (the others were reused after fmi2Reset)."""
        return self.pool.instantiations

    def simulation(self, system):
        """The process's :class:`cosim.Simulation` of ``system`` (made at its first flight)."""
        for known, sim in self._sims:
            if known == system:
                return sim
        import cosim

        known = copy.deepcopy(system)  # a caller may change its system later: the key must not
        with warnings.catch_warnings():  # an input left at its start value is the experiment's design
            warnings.simplefilter("ignore", cosim.UnconnectedInputWarning)
            sim = cosim.Simulation(copy.deepcopy(system), pool=self.pool, **self.options)
        self._sims.append((known, sim))
        if len(self._sims) > _KEPT_SYSTEMS:
            self._sims.pop(0)
        return sim

    def run(self, system, overrides: dict | None = None):
        """Run ``system`` (a :class:`cosim.System`) with ``overrides``
        ({component: {parameter: value}}) over its own parameters; returns the
        :class:`cosim.Result`.  Raises what :meth:`cosim.Simulation.rerun` raises."""
        self.flights += 1
        return self.simulation(system).rerun(parameters=overrides)

    def close(self) -> None:
        """Free every instance kept."""
        self._sims.clear()
        self.pool.close()

    def __enter__(self) -> "FlightRunner":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def failure_reason(err) -> str:
    """The ``reason`` of a flight whose run raised ``err`` (a :class:`cosim.FmuCallError`):
    component, call, time, and the FMU's last error message (else its last message)."""
    if err.status is not None:
        text = f"{err.component}: {err.call} {err.reason} at t = {err.time:.9g} s"
    else:
        text = f"{err.component}: {err.call} failed at t = {err.time:.9g} s: {err.reason}"
    own = [m for m in err.log if not m.startswith("[master]")]
    last = next((m for m in reversed(own) if m.startswith(("[Error", "[Fatal", "[Discard"))),
                own[-1] if own else "")
    return text + (f": {last}" if last else "")


# ---------------------------------------------------------------- metrics of one flight


def _num(x) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else float(x)


def flight_metrics(data: np.ndarray, pulses: str) -> dict:
    """The row's metrics from :func:`experiments.analysis.analyse` (the main job's definitions)."""
    a = analyse(data, pulses)
    m: dict = {}
    for ax in AXES:
        tab = a["tables"][ax]
        m[f"transient_{ax}"] = _num(tab["transient_time"])
        m[f"overshoot_{ax}"] = _num(tab["overshoot"])
        m[f"ss_std_{ax}"] = _num(tab["ss_std"])
        if a["pulses"]:
            recs = [p[f"{ax}_recovery"] for p in a["pulses"]]
            m[f"recovery_{ax}"] = float(np.mean([RECOVERY_WINDOW if r is None else r for r in recs]))
            m[f"peak_{ax}"] = float(max(p[f"{ax}_peak"] for p in a["pulses"]))
        else:
            m[f"recovery_{ax}"] = m[f"peak_{ax}"] = None
    m["effort"] = _num(a["effort"]["rms"])
    m["max_abs_u"] = _num(a["effort"]["max_abs"])
    m["stop_contact"] = 1 if a["stop_contact"] else 0
    return m


def fly(runner: FlightRunner, job: FlightJob, flight: int) -> dict:
    """One flight of ``job``: its row of flights.csv (never raises for a flight's own failure)."""
    import cosim

    plant = draw(job.seed, flight, job.spread)
    row: dict = dict(flight=int(flight), controller=job.controller, seed=plant.seed, status="ok", reason="")
    row.update(plant.values)
    row.update({k: None for k in METRICS})
    try:
        res = runner.run(job.system, {"plant": plant.fmu_parameters()})
    except cosim.FmuCallError as e:
        row.update(status="failed", reason=" ".join(failure_reason(e).split()))
        return row
    except (cosim.AlgebraicLoopError, cosim.SystemValidationError) as e:
        row.update(status="failed", reason=" ".join(str(e).split()))
        return row
    except Exception as e:  # a ctypes or fmpy failure: the flight fails, the process goes on
        row.update(status="failed", reason=" ".join(f"{type(e).__name__}: {e}".split()))
        return row
    data = res.data
    if res.termination is not None:  # a result, as in the main job: the rows up to there
        row["reason"] = res.termination.message
    try:
        row.update(flight_metrics(data, job.pulses))
    except (ValueError, KeyError, IndexError) as e:
        row.update(status="failed", reason=f"metrics: {e}")
        return row
    contact = np.flatnonzero(data["plant.stop_contact"] > 0)
    if contact.size:
        row.update(status="failed", reason=f"hit a mechanical stop at t = {data['time'][contact[0]]:.9g} s")
    return row


#: the process's flights (one per worker process: workers are single-threaded)
_RUNNER: FlightRunner | None = None


def process_runner() -> FlightRunner:
    global _RUNNER
    if _RUNNER is None:
        _RUNNER = FlightRunner()
    return _RUNNER


def run_batch(job: FlightJob, flights: list[int]) -> list[dict]:
    """Fly ``flights`` of ``job`` with this process's runner; the task of one batch."""
    runner = process_runner()
    return [fly(runner, job, k) for k in flights]
