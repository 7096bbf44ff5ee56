"""Islam et al.'s 6-DOF tracking study through the FMUs: systems, runs, table, plots.

{circle, helix} x {clean, disturbance, disturbance+noise} x {LQR, 1-DOF LQG,
2-DOF LQG} (plus the LQGs under the second reading of Table 4), each case the
system ``trajectory -> controller <-> plant`` of ``Trajectory.fmu``,
``Quad6LQR.fmu``/``Quad6LQG.fmu`` and ``Quadrotor6DOF.fmu`` connected by name,
Gauss-Seidel at 0.01 s (``systems/quad6_*.ssd``).  The same cases run in process
(:func:`controller_fmu.quad6.simulate`) give the same numbers to rounding
(tests/test_quad6_study.py checks 1e-9).

Usage::

    python -m experiments.quad6_study [--via fmu|inprocess] [--out DIR] [--fmus fmus]
                                      [--write-systems systems]

Islam's Tables 5-6 (our reading of the garbled extraction)
---------------------------------------------------------
The extracted tables list, per controller row, the x and y of the first column
group (disturbance + noise) first and then the remaining 21 (circle) or 24
(helix) numbers row by row.  Read row-major in the column order
(disturbance+noise, disturbance, clean) x (x, y, z) this gives
:data:`PAPER`.  The circle table reads consistently (LQR has no integrator and
shows z = 9.8 % under the thrust disturbance); the helix rows are less certain
(LQR z under disturbance 1.3 %, the 2-DOF z clean 2.9 %).  Every 2-DOF entry is
below 5 % in either table under any ordering, so the headline claim does not
depend on the reading.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from controller_fmu import quad6 as q6
from plant_model import quadrotor6dof as qp

ROOT = Path(__file__).resolve().parents[1]
TRAJECTORIES = ("circle", "helix")
CASES = ("clean", "disturbance", "disturbance+noise")
#: (label, controller kind, reading of Table 4 or None for the LQR)
CONTROLLERS: tuple[tuple[str, str, str | None], ...] = (
    ("LQR", "LQR", None),
    ("LQG-1DOF", "LQG-1DOF", "equal"),
    ("LQG-2DOF", "LQG-2DOF", "equal"),
    ("LQG-1DOF qxu_neg", "LQG-1DOF", "qxu_neg"),
    ("LQG-2DOF qxu_neg", "LQG-2DOF", "qxu_neg"),
)
DURATION = 40.0  # two revolutions of the 20 s circle
STEP = 0.01

#: Islam Tables 5-6, our reading: (trajectory, case, controller) -> (x, y, z) RMSE [%].
PAPER: dict[tuple[str, str, str], tuple[float, float, float]] = {
    ("circle", "disturbance+noise", "LQG-2DOF"): (1.1, 1.2, 0.0),
    ("circle", "disturbance", "LQG-2DOF"): (0.5, 0.7, 0.0),
    ("circle", "clean", "LQG-2DOF"): (0.6, 0.7, 0.0),
    ("circle", "disturbance+noise", "LQG-1DOF"): (0.4, 1.6, 0.6),
    ("circle", "disturbance", "LQG-1DOF"): (0.9, 2.2, 0.7),
    ("circle", "clean", "LQG-1DOF"): (0.9, 2.3, 0.7),
    ("circle", "disturbance+noise", "LQR"): (4.2, 1.1, 9.8),
    ("circle", "disturbance", "LQR"): (3.7, 0.1, 9.8),
    ("circle", "clean", "LQR"): (3.2, 1.1, 0.8),
    ("helix", "disturbance+noise", "LQG-2DOF"): (0.9, 0.5, 0.0),
    ("helix", "disturbance", "LQG-2DOF"): (0.5, 0.7, 2.1),
    ("helix", "clean", "LQG-2DOF"): (1.6, 0.8, 2.9),
    ("helix", "disturbance+noise", "LQG-1DOF"): (0.3, 1.3, 3.0),
    ("helix", "disturbance", "LQG-1DOF"): (0.0, 0.5, 0.7),
    ("helix", "clean", "LQG-1DOF"): (0.0, 2.2, 1.6),
    ("helix", "disturbance+noise", "LQR"): (3.7, 0.8, 2.2),
    ("helix", "disturbance", "LQR"): (1.6, 1.5, 1.3),
    ("helix", "clean", "LQR"): (0.6, 1.1, 0.8),
}


def paper_value(traj: str, case: str, label: str) -> tuple[float, float, float] | None:
    """Islam's (x, y, z) for a row of our table (the reading suffix is dropped)."""
    return PAPER.get((traj, case, label.split()[0]))


