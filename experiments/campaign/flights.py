"""One batch of campaign flights, with the FMUs loaded once per process.

A flight is one closed-loop run of a testbed experiment (the main job's
system ``setpoints, disturbance -> plant <-> controller``, see
:mod:`experiments.systems`) on one drawn plant (:mod:`experiments.campaign.plants`),
followed by the main job's metrics (:func:`experiments.analysis.analyse`).

:class:`Rig` keeps, per process, one fmpy instance per (component, FMU file):
the shared library is loaded and the instance created once, and every later
flight starts with ``fmi2Reset`` and sets its parameters again. ``cosim``'s
:class:`cosim.Simulation` creates its instances per run and has no reset, so
this module steps the four FMUs itself, with exactly the master's
Gauss-Seidel semantics (stepping order from :func:`cosim.stepping_order`,
initial values propagated before and after initialization mode, inputs set
from the outputs of the components stepped before); a test checks that a
flight equals ``cosim.simulate`` of the same system value for value.

A flight never raises: one that makes an FMU return fmi2Error (the plant
refuses a diverging state), gives a NaN, or touches a mechanical stop (plant
output ``stop_contact``) is a row with ``status = "failed"`` and its
``reason``. An instance that failed is freed and created anew for the next
flight; after fmi2Fatal the FMU file is extracted again (FMI 2.0 allows no
further call into that copy of the library).
"""
from __future__ import annotations

import math
import shutil
import tempfile
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.pythonfmu_host import after_instantiate
from experiments.analysis import AXES, analyse
from experiments.campaign.plants import PARAM_NAMES, draw

#: FMI 2.0 status names by value
_STATUS = ["fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"]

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


class FlightError(Exception):
    """A flight cannot go on; ``reason`` is the text of its row."""


@dataclass(eq=False)
class _Unit:
    """One FMU instance kept across flights."""

    name: str
    path: Path
    info: object
    fmu: object = None
    callbacks: object = None
    log_key: int = 0
    log: deque = field(default_factory=lambda: deque(maxlen=50))
    state: str = "new"  # new, instantiated, used, dead
    c: object = None
    fn: dict = field(default_factory=dict)


