"""The main job: every testbed experiment through the FMUs, then the report.

``python -m experiments [--out report] [--fmus fmus] [--only KIND ...]``

For each controller whose FMU exists in ``--fmus`` and each experiment of
:mod:`experiments.catalog`, the shipped system file
``systems/testbed_<controller>_<kind>.ssd`` runs in the ``cosim`` master
(Gauss-Seidel, h = 0.1 s); the metrics of :mod:`experiments.analysis` go into
``results.json`` and the tables, the figures into ``report/figures/``.
Sections contributed by other parts of the project (identification, 6-DOF
study) are added when their modules provide ``report_section``.
"""
from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

import numpy as np

from experiments import claims as claims_mod
from experiments.analysis import AXES, analyse, combine
from experiments.catalog import CONTROLLERS, KINDS, experiment, user_controller
from experiments.figures import comparison_figure, run_figure
from experiments.paper import WU_TABLE5_SS_STD, WU_TABLE6_OVERSHOOT, WU_TABLE7_TRANSIENT
from experiments.report import Section, Table, write_report
from experiments.systems import ROOT, SYSTEMS_DIR
from sysid.regions import region_of

#: modules that may contribute a report section: ``report_section(out_dir, progress) -> (Section, dict)``
EXTRA_SECTIONS = ("experiments.identification", "experiments.quad6_study")


class Progress:
    """Prints which step runs, how many are left and the elapsed time."""

    def __init__(self, total: int, stream=sys.stdout) -> None:
        self.total, self.done, self.t0, self.stream = total, 0, time.perf_counter(), stream

    def start(self, what: str) -> float:
        self.done += 1
        print(f"[{self.done}/{self.total}] {what} ... ", end="", flush=True, file=self.stream)
        return time.perf_counter()

    def end(self, t_start: float, note: str = "") -> None:
        el = time.perf_counter() - self.t0
        print(f"{time.perf_counter() - t_start:.1f} s{note} (elapsed {el:.1f} s, "
              f"{self.total - self.done} left)", flush=True, file=self.stream)


def available_controllers(fmu_dir: Path, only: list[str] | None = None):
    return [c for c in CONTROLLERS if (fmu_dir / f"{c.fmu}.fmu").exists() and (not only or c.key in only)]


def _system(c, e, fmu_dir: Path, out_dir: Path):
    """Our controllers run their shipped system file; a user's gets one written to ``out/systems``."""
    import cosim

    if c.source is None:
        system = cosim.load_system(SYSTEMS_DIR / f"{e.name}.ssd")
        for comp in system.components:
            comp.source = fmu_dir / comp.source.name
        return system
    system = e.system(fmu_dir=fmu_dir.resolve(), base_dir=None)
    cosim.write_ssd(system, out_dir / "systems" / f"{e.name}.ssd")
    return system


#: plant seeds of every experiment: the shipped system file's (3) and two more; tables average them
SEEDS = (3, 4, 5)


def run_testbed(fmu_dir: Path, out_dir: Path, progress: Progress, kinds=tuple(KINDS),
                controllers=None, seeds=SEEDS, failures: list | None = None,
                interface: dict | None = None) -> tuple[dict, dict]:
    """Run every (controller, kind, seed); returns (results, data arrays of the first seed).

    ``interface`` as :func:`cosim.simulate` (``{"plant": "me"}``: the plant as Model Exchange).

    A run that fails (``cosim.FmuCallError``, e.g. a user's controller) is
    appended to ``failures`` and that (controller, kind) left out; the other
    runs go on.
    """
    import cosim

    results: dict = {}
    arrays: dict = {}
    failures = [] if failures is None else failures
    pool = cosim.Pool()  # the runs share their FMU instances (fmi2Reset between runs: the same rows)
    try:
        for c in controllers if controllers is not None else available_controllers(fmu_dir):
            for kind in kinds:
                e = experiment(c, kind)
                t_start = progress.start(f"{e.name} (seeds {', '.join(map(str, seeds))})")
                system = _system(c, e, fmu_dir, out_dir)
                runs = []
                for i, seed in enumerate(seeds):
                    system.component("plant").parameters["seed"] = int(seed)
                    try:
                        res = cosim.simulate(system, output=out_dir / "runs" / f"{e.name}_seed{seed}.csv",
                                             interface=interface, pool=pool)
                    except cosim.FmuCallError as err:
                        failures.append(dict(controller=c.key, kind=kind, seed=int(seed),
                                             error=str(err).splitlines()[0]))
                        runs = []
                        break
                    runs.append(analyse(res.data, e.pulses))
                    if i == 0:
                        arrays[(c.key, kind)] = res.data
                if not runs:
                    progress.end(t_start, " FAILED (see the report's failed runs)")
                    continue
                results.setdefault(c.key, {})[kind] = combine(runs)
                res_data = arrays[(c.key, kind)]
                run_figure(res_data, out_dir / "figures" / f"{e.name}.png", f"{c.label}: {kind.replace('_', ' ')}",
                           show_region=(c.key == "GainScheduledARX"), show_disturbance=(kind == "anti_disturbance"))
                progress.end(t_start)
    finally:
        pool.close()
    return results, arrays


