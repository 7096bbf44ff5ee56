"""``python -m experiments campaign ...`` and ``python -m experiments campaign-replay DIR FLIGHT``.

::

    python -m experiments campaign --controllers PhysicalLQR,RBFARXLQR --scenario simultaneous \\
        --flights 500 --spread 0.2 --seed 1 --out campaign [--fmus DIR] \\
        [--workers W | --scheduler tcp://HOST:PORT] [--controller KEY=PATH.fmu ...]

Scenarios are the main job's experiments (:data:`experiments.catalog.KINDS`):
``one_by_one``, ``simultaneous``, ``anti_disturbance`` (alias ``pulses``),
``sweep`` (alias ``region_sweep``). Controllers: the keys of
:data:`experiments.catalog.CONTROLLERS` whose FMU is in ``--fmus`` (default:
``fmus/native`` when it holds every FMU needed, else ``fmus``), plus a user's
FMU with ``--controller KEY=PATH.fmu``. Every bad argument is refused before
anything runs (exit status 2, with a message). Ctrl-C stops the campaign,
says how many flights were done and keeps them in ``flights.partial.csv``
(exit status 130).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

from experiments.catalog import CONTROLLERS, KINDS, ControllerEntry, experiment, user_controller
from experiments.campaign import engine
from experiments.campaign.flights import METRICS, FlightJob
from experiments.campaign.plants import MAX_SPREAD, check_spread, describe as describe_plants
from experiments.numbers import rounded
from experiments.systems import ROOT

ALIASES = {"pulses": "anti_disturbance", "region_sweep": "sweep", "region-sweep": "sweep",
           "one-by-one": "one_by_one", "anti-disturbance": "anti_disturbance"}
SIGNALS = ("QuadrotorTestbed", "Setpoints", "Disturbance")
SETTINGS_FILE = "campaign.json"


class UsageError(ValueError):
    """A bad argument, refused before anything runs."""


def scenario_name(name: str) -> str:
    k = ALIASES.get(name, name)
    if k not in KINDS:
        raise UsageError(f"unknown scenario {name!r}: choose from {', '.join(KINDS)} "
                         f"(aliases: {', '.join(sorted(ALIASES))})")
    return k


def default_fmus(controllers: list[str] | None = None) -> Path:
    """``fmus/native`` if it holds every FMU needed, else ``fmus``."""
    native = ROOT / "fmus" / "native"
    stems = set(SIGNALS) | {c.fmu for c in CONTROLLERS if not controllers or c.key in controllers}
    if native.is_dir() and all((native / f"{s}.fmu").is_file() for s in stems):
        return native
    return ROOT / "fmus"


def _portable(path: Path) -> str:
    """``path`` as written into campaign.json: relative to the repository when inside it
    (the same file on every checkout), else absolute."""
    p = Path(path).resolve()
    return p.relative_to(ROOT).as_posix() if p.is_relative_to(ROOT) else str(p)


@dataclass(frozen=True)
class Campaign:
    """Settings of a campaign (what ``campaign.json`` stores)."""

    controllers: tuple  # ControllerEntry
    scenario: str
    flights: int
    spread: float
    seed: int
    fmus: Path
    stop_time: float | None = None

    def settings(self) -> dict:
        return dict(scenario=self.scenario, flights=self.flights, spread=self.spread, seed=self.seed,
                    stop_time=self.stop_time, fmus=_portable(self.fmus),
                    controllers=[dict(key=c.key, fmu=c.fmu, parameters=c.parameters,
                                      source=None if c.source is None else _portable(c.source))
                                 for c in self.controllers])

    @classmethod
    def from_settings(cls, s: dict) -> "Campaign":
        ours = {c.key: c for c in CONTROLLERS}
        ctrls = []
        for c in s["controllers"]:
            if c["source"] is None:
                ctrls.append(ours[c["key"]])
            else:
                ctrls.append(ControllerEntry(c["key"], c["fmu"], f"{c['key']} (user)", source=ROOT / c["source"]))
        return cls(tuple(ctrls), s["scenario"], int(s["flights"]), float(s["spread"]), int(s["seed"]),
                   ROOT / s["fmus"], s.get("stop_time"))  # (an absolute path stays as it is)

    @property
    def keys(self) -> list[str]:
        return [c.key for c in self.controllers]

    def hold(self) -> float:
        """Longest hold of the scenario's schedule (what an unsettled transient counts as)."""
        from signals.schedule import SetpointSchedule

        spec = KINDS[self.scenario]
        times = [r[0] for r in SetpointSchedule.parse(spec["schedule"]).rows][1:]
        stop = self.stop_time or spec["stop_time"]
        ends = times[1:] + [stop]
        return max([b - a for a, b in zip(times, ends)], default=stop)

    def jobs(self) -> list[FlightJob]:
        out = []
        for c in self.controllers:
            e = experiment(c, self.scenario)
            if self.stop_time is not None:  # shorter flights: the schedules' rows up to the stop
                e = replace(e, stop_time=float(self.stop_time), schedule=_cut(e.schedule, self.stop_time),
                            pulses=_cut(e.pulses, self.stop_time))
            system = e.system(fmu_dir=self.fmus, base_dir=None)
            out.append(FlightJob(controller=c.key, system=system, pulses=e.pulses, seed=self.seed,
                                 spread=self.spread))
        return out