class Rig:
    """The FMU instances of one process, reused flight after flight."""

    def __init__(self) -> None:
        self._units: dict[tuple[str, str], _Unit] = {}
        self._dirs: dict[str, Path] = {}  # FMU file -> extraction dir in use
        self._tmp: Path | None = None
        self._paths: dict[tuple[str, str], Path] = {}  # (base dir, source) -> resolved FMU file
        self.flights = 0
        self.instantiations = 0

    # ------------------------------------------------------------ instances

    def _extract(self, path: Path, fresh: bool = False) -> Path:
        from cosim.fmuinfo import extracted_dir

        key = str(path)
        if not fresh and key in self._dirs:
            return self._dirs[key]
        if not fresh:
            d = extracted_dir(path)
        else:  # a second copy of the library: the first is unusable after fmi2Fatal
            from fmpy import extract

            if self._tmp is None:
                self._tmp = Path(tempfile.mkdtemp(prefix="campaign_fmus_"))
            d = Path(tempfile.mkdtemp(prefix=path.stem + "_", dir=self._tmp))
            extract(str(path), unzipdir=str(d))
        self._dirs[key] = d
        return d

    def _unit(self, name: str, path: Path) -> _Unit:
        from cosim.fmuinfo import fmu_info

        key = (name, str(path))
        u = self._units.get(key)
        if u is None or u.state == "dead":
            u = _Unit(name, path, fmu_info(path))
            self._units[key] = u
        if u.state == "new":
            self._instantiate(u)
        elif u.state == "used":
            st = u.fn["fmi2Reset"](u.c)
            if st > 1:  # cannot reset: start over with a new instance
                self._free(u)
                self._instantiate(u)
            else:
                u.state = "instantiated"
                u.log.clear()
        return u

    def _instantiate(self, u: _Unit) -> None:
        from fmpy.fmi2 import FMU2Slave

        from cosim.fmilog import make_callbacks

        md = u.info.model_description
        d = self._extract(u.path)
        log = u.log

        def sink(status: int, instance: str, category: str, text: str) -> None:
            log.append(f"[{_STATUS[status] if 0 <= status < 6 else status}] {text}".rstrip())

        try:
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(d), modelIdentifier=md.coSimulation.modelIdentifier,
                            instanceName=u.name)
            cb, u.log_key = make_callbacks(sink)
            fmu.instantiate(callbacks=cb, loggingOn=True)
        except Exception as exc:  # fmpy raises plain Exception when loading or instantiating fails
            u.state = "dead"
            raise FlightError(f"{u.name}: cannot instantiate {u.path.name}: {exc}") from None
        after_instantiate(fmu)  # pythonfmu: sys.path duplicates, a clean process exit
        u.fmu, u.callbacks, u.c = fmu, cb, fmu.component
        u.fn = fmu._functions
        u.state = "instantiated"
        self.instantiations += 1

    def _free(self, u: _Unit) -> None:
        from cosim.fmilog import release

        if u.fmu is not None:
            try:
                u.fn["fmi2FreeInstance"](u.c)
            except Exception:  # shutting down: never hide the flight's own error
                pass
            release(u.log_key)
        u.fmu = None
        u.state = "new"

    def _failed(self, u: _Unit, status: int) -> None:
        """After a failed call: fmi2Error/Discard -> free (new instance next time);
        fmi2Fatal -> no further call into that library copy."""
        if status >= 4:
            from cosim.fmilog import release

            for v in self._units.values():
                if v.path == u.path and v.fmu is not None:
                    release(v.log_key)
                    v.fmu, v.state = None, "dead"
            self._extract(u.path, fresh=True)
        else:
            self._free(u)

    def close(self) -> None:
        for u in self._units.values():
            if u.fmu is not None and u.state != "dead":
                if u.state == "used":
                    try:
                        u.fn["fmi2Terminate"](u.c)
                    except Exception:
                        pass
                self._free(u)
        self._units.clear()
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def _resolve(self, system, comp) -> Path:
        key = (str(system.base_dir), str(comp.source))
        p = self._paths.get(key)
        if p is None:
            p = self._paths[key] = system.resolve(comp)
        return p

    # ------------------------------------------------------------ one run

    def run(self, system, overrides: dict | None = None) -> np.ndarray:
        """Run ``system`` (a :class:`cosim.System`) with ``overrides``
        ({component: {parameter: value}}); returns the recorded outputs as
        a structured array (``time`` and ``component.output``), like
        ``cosim.simulate(system).data``. Raises :class:`FlightError`."""
        overrides = overrides or {}
        self.flights += 1
        comps = list(system.components)
        units = [self._unit(c.name, self._resolve(system, c)) for c in comps]
        flight = _Flight(self, system, units)
        t0 = float(system.start_time)
        h = float(system.step_size)
        n = max(0, int(math.ceil((float(system.stop_time) - t0) / h - 1e-9)))
        rows = np.empty((n + 1, len(flight.names)))
        try:
            for c, u in zip(comps, units):
                params = dict(c.parameters)
                params.update(overrides.get(c.name, {}))
                self._set_parameters(u, params, flight.fail)
            flight.initialize(t0)
            flight.buf[0] = t0
            rows[0] = flight.buf
            flight.step_all(rows, t0, h, n)
        except FlightError:
            raise
        except Exception as exc:  # a ctypes or fmpy failure: the flight fails, the process goes on
            for u in units:
                self._failed(u, 3)
            raise FlightError(f"{type(exc).__name__}: {exc}") from None
        dtype = np.dtype([(nm, np.float64) for nm in flight.names])
        return np.ascontiguousarray(rows).view(dtype).reshape(n + 1)

    def _set_parameters(self, u: _Unit, params: dict, fail) -> None:
        from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2String, fmi2ValueReference

        for name, value in params.items():
            var = u.info.variables.get(name)
            if var is None:
                raise FlightError(f"{u.name}: {u.path.name} has no parameter {name!r}")
            vr = (fmi2ValueReference * 1)(var.value_reference)
            if var.type == "Real":
                call, st = "fmi2SetReal", u.fn["fmi2SetReal"](u.c, vr, 1, (fmi2Real * 1)(float(value)))
            elif var.type in ("Integer", "Enumeration"):
                call, st = "fmi2SetInteger", u.fn["fmi2SetInteger"](u.c, vr, 1, (fmi2Integer * 1)(int(value)))
            elif var.type == "Boolean":
                call, st = "fmi2SetBoolean", u.fn["fmi2SetBoolean"](u.c, vr, 1, (fmi2Boolean * 1)(bool(value)))
            else:
                call, st = "fmi2SetString", u.fn["fmi2SetString"](
                    u.c, vr, 1, (fmi2String * 1)(str(value).encode("utf-8")))
            if st > 1:
                fail(u, f"{call} ({name} = {value!r})", st, 0.0)