def testbed_sections(results: dict, arrays: dict, out_dir: Path, controllers,
                     failures: list[dict] | None = None) -> list[Section]:
    """Sections of the testbed experiments; a controller missing from a kind (its run failed) is left out there."""
    def having(kind):
        return [c for c in controllers if kind in results.get(c.key, {})]

    secs = []
    if having("simultaneous"):
        secs.append(_tables_5_7(results, arrays, out_dir, having("simultaneous")))
    if having("one_by_one"):
        secs.append(_one_by_one(results, having("one_by_one")))
    if having("anti_disturbance"):
        secs.append(_disturbance(results, having("anti_disturbance")))
    kinds = [k for k in KINDS if having(k)]
    everywhere = [c for c in controllers if all(k in results.get(c.key, {}) for k in kinds)]
    if kinds and everywhere:
        secs.append(_effort(results, everywhere, kinds))
    if having("sweep"):
        secs.append(_sweep(results, having("sweep")))
    if failures:
        secs.append(Section("Runs that failed", paragraphs=[
            "These runs stopped with an FMU error; their controller is left out of the tables of that "
            "experiment. The rows recorded until the failure are in report/runs/."],
            tables=[Table("Failed runs", ["controller", "experiment", "seed", "error"],
                          [[f["controller"], f["kind"], f["seed"], f["error"]] for f in failures])]))
    return secs


def _tables_5_7(results, arrays, out_dir, keys) -> Section:
    # Tables 5-7
    t5, t6, t7 = [], [], []
    for c in keys:
        r = results[c.key]["simultaneous"]
        tab = r["tables"]
        for rows, name, paper in ((t5, "ss_std", WU_TABLE5_SS_STD), (t6, "overshoot", WU_TABLE6_OVERSHOOT),
                                  (t7, "transient_time", WU_TABLE7_TRANSIENT)):
            p = paper.get(c.key, (None, None, None))
            cells = []
            for a, pa in zip(AXES, p):
                v = tab[a][name]
                settled = r.get("tables_settled", {}).get(a, r.get("seeds", 1))
                if name == "transient_time" and v is not None and settled < r.get("seeds", 1):
                    v = f"{v:.3f} ({settled}/{r['seeds']} seeds settled)"
                cells += [v, pa]
            rows.append([c.label] + cells)
    hdr = ["controller"] + [f"{a} {w}" for a in AXES for w in ("ours", "paper")]
    s = Section("Testbed control: the paper's Tables 5-7", paragraphs=[
        "Simultaneous experiment (the paper's Figs. 10, 12, 20): from horizontal (22, 20, 0) to "
        "(34, 29, 12) at 5 s - pitch and roll cross from region 11 to region 16 - and back at 25 s. "
        "Steady-state std: mean over the two holds; overshoot and transient time: the larger of the "
        "two transitions. Transient time uses a 1 s moving average and a band of max(5 % of the step, "
        "3 x the moving average's steady-state std): the turbulence usually sets the band. "
        "'-' means the output did not stay in the band before the next switch (or no paper figure)."])
    s.tables += [Table("Table 5: standard deviation of steady-state errors [deg]", hdr, t5),
                 Table("Table 6: overshoot [deg]", hdr, t6),
                 Table("Table 7: transient time [s]", hdr, t7)]
    for kind in ("simultaneous", "one_by_one"):
        runs = {c.label: arrays[(c.key, kind)] for c in keys if (c.key, kind) in arrays}
        if not runs:
            continue
        for a in AXES:
            p = comparison_figure(runs, a, out_dir / "figures" / f"compare_{kind}_{a}.png",
                                  f"{kind.replace('_', ' ')}: {a}")
            s.figures.append((str(p.relative_to(out_dir)), f"{a}, every controller, {kind.replace('_', ' ')}"))
    for c in keys:
        for kind in ("one_by_one", "simultaneous"):
            if (c.key, kind) in arrays:
                s.figures.append((f"figures/{experiment(c, kind).name}.png",
                                  f"{c.label}, {kind.replace('_', ' ')}"))
    return s