def _cut(rows: str, stop: float) -> str:
    """Rows ``"t ...; t ..."`` of a schedule that start at least 1 s before ``stop``."""
    parts = [r.strip() for r in rows.split(";") if r.strip()]
    return "; ".join(r for r in parts if float(r.split()[0]) < stop - 1.0)


def make_campaign(controllers: list[str] | None, users: list[str], scenario: str, flights: int, spread: float,
                  seed: int, fmus: Path | None, stop_time: float | None = None) -> Campaign:
    """Check every argument (raises :class:`UsageError` with a message) and build the campaign."""
    scen = scenario_name(scenario)
    if flights <= 0:
        raise UsageError(f"--flights must be positive, got {flights}")
    try:
        check_spread(spread)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if stop_time is not None and not stop_time > 0:
        raise UsageError(f"--stop-time must be positive, got {stop_time:g}")
    fmu_dir = (fmus or default_fmus(controllers)).resolve()
    if not fmu_dir.is_dir():
        raise UsageError(f"--fmus {fmu_dir}: no such folder (run python build_fmus.py)")
    ours = {c.key: c for c in CONTROLLERS}
    entries: list[ControllerEntry] = []
    for k in controllers or ([] if users else [c.key for c in CONTROLLERS if (fmu_dir / f"{c.fmu}.fmu").is_file()]):
        if k not in ours:
            raise UsageError(f"unknown controller {k!r}: choose from {', '.join(ours)} "
                             "or give your own with --controller KEY=PATH.fmu")
        entries.append(ours[k])
    for spec in users:
        try:
            u = user_controller(spec)
        except ValueError as e:
            raise UsageError(str(e)) from None
        if u.key in ours or u.key in [e.key for e in entries]:
            raise UsageError(f"--controller {spec!r}: the key {u.key} is already taken")
        entries.append(u)
    if not entries:
        raise UsageError(f"no controller: none of ours has an FMU in {fmu_dir} and no --controller given")
    missing = sorted({f"{s}.fmu" for s in SIGNALS if not (fmu_dir / f"{s}.fmu").is_file()}
                     | {f"{c.fmu}.fmu" for c in entries if c.source is None and not (fmu_dir / f"{c.fmu}.fmu").is_file()})
    if missing:
        raise UsageError(f"--fmus {fmu_dir}: missing {', '.join(missing)} (run python build_fmus.py)")
    if len({e.key for e in entries}) != len(entries):
        raise UsageError("a controller is listed twice")
    return Campaign(tuple(entries), scen, int(flights), float(spread), int(seed), fmu_dir, stop_time)


def run_campaign(camp: Campaign, client, progress=None, batch: int | None = None) -> list[dict]:
    """Fly every flight of ``camp`` on ``client``; returns the sorted rows."""
    from experiments.campaign.report import sort_rows

    rows = engine.run(client, camp.jobs(), list(range(camp.flights)), batch,
                      on_rows=None if progress is None else progress.update)
    return sort_rows(rows, camp.keys)