# ----------------------------------------------------------------------------- systems
def quad6_system(traj: str, case_name: str, label: str, *, fmu_dir: Path | str = ROOT / "fmus",
                 duration: float = DURATION, seed: int = 0, cases: dict[str, q6.StudyCase] | None = None,
                 relative_to: Path | None = None):
    """The :class:`cosim.System` of one study case (components connected by name).

    Components in file order ``trajectory, plant, controller``: the plant-controller
    cycle (no feedthrough either way) is broken at the plant, so the plant steps
    first, as :func:`controller_fmu.quad6.simulate` assumes.  The disturbance is
    set as start values of the plant's unconnected inputs ``dU1..dU4``; the noise
    as the plant's ``noise_pos`` (Islam's noise is on x, y, z only).
    """
    from cosim import Component, Connection, System

    kinds = {lab: (kind, reading) for lab, kind, reading in CONTROLLERS}
    if label not in kinds:
        raise ValueError(f"unknown controller {label!r}; expected one of {sorted(kinds)}")
    kind, reading = kinds[label]
    cs = cases if cases is not None else q6.islam_cases()
    case = cs[case_name]
    tr = q6.Trajectory(traj)
    r0 = tr.reference(0.0)
    fmu_dir = Path(fmu_dir)
    src = (lambda n: Path(fmu_dir) / f"{n}.fmu")
    noise = np.asarray(case.noise_std)
    if not (np.all(noise[:3] == noise[0]) and np.all(noise[3:] == 0.0)):
        raise ValueError(f"case {case_name!r}: the plant FMU has one noise std for x, y, z; got {noise}")
    plant_par: dict[str, Any] = {"x0": r0[0], "y0": r0[1], "z0": r0[2], "psi0": r0[3], "seed": int(seed),
                                 "noise_pos": float(noise[0])}
    for i, v in enumerate(case.disturbance):
        plant_par[f"dU{i + 1}"] = float(v)
    traj_par = {"kind": tr.kind, "radius": tr.radius, "period": tr.period, "z0": tr.z0,
                "climb_rate": tr.climb_rate, "psi": tr.psi}
    if kind == "LQR":
        ctrl = ("Quad6LQR", {})
    else:
        ctrl = ("Quad6LQG", {"dof": 1 if kind == "LQG-1DOF" else 2, "reading": reading})
    comps = [Component("trajectory", src("Trajectory"), traj_par),
             Component("plant", src("Quadrotor6DOF"), plant_par),
             Component("controller", src(ctrl[0]), ctrl[1])]
    conns = [Connection("trajectory", n, "controller", n) for n in q6.REF_NAMES]
    conns += [Connection("plant", n + "_meas", "controller", n + "_meas") for n in qp.STATE_NAMES]
    conns += [Connection("controller", f"U{i}", "plant", f"U{i}") for i in range(1, 5)]
    name = system_name(traj, case_name, label)
    return System(name, comps, conns, stop_time=duration, step_size=STEP, base_dir=relative_to)


def system_name(traj: str, case_name: str, label: str) -> str:
    """``quad6_<traj>_<case>_<controller>`` with file-safe characters."""
    tag = f"{traj}_{case_name}_{label}".replace("+", "_").replace(" ", "_").replace("-", "").lower()
    return f"quad6_{tag}"


def write_systems(dest: Path | str = ROOT / "systems", fmu_dir: Path | str = ROOT / "fmus") -> list[Path]:
    """Write every study case as ``dest/quad6_*.ssd`` (FMU sources relative to the file)."""
    from cosim import write_ssd

    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    out = []
    for traj in TRAJECTORIES:
        for case in CASES:
            for label, _, _ in CONTROLLERS:
                s = quad6_system(traj, case, label, fmu_dir=Path(fmu_dir).resolve())
                out.append(write_ssd(s, dest / f"{s.name}.ssd"))
    return out