def _one_by_one(results, keys) -> Section:
    rows = []
    for c in keys:
        for m in results[c.key]["one_by_one"]["transitions"]:
            if m["step"]:
                rows.append([c.label, m["axis"], m["t"], f"{m['y0']:g} -> {m['y1']:g}", m["overshoot"],
                             m["transient_time"], m["ss_std"]])
    return Section("One-by-one steps (the paper's Figs. 7, 18)", paragraphs=[
        "Pitch to 32 at 5 s, roll to 28 at 20 s, yaw to 15 at 35 s, each held."],
        tables=[Table("Every transition", ["controller", "axis", "t [s]", "step [deg]", "overshoot [deg]",
                                           "transient [s]", "ss std [deg]"], rows)])


def _disturbance(results, keys) -> Section:
    rows = []
    for c in keys:
        ps = results[c.key]["anti_disturbance"]["pulses"]
        for a in AXES:
            peaks = [p[f"{a}_peak"] for p in ps]
            recs = [p[f"{a}_recovery"] for p in ps]
            ok = [r for r in recs if r is not None]
            rows.append([c.label, a, float(np.mean(peaks)), float(np.max(peaks)),
                         float(np.mean(ok)) if ok else None, f"{len(ok)}/{len(recs)}"])
    sd = Section("Anti-disturbance (the paper's Figs. 22, 23)", paragraphs=[
        "+20 V, then -20 V pulses of 1 s on Vf, Vr, Vl, Vb in turn, every 8 s, at the horizontal posture. "
        "Peak deviation from the setpoint until the next pulse; recovery time from the pulse end until the "
        "1 s moving average of the error stays within max(0.5 deg, 3 x its std before the first pulse)."],
        tables=[Table("Disturbance rejection", ["controller", "axis", "mean peak [deg]", "max peak [deg]",
                                                 "mean recovery [s]", "recovered"], rows)])
    for c in keys:
        sd.figures.append((f"figures/{experiment(c, 'anti_disturbance').name}.png", f"{c.label}, pulses"))
    contact = [[c.label, results[c.key]["anti_disturbance"]["stop_contact"]] for c in keys]
    sd.tables.append(Table("Mechanical stop reached during the pulses", ["controller", "stop contact"], contact))
    return sd


def _effort(results, keys, kinds) -> Section:
    rows = [[c.label] + [results[c.key][k]["effort"]["rms"] for k in kinds] +
            [max(results[c.key][k]["effort"]["max_abs"] for k in kinds)] for c in keys]
    return Section("Control effort", paragraphs=[
        "rms of the four commands about their run means, sqrt(mean(sum_i (U_i - mean U_i)^2)) [V], "
        "per experiment; and the largest command magnitude over all experiments [V] (saturation at 24 V)."],
        tables=[Table("Control effort [V]", ["controller"] + list(kinds) + ["max |U|"], rows)])


def _sweep(results, keys) -> Section:
    header = ["region", "pitch, roll [deg]"] + [c.label for c in keys]
    rows = []
    trans = {c.key: results[c.key]["sweep"]["transitions"] for c in keys}
    switches = [m["t"] for m in trans[keys[0].key] if m["axis"] == "pitch"]
    for t_sw in switches:
        cells, posture = [], None
        for c in keys:
            at = {m["axis"]: m for m in trans[c.key] if abs(m["t"] - t_sw) < 1e-6}
            posture = (at["pitch"]["y1"], at["roll"]["y1"])
            vals = [v for v in (at["pitch"]["ss_std"], at["roll"]["ss_std"]) if v is not None]
            cells.append(float(np.sqrt(np.mean(np.square(vals)))) if vals else None)
        reg = region_of(posture[0], posture[1])
        rows.append([reg, f"{posture[0]:g}, {posture[1]:g}"] + cells)
    ss = Section("Sweep over the 16 working regions", paragraphs=[
        "The centre of every region in turn, 10 s each. Per region: rms over pitch and roll of the "
        "steady-state error std [deg] - where each controller degrades."],
        tables=[Table("Steady-state error by region [deg]", header, rows)])
    for c in keys:
        ss.figures.append((f"figures/{experiment(c, 'sweep').name}.png", f"{c.label}, sweep"))
    return ss


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description="run every experiment and write the report "
                                 "(or: python -m experiments campaign ... | campaign-replay DIR FLIGHT)")
    ap.add_argument("--out", type=Path, default=ROOT / "report")
    ap.add_argument("--fmus", type=Path, default=ROOT / "fmus")
    ap.add_argument("--only", nargs="+", choices=list(KINDS), help="testbed experiment kinds to run")
    ap.add_argument("--controllers", nargs="+", metavar="KEY", help="only these of our controllers "
                    f"({', '.join(c.key for c in CONTROLLERS)})")
    ap.add_argument("--controller", action="append", default=[], metavar="KEY=PATH.fmu",
                    help="add a user's own controller FMU to the comparison (repeatable)")
    ap.add_argument("--seeds", nargs="+", type=int, default=list(SEEDS), help="plant seeds (tables average them)")
    ap.add_argument("--no-extra", action="store_true",
                    help="skip the identification, 6-DOF and campaign sections")
    ap.add_argument("--no-campaign", action="store_true", help="skip the robustness campaign section")
    ap.add_argument("--campaign-flights", type=int, default=None, metavar="N",
                    help="flights per controller of the campaign section (default 200)")
    ap.add_argument("--workers", type=int, default=None, help="campaign worker processes (default: one per core)")
    ap.add_argument("--interface", action="append", default=[], metavar="COMPONENT=cs|me",
                    help="run a component through Model Exchange (plant=me: the native plants; the campaign "
                         "keeps Co-Simulation)")
    return ap