def write_outputs(camp: Campaign, rows: list[dict], out: Path, bootstrap: int | None = None,
                  figures: bool = True) -> dict:
    """flights.csv, campaign.json, summary.json, index.html (+ plots); returns the summary."""
    from experiments.campaign import report, stats

    out.mkdir(parents=True, exist_ok=True)
    (out / "flights.csv").write_text(report.csv_text(rows))
    report.write_json(out / SETTINGS_FILE, camp.settings())
    summ = stats.summary(rows, camp.keys, METRICS, camp.scenario, camp.hold(), camp.seed,
                         bootstrap or stats.B_DEFAULT)
    figs, ranked = report.plots(rows, camp.keys, out) if figures else ([], [])
    summ["settings"] = {k: v for k, v in camp.settings().items() if k != "fmus"}
    summ["settings"]["fmu_flavour"] = camp.fmus.name
    summ["distributions"] = describe_plants(camp.spread)
    summ["influence"] = [dict(parameter=p, abs_spearman=r) for p, r in ranked]
    report.write_json(out / "summary.json", summ)
    report.write_index(out, camp.settings(), summ, camp.keys, figs, ranked)
    return summ


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m experiments campaign",
                                 description="fly one scenario many times per controller over sampled plants "
                                             "(docs/design.md section 8)")
    ap.add_argument("--controllers", help="comma-separated keys of our controllers "
                    f"({', '.join(c.key for c in CONTROLLERS)}); default: every one with an FMU")
    ap.add_argument("--controller", action="append", default=[], metavar="KEY=PATH.fmu",
                    help="add a user's own controller FMU (repeatable)")
    ap.add_argument("--scenario", default="simultaneous", help=f"one of {', '.join(KINDS)} (default simultaneous)")
    ap.add_argument("--flights", type=int, default=100, help="flights per controller (default 100)")
    ap.add_argument("--spread", type=float, default=0.2, help=f"relative half-width of every uniform "
                    f"parameter distribution, in [0, {MAX_SPREAD:g}] (default 0.2 = +-20 %%)")
    ap.add_argument("--seed", type=int, default=1, help="campaign seed (default 1)")
    ap.add_argument("--fmus", type=Path, help="FMU folder (default fmus/native if complete, else fmus)")
    ap.add_argument("--out", type=Path, default=Path("campaign"), help="output folder (default ./campaign)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, help="worker processes of the embedded LocalCluster (default: one per core)")
    g.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="use an existing Dask scheduler")
    ap.add_argument("--connect-timeout", type=float, default=10.0, help="seconds to reach --scheduler (default 10)")
    ap.add_argument("--batch", type=int, help="flights per task (default: 4 tasks per worker and controller, <= 25)")
    ap.add_argument("--stop-time", type=float, help="end every flight here [s] (shorter flights)")
    ap.add_argument("--bootstrap", type=int, default=None, help="bootstrap resamples (default 2000)")
    return ap