# ----------------------------------------------------------------------------- runs
def run_fmu(traj: str, case_name: str, label: str, *, fmu_dir: Path | str = ROOT / "fmus",
            duration: float = DURATION, seed: int = 0,
            cases: dict[str, q6.StudyCase] | None = None) -> q6.RunResult:
    """One case through the FMUs with :func:`cosim.simulate`; a crash ends the run early."""
    import cosim

    system = quad6_system(traj, case_name, label, fmu_dir=fmu_dir, duration=duration, seed=seed, cases=cases)
    crashed = None
    try:
        res = cosim.simulate(system)
    except cosim.FmuCallError as err:
        if err.result is None:
            raise
        res, crashed = err.result, str(err)
    T = np.asarray(res.time)
    X = np.column_stack([res["plant." + n] for n in qp.STATE_NAMES])
    Rf = np.column_stack([res["trajectory." + n] for n in q6.REF_NAMES])
    U = np.column_stack([res[f"controller.U{i}"] for i in range(1, 5)])[:-1]
    return q6.run_result(T, X, U, Rf, q6.Trajectory(traj), crashed=crashed)


def run_inprocess(traj: str, case_name: str, label: str, *, duration: float = DURATION, seed: int = 0,
                  cases: dict[str, q6.StudyCase] | None = None) -> q6.RunResult:
    """One case on the pure cores (:func:`controller_fmu.quad6.simulate`)."""
    kinds = {lab: (kind, reading) for lab, kind, reading in CONTROLLERS}
    kind, reading = kinds[label]
    opts = {} if reading is None else dict(q6.LQG_READINGS[reading])
    cs = cases if cases is not None else q6.islam_cases()
    ctrl = q6.make_controller(kind, **opts)
    return q6.simulate(ctrl, q6.Trajectory(traj), cs[case_name], duration, Ts=STEP, seed=seed)


@dataclass
class StudyRow:
    """One line of the study table (numbers as floats; ``nan`` where a run crashed)."""

    trajectory: str
    case: str
    controller: str
    rmse_pct: tuple[float, float, float]
    paper_pct: tuple[float, float, float] | None
    effort_rms: tuple[float, float, float, float]
    effort_peak: tuple[float, float, float, float]
    crashed: str | None