class _Flight:
    """The wiring of one :meth:`Rig.run`: one buffer of every output (``buf``, in
    ``names`` order), per unit its value references and C functions (``hot``), and the
    calls of the master's Gauss-Seidel semantics on them."""

    def __init__(self, rig: Rig, system, units: list[_Unit]) -> None:
        from cosim import stepping_order

        self.rig = rig
        self.units = units
        self.by_name = {u.name: u for u in units}
        infos = {u.name: u.info for u in units}
        self.order = stepping_order([u.name for u in units], infos, system.connections, label=system.label,
                                    refuse_loops=True)
        slot = self._wire_outputs()
        self.buf = np.zeros(len(self.names))
        self._wire_inputs(system.connections, slot)

    def _wire_outputs(self) -> dict[tuple[str, str], int]:
        """``names``, and per unit ``out[name] = (count, value references, slice of buf)``;
        returns the buffer slot of every ``(component, output)``."""
        from fmpy.fmi2 import fmi2ValueReference

        self.names, slot = ["time"], {}
        self.out = {}
        for u in self.units:
            outs = [o for o in u.info.outputs]
            for o in outs:
                if u.info.variables[o].type != "Real":
                    raise FlightError(f"{u.name}: output {o} is not Real (campaigns handle Real signals only)")
                slot[(u.name, o)] = len(self.names)
                self.names.append(f"{u.name}.{o}")
            vrs = [u.info.variables[o].value_reference for o in outs]
            self.out[u.name] = (len(vrs), (fmi2ValueReference * len(vrs))(*vrs),
                                slice(slot[(u.name, outs[0])], slot[(u.name, outs[0])] + len(outs))
                                if outs else slice(0, 0))
        return slot

    def _wire_inputs(self, connections, slot: dict[tuple[str, str], int]) -> None:
        """``hot[name]``: the unit, its C functions, its inputs' buffer slots and ctypes
        arrays, and its outputs' ctypes view into ``buf``."""
        from fmpy.fmi2 import fmi2Real, fmi2ValueReference

        ins: dict[str, list] = {u.name: [] for u in self.units}
        for cn in connections:
            var = self.by_name[cn.end_element].info.variables[cn.end_connector]
            if var.type != "Real":
                raise FlightError(f"{cn.end_element}: input {cn.end_connector} is not Real")
            ins[cn.end_element].append((var.value_reference, slot[(cn.start_element, cn.start_connector)]))
        self.hot = {}
        for u in self.units:
            n_out, out_vr, sl = self.out[u.name]
            out_vals = (fmi2Real * n_out).from_buffer(self.buf, sl.start * 8) if n_out else None
            pairs = ins[u.name]
            in_vr = (fmi2ValueReference * len(pairs))(*[p[0] for p in pairs])
            in_vals = (fmi2Real * len(pairs))()
            in_view = np.ctypeslib.as_array(in_vals) if pairs else None
            in_idx = np.array([p[1] for p in pairs], dtype=np.intp)
            self.hot[u.name] = (u, u.c, u.fn["fmi2DoStep"], len(pairs), in_idx, in_view, u.fn["fmi2SetReal"],
                                in_vr, in_vals, n_out, u.fn["fmi2GetReal"], out_vr, out_vals)

    def fail(self, u: _Unit, call: str, st: int, t: float) -> None:
        last = next((m for m in reversed(u.log) if m.startswith(("[fmi2Error", "[fmi2Fatal", "[fmi2Discard"))),
                    u.log[-1] if u.log else "")
        self.rig._failed(u, st)
        raise FlightError(f"{u.name}: {call} returned {_STATUS[st] if 0 <= st < 6 else st} at t = {t:.9g} s"
                          + (f": {last}" if last else ""))

    def _read(self, u: _Unit, t: float) -> None:
        (_, c, _, _, _, _, _, _, _, n_out, get_real, out_vr, out_vals) = self.hot[u.name]
        if n_out:
            st = get_real(c, out_vr, n_out, out_vals)
            if st > 1:
                self.fail(u, "fmi2GetReal", st, t)

    def _write(self, u: _Unit, t: float) -> None:
        (_, c, _, n_in, idx, view, set_real, in_vr, in_vals, *_r) = self.hot[u.name]
        if n_in:
            np.take(self.buf, idx, out=view)
            st = set_real(c, in_vr, n_in, in_vals)
            if st > 1:
                self.fail(u, "fmi2SetReal", st, t)

    def _propagate(self, t: float) -> None:
        """Outputs to inputs until the buffer stops changing (at most 100 rounds)."""
        prev = None
        for _ in range(100):
            for u in self.units:
                self._read(u, t)
            if prev is not None and np.array_equal(prev, self.buf, equal_nan=True):
                return
            prev = self.buf.copy()
            for u in self.units:
                self._write(u, t)

    def _check_nan(self, t: float, after: str) -> None:
        buf, names = self.buf, self.names
        if np.isnan(buf).any():
            for name in self.order:
                u = self.by_name[name]
                sl = self.out[name][2]
                bad = [names[sl.start + i].split(".", 1)[1] for i in np.flatnonzero(np.isnan(buf[sl]))]
                if bad:
                    self.rig._failed(u, 3)
                    raise FlightError(f"{name}: output {', '.join(bad)} NaN after {after} at t = {t:.9g} s")

    def initialize(self, t0: float) -> None:
        """Setup, initialization mode with the initial values propagated before and after."""
        for u in self.units:
            for call, f in (("fmi2SetupExperiment", lambda u: u.fn["fmi2SetupExperiment"](u.c, 0, 0.0, t0, 0, 0.0)),
                            ("fmi2EnterInitializationMode", lambda u: u.fn["fmi2EnterInitializationMode"](u.c))):
                st = f(u)
                if st > 1:
                    self.fail(u, call, st, t0)
            u.state = "used"
        self._propagate(t0)
        for u in self.units:
            st = u.fn["fmi2ExitInitializationMode"](u.c)
            if st > 1:
                self.fail(u, "fmi2ExitInitializationMode", st, t0)
        self._propagate(t0)
        self._check_nan(t0, "fmi2ExitInitializationMode")

    def step_all(self, rows: np.ndarray, t0: float, h: float, n: int) -> None:
        """``n`` Gauss-Seidel steps in stepping order; ``rows[k + 1]`` the buffer after step k.

        The hot loop of a campaign: every name it needs is a local."""
        buf, fail = self.buf, self.fail
        seq = [self.hot[name] for name in self.order]
        take = buf.take
        nan_sum = np.add.reduce
        for k in range(n):
            t = t0 + k * h
            for (u, c, do_step, n_in, idx, view, set_real, in_vr, in_vals,
                 n_out, get_real, out_vr, out_vals) in seq:
                if n_in:
                    take(idx, out=view)
                    st = set_real(c, in_vr, n_in, in_vals)
                    if st > 1:
                        fail(u, "fmi2SetReal", st, t)
                st = do_step(c, t, h, 1)
                if st > 1:
                    fail(u, "fmi2DoStep", st, t)
                if n_out:
                    st = get_real(c, out_vr, n_out, out_vals)
                    if st > 1:
                        fail(u, "fmi2GetReal", st, t)
            s = nan_sum(buf)
            if s != s:
                self._check_nan(t, "fmi2DoStep")
            buf[0] = t0 + (k + 1) * h
            rows[k + 1] = buf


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