def _extra_section(mod: str, out: Path, fmus: Path, interface: dict | None, progress: Progress,
                   sections: list, all_results: dict) -> None:
    """Run the extra section module ``mod`` (its ``report_section``), adding its section and results."""
    t_start = progress.start(f"section {mod}")
    m = importlib.import_module(mod)
    if not hasattr(m, "report_section"):
        progress.end(t_start, " (no report_section)")
        return
    import inspect

    # sections that run FMUs take them from --fmus too (any flavour: fmus/native, fmus/fmi3)
    params = inspect.signature(m.report_section).parameters
    kw = {"fmu_dir": fmus} if "fmu_dir" in params else {}
    if interface and "interface" in params:
        kw["interface"] = interface
    sec, res = m.report_section(out, **kw)
    sections.append(sec)
    all_results[mod.split(".")[-1]] = res
    progress.end(t_start)


def _campaign(a: argparse.Namespace, ctrls: list, progress: Progress, sections: list, all_results: dict):
    """The robustness campaign section; returns its claims (for the claims section)."""
    from experiments.campaign import section as campaign_section

    n = a.campaign_flights or campaign_section.FLIGHTS
    t_start = progress.start(f"robustness campaign ({n} flights x {len(ctrls)} controllers, "
                             f"{campaign_section.SCENARIO})")
    sec, summ = campaign_section.run(a.out, a.fmus, ctrls, n, a.workers)
    sections.append(sec)
    all_results["campaign"] = summ
    progress.end(t_start)
    return summ["claims"]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "campaign":
        from experiments.campaign.cli import main as campaign_main

        return campaign_main(argv[1:])
    if argv and argv[0] == "campaign-replay":
        from experiments.campaign.cli import replay_main

        return replay_main(argv[1:])
    a = _parser().parse_args(argv)
    a.fmus, a.out = a.fmus.resolve(), a.out.resolve()  # system files resolve relative paths against themselves
    try:
        interface = dict(item.split("=", 1) for item in a.interface) or None
    except ValueError:
        print(f"--interface takes COMPONENT=cs|me, got {a.interface}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    kinds = tuple(a.only or KINDS)
    try:
        users = [user_controller(s) for s in a.controller]
    except ValueError as e:
        print(e, file=sys.stderr)
        return 2
    ctrls = available_controllers(a.fmus, a.controllers) + users
    if not ctrls:
        print(f"no controller FMUs in {a.fmus}: run python build_fmus.py first", file=sys.stderr)
        return 2
    extras = [] if a.no_extra else [m for m in EXTRA_SECTIONS if importlib.util.find_spec(m) is not None]
    if a.campaign_flights is not None and a.campaign_flights <= 0:
        print(f"--campaign-flights must be positive, got {a.campaign_flights}", file=sys.stderr)
        return 2
    if a.workers is not None and a.workers < 1:
        print(f"--workers must be at least 1, got {a.workers}", file=sys.stderr)
        return 2
    with_campaign = not (a.no_extra or a.no_campaign)
    progress = Progress(len(ctrls) * len(kinds) + len(extras) + int(with_campaign))
    failures: list[dict] = []
    results, arrays = run_testbed(a.fmus, a.out, progress, kinds, ctrls, tuple(a.seeds), failures, interface)
    sections = testbed_sections(results, arrays, a.out, ctrls, failures)
    all_results = {"testbed": results, "failed_runs": failures}
    for mod in extras:
        _extra_section(mod, a.out, a.fmus, interface, progress, sections, all_results)
    campaign_claims = None
    if with_campaign:
        campaign_claims = _campaign(a, ctrls, progress, sections, all_results)
    cl = claims_mod.evaluate(all_results)
    sections.append(claims_mod.section(cl, campaign_claims, len(a.seeds)))
    all_results["claims"] = cl
    paths = write_report(a.out, "Quadrotor attitude control: the papers' experiments on FMUs",
                         "Every number below was computed by <code>make demo</code> from co-simulations of "
                         "this project's FMUs (seeded, reproducible).", sections, all_results)
    print(f"report: {paths['html']}  ({time.perf_counter() - t0:.1f} s in all)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