@dataclass
class Study:
    """The study as data: rows plus the runs (time series) they came from."""

    rows: list[StudyRow]
    runs: dict[tuple[str, str, str], q6.RunResult] = field(default_factory=dict, repr=False)
    via: str = "fmu"
    duration: float = DURATION
    wall_time: float = 0.0

    def row(self, traj: str, case: str, controller: str) -> StudyRow:
        for r in self.rows:
            if (r.trajectory, r.case, r.controller) == (traj, case, controller):
                return r
        raise KeyError((traj, case, controller))

    def markdown(self) -> str:
        """The table as markdown: ours beside Islam's, then control effort."""
        head = ("| trajectory | case | controller | x % | y % | z % | paper x % | paper y % | paper z % "
                "| RMS dU1 [N] | RMS dU2 [N m] | RMS dU3 [N m] | RMS dU4 [N m] | peak dU1 [N] | peak dU2 [N m] |\n"
                "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        lines = [head]
        for r in self.rows:
            ours = ("crash",) * 3 if r.crashed else tuple(f"{v:.2f}" for v in r.rmse_pct)
            paper = tuple("-" for _ in range(3)) if r.paper_pct is None else tuple(f"{v:.1f}" for v in r.paper_pct)
            e, p = r.effort_rms, r.effort_peak
            lines.append(f"| {r.trajectory} | {r.case} | {r.controller} | {' | '.join(ours)} | "
                         f"{' | '.join(paper)} | {e[0]:.3f} | {e[1]:.4f} | {e[2]:.4f} | {e[3]:.4f} | "
                         f"{p[0]:.3f} | {p[1]:.4f} |")
        crashes = [r for r in self.rows if r.crashed]
        if crashes:
            lines.append("")
            for r in crashes:
                msg = r.crashed
                if "quadrotor crash" in msg:  # the plant's own message, not the master's wrapper
                    msg = msg[msg.index("quadrotor crash"):]
                lines.append(f"* crash, {r.trajectory} / {r.case} / {r.controller}: {msg.splitlines()[0]}"
                             f" (RMSE over the run until the crash: "
                             f"{', '.join(f'{v:.1f}' for v in r.rmse_pct)} %)")
        return "\n".join(lines)


def run_study(*, via: str = "fmu", fmu_dir: Path | str = ROOT / "fmus", duration: float = DURATION,
              seed: int = 0, trajectories: Sequence[str] = TRAJECTORIES, cases: Sequence[str] = CASES,
              controllers: Sequence[str] | None = None) -> Study:
    """Run the study (``via`` ``"fmu"``: cosim over the built FMUs; ``"inprocess"``: the cores)."""
    if via not in ("fmu", "inprocess"):
        raise ValueError(f"via must be 'fmu' or 'inprocess', got {via!r}")
    labels = [c[0] for c in CONTROLLERS] if controllers is None else list(controllers)
    t0 = time.perf_counter()
    rows, runs = [], {}
    for traj in trajectories:
        for case in cases:
            for label in labels:
                if via == "fmu":
                    rr = run_fmu(traj, case, label, fmu_dir=fmu_dir, duration=duration, seed=seed)
                else:
                    rr = run_inprocess(traj, case, label, duration=duration, seed=seed)
                runs[(traj, case, label)] = rr
                rows.append(StudyRow(traj, case, label, tuple(float(v) for v in rr.rmse_pct),
                                     paper_value(traj, case, label),
                                     tuple(float(v) for v in rr.effort_rms),
                                     tuple(float(v) for v in rr.effort_peak), rr.crashed))
    return Study(rows, runs, via=via, duration=duration, wall_time=time.perf_counter() - t0)


# ----------------------------------------------------------------------------- plots
def plot_study(study: Study, out_dir: Path | str) -> list[Path]:
    """PNG plots: per trajectory and case the 3-D paths of every controller, and their inputs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    trajs = sorted({k[0] for k in study.runs}, key=TRAJECTORIES.index)
    cases = sorted({k[1] for k in study.runs}, key=CASES.index)
    labels = [c[0] for c in CONTROLLERS if any(k[2] == c[0] for k in study.runs)]
    for traj in trajs:
        fig = plt.figure(figsize=(6 * len(cases), 5.5))
        for j, case in enumerate(cases):
            ax = fig.add_subplot(1, len(cases), j + 1, projection="3d")
            first = study.runs[(traj, case, labels[0])]
            ax.plot(first.ref[:, 0], first.ref[:, 1], first.ref[:, 2], "k--", lw=1.0, label="reference")
            for lab in labels:
                rr = study.runs[(traj, case, lab)]
                ax.plot(rr.x[:, 0], rr.x[:, 1], rr.x[:, 2], lw=1.0,
                        label=lab + (" (crash)" if rr.crashed else ""))
            ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]"); ax.set_zlabel("z [m]")
            ax.set_title(f"{traj}, {case}")
            if j == 0:
                ax.legend(fontsize=7, loc="upper left")
        fig.tight_layout()
        p = out_dir / f"quad6_paths_{traj}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        files.append(p)
        for case in cases:
            fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
            for lab in labels:
                rr = study.runs[(traj, case, lab)]
                for i in range(4):
                    axes[i].plot(rr.time[:len(rr.u)], rr.u[:, i], lw=0.8, label=lab)
            for i, unit in enumerate(("N", "N m", "N m", "N m")):
                axes[i].set_ylabel(f"U{i + 1} [{unit}]")
                axes[i].grid(True, alpha=0.3)
            axes[0].legend(fontsize=7, ncol=3)
            axes[-1].set_xlabel("t [s]")
            axes[0].set_title(f"control inputs, {traj}, {case}")
            fig.tight_layout()
            p = out_dir / f"quad6_inputs_{traj}_{case.replace('+', '_')}.png"
            fig.savefig(p, dpi=110)
            plt.close(fig)
            files.append(p)
    return files


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--via", choices=("fmu", "inprocess"), default="fmu")
    ap.add_argument("--fmus", type=Path, default=ROOT / "fmus", help="folder of the built FMUs")
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "quad6_study", help="PNG and markdown folder")
    ap.add_argument("--duration", type=float, default=DURATION)
    ap.add_argument("--write-systems", type=Path, default=None, metavar="DIR",
                    help="also write systems/quad6_*.ssd into DIR")
    args = ap.parse_args(argv)
    if args.write_systems is not None:
        for p in write_systems(args.write_systems, args.fmus):
            print(f"wrote {p}")
    study = run_study(via=args.via, fmu_dir=args.fmus, duration=args.duration)
    md = study.markdown()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "quad6_table.md").write_text(md + "\n", encoding="utf-8")
    files = plot_study(study, args.out)
    print(md)
    print(f"\n({len(study.rows)} runs via {study.via} in {study.wall_time:.1f} s; plots: "
          f"{', '.join(str(f) for f in files)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