def fly(rig: Rig, job: FlightJob, flight: int) -> dict:
    """One flight of ``job``: its row of flights.csv (never raises for a flight's own failure)."""
    plant = draw(job.seed, flight, job.spread)
    row: dict = dict(flight=int(flight), controller=job.controller, seed=plant.seed, status="ok", reason="")
    row.update(plant.values)
    row.update({k: None for k in METRICS})
    try:
        data = rig.run(job.system, {"plant": plant.fmu_parameters()})
    except FlightError as e:
        row.update(status="failed", reason=str(e).replace("\n", " ").strip())
        return row
    try:
        row.update(flight_metrics(data, job.pulses))
    except (ValueError, KeyError, IndexError) as e:
        row.update(status="failed", reason=f"metrics: {e}")
        return row
    contact = np.flatnonzero(data["plant.stop_contact"] > 0)
    if contact.size:
        row.update(status="failed", reason=f"hit a mechanical stop at t = {data['time'][contact[0]]:.9g} s")
    return row


#: the process's rig (one per worker process: workers are single-threaded)
_RIG: Rig | None = None


def process_rig() -> Rig:
    global _RIG
    if _RIG is None:
        _RIG = Rig()
    return _RIG


def run_batch(job: FlightJob, flights: list[int]) -> list[dict]:
    """Fly ``flights`` of ``job`` on this process's rig; the task of one batch."""
    rig = process_rig()
    return [fly(rig, job, k) for k in flights]