def main(argv: list[str] | None = None) -> int:
    from experiments.campaign.progress import Progress

    a = build_parser().parse_args(argv)
    try:
        if a.workers is not None and a.workers < 1:
            raise UsageError(f"--workers must be at least 1, got {a.workers}")
        if a.batch is not None and a.batch < 1:
            raise UsageError(f"--batch must be at least 1, got {a.batch}")
        if a.bootstrap is not None and a.bootstrap < 100:
            raise UsageError(f"--bootstrap must be at least 100, got {a.bootstrap}")
        if a.scheduler is not None and not a.scheduler.startswith(("tcp://", "tls://", "inproc://", "ws://", "wss://")):
            raise UsageError(f"--scheduler {a.scheduler!r}: expected an address like tcp://HOST:PORT")
        ctrls = [c.strip() for c in a.controllers.split(",") if c.strip()] if a.controllers else None
        camp = make_campaign(ctrls, a.controller, a.scenario, a.flights, a.spread, a.seed, a.fmus, a.stop_time)
        client = engine.connect(a.workers, a.scheduler, a.connect_timeout)
    except (UsageError, engine.EngineError) as e:
        print(f"campaign: {e}", file=sys.stderr)
        return 2
    total = camp.flights * len(camp.controllers)
    n_workers = len(client.scheduler_info().get("workers", {}))
    where = a.scheduler or f"local cluster of {n_workers} worker processes"
    print(f"campaign: {total} flights ({len(camp.controllers)} controllers x {camp.flights}) of "
          f"'{camp.scenario}' on {where}; FMUs {camp.fmus}", file=sys.stderr)
    progress = Progress(total)
    t0 = time.perf_counter()
    try:
        rows = run_campaign(camp, client, progress, a.batch)
    except engine.Interrupted as e:
        progress.close()
        from experiments.campaign.report import csv_text, sort_rows

        a.out.mkdir(parents=True, exist_ok=True)
        (a.out / "flights.partial.csv").write_text(csv_text(sort_rows(e.rows, camp.keys)))
        print(f"campaign: interrupted (Ctrl-C) after {len(e.rows)} of {total} flights; "
              f"they are in {a.out / 'flights.partial.csv'}", file=sys.stderr)
        _quiet_close(client)
        return 130
    except BaseException:
        _quiet_close(client)
        raise
    progress.close()
    el = time.perf_counter() - t0
    _quiet_close(client)
    summ = write_outputs(camp, rows, a.out, a.bootstrap)
    failed = sum(r["status"] != "ok" for r in rows)
    print(f"campaign: {total} flights in {el:.1f} s ({total / el:.1f} flights/s), {failed} failed; "
          f"{a.out / 'flights.csv'}, {a.out / 'summary.json'}, {a.out / 'index.html'}", file=sys.stderr)
    for cl in summ["claims"]:
        if cl["status"] == "evaluated":
            lo, hi = cl["ci95"]
            print(f"  {cl['key']}: holds on {cl['fraction']:.3f} of plants [{lo:.3f}, {hi:.3f}] ({cl['verdict']})",
                  file=sys.stderr)
    return 0


def _quiet_close(client) -> None:
    try:
        engine.close(client)
    except Exception:  # closing after Ctrl-C or a lost scheduler: nothing left to save
        pass


def replay_main(argv: list[str] | None = None) -> int:
    """``campaign-replay DIR FLIGHT [--controller KEY]``: fly one flight again, alone, print its rows as JSON."""
    from experiments.campaign.flights import COLUMNS, FlightRunner, fly

    ap = argparse.ArgumentParser(prog="python -m experiments campaign-replay",
                                 description="fly one flight of a campaign again, alone; print its rows as JSON")
    ap.add_argument("dir", type=Path, help="the campaign's --out folder")
    ap.add_argument("flight", type=int)
    ap.add_argument("--controller", help="only this controller (default: every one of the campaign)")
    ap.add_argument("--fmus", type=Path, help="FMU folder (default: the campaign's, from campaign.json)")
    a = ap.parse_args(argv)
    try:
        settings = json.loads((a.dir / SETTINGS_FILE).read_text())
    except (OSError, ValueError) as e:
        print(f"campaign-replay: cannot read {a.dir / SETTINGS_FILE}: {e}", file=sys.stderr)
        return 2
    camp = Campaign.from_settings(settings)
    if a.fmus is not None:
        camp = replace(camp, fmus=a.fmus.resolve())
    if not 0 <= a.flight < camp.flights:
        print(f"campaign-replay: flight {a.flight} is not in the campaign (0..{camp.flights - 1})", file=sys.stderr)
        return 2
    jobs = camp.jobs()
    if a.controller is not None:
        jobs = [j for j in jobs if j.controller == a.controller]
        if not jobs:
            print(f"campaign-replay: no controller {a.controller!r} in the campaign ({', '.join(camp.keys)})",
                  file=sys.stderr)
            return 2
    with FlightRunner() as runner:
        rows = [fly(runner, j, a.flight) for j in jobs]
    # the numbers as flights.csv holds them (10 significant digits)
    print(json.dumps(rounded([{c: r[c] for c in COLUMNS} for r in rows]), indent=1))
    return 0
