"""Islam et al.'s 6-DOF tracking study through the FMUs: systems, runs, table, plots.

{circle, helix} x {clean, disturbance, disturbance+noise} x {LQR, 1-DOF LQG,
2-DOF LQG} (the main configuration: the LQGs under :data:`controller_fmu.quad6.MAIN_READING`,
``"state_reference"``), plus the other readings of :data:`controller_fmu.quad6.LQG_READINGS`
as extra rows (``"LQG-2DOF matlab"``: MATLAB ``lqg(..., '2dof')``; ``"... matlab_qxu_neg"``:
the same with QXU = 1e-5 I).  Each case is the
system ``trajectory -> controller <-> plant`` of ``Trajectory.fmu``,
``Quad6LQR.fmu``/``Quad6LQG.fmu`` and ``Quadrotor6DOF.fmu`` connected by name,
Gauss-Seidel at 0.01 s (``systems/quad6_*.ssd``).  The same cases run in process
(:func:`experiments.quad6_inprocess.simulate`) give the same numbers to rounding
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
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from controller_fmu import quad6 as q6
from experiments import quad6_inprocess as q6run
from plant_model import quadrotor6dof as qp
from signals.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[1]
TRAJECTORIES = ("circle", "helix")
CASES = ("clean", "disturbance", "disturbance+noise")
#: (label, controller kind, reading of :data:`controller_fmu.quad6.LQG_READINGS` or None
#: for the LQR).  The first three are the main configuration (Islam's three controllers).
CONTROLLERS: tuple[tuple[str, str, str | None], ...] = (
    ("LQR", "LQR", None),
    ("LQG-1DOF", "LQG-1DOF", q6.MAIN_READING),
    ("LQG-2DOF", "LQG-2DOF", q6.MAIN_READING),
    ("LQG-2DOF matlab", "LQG-2DOF", "matlab"),
    ("LQG-1DOF matlab_qxu_neg", "LQG-1DOF", "matlab_qxu_neg"),
    ("LQG-2DOF matlab_qxu_neg", "LQG-2DOF", "matlab_qxu_neg"),
)
MAIN_LABELS = ("LQR", "LQG-1DOF", "LQG-2DOF")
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
    """Islam's (x, y, z) for a row of our table (the reading suffix is dropped: every
    reading of the 2-DOF LQG is compared with the paper's 2-DOF row)."""
    return PAPER.get((traj, case, label.split()[0]))


# ----------------------------------------------------------------------------- systems
def quad6_system(traj: str, case_name: str, label: str, *, fmu_dir: Path | str = ROOT / "fmus",
                 duration: float = DURATION, seed: int = 0, cases: dict[str, q6run.StudyCase] | None = None,
                 relative_to: Path | None = None):
    """The :class:`cosim.System` of one study case (components connected by name).

    Components in file order ``trajectory, plant, controller``: the plant-controller
    cycle (no feedthrough either way) is broken at the plant, so the plant steps
    first, as :func:`experiments.quad6_inprocess.simulate` assumes.  The disturbance is
    set as start values of the plant's unconnected inputs ``dU1..dU4``; the noise
    as the plant's ``noise_pos`` (Islam's noise is on x, y, z only).  The LQG's
    ``dof`` and ``reading`` are parameters of ``Quad6LQG.fmu``.
    """
    from cosim import Component, Connection, System

    kinds = {lab: (kind, reading) for lab, kind, reading in CONTROLLERS}
    if label not in kinds:
        raise ValueError(f"unknown controller {label!r}; expected one of {sorted(kinds)}")
    kind, reading = kinds[label]
    cs = cases if cases is not None else q6run.islam_cases()
    case = cs[case_name]
    tr = Trajectory(traj)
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
    from signals.numeric import numeric_form

    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    out = []
    for traj in TRAJECTORIES:
        for case in CASES:
            for label, _, _ in CONTROLLERS:
                s = numeric_form(quad6_system(traj, case, label, fmu_dir=Path(fmu_dir).resolve()))
                out.append(write_ssd(s, dest / f"{s.name}.ssd"))  # no String parameter: any host sets them
    return out


# ----------------------------------------------------------------------------- runs
def run_fmu(traj: str, case_name: str, label: str, *, fmu_dir: Path | str = ROOT / "fmus",
            duration: float = DURATION, seed: int = 0,
            cases: dict[str, q6run.StudyCase] | None = None, interface: dict | None = None) -> q6run.RunResult:
    """One case through the FMUs with :func:`cosim.simulate`; a crash ends the run early.

    ``interface`` as :func:`cosim.simulate` (``{"plant": "me"}``: the plant as Model Exchange)."""
    import cosim

    system = quad6_system(traj, case_name, label, fmu_dir=fmu_dir, duration=duration, seed=seed, cases=cases)
    crashed = None
    try:
        with warnings.catch_warnings():
            # the disturbance is the plant's unconnected dU1..dU4 inputs, bound on purpose
            warnings.simplefilter("ignore", getattr(cosim, "UnconnectedInputWarning", UserWarning))
            res = cosim.simulate(system, interface=interface)
    except cosim.FmuCallError as err:
        if err.result is None:
            raise
        res, crashed = err.result, str(err)
    if crashed is None and res.termination is not None:
        # the Model Exchange plant ends the run at the crash's state event (terminateSimulation)
        # where the Co-Simulation one fails the step: a crash either way
        crashed = res.termination.message
    T = np.asarray(res.time)
    X = np.column_stack([res["plant." + n] for n in qp.STATE_NAMES])
    Rf = np.column_stack([res["trajectory." + n] for n in q6.REF_NAMES])
    U = np.column_stack([res[f"controller.U{i}"] for i in range(1, 5)])[:-1]
    return q6run.run_result(T, X, U, Rf, Trajectory(traj), crashed=crashed)


def run_inprocess(traj: str, case_name: str, label: str, *, duration: float = DURATION, seed: int = 0,
                  cases: dict[str, q6run.StudyCase] | None = None) -> q6run.RunResult:
    """One case on the pure cores (:func:`experiments.quad6_inprocess.simulate`)."""
    kinds = {lab: (kind, reading) for lab, kind, reading in CONTROLLERS}
    kind, reading = kinds[label]
    cs = cases if cases is not None else q6run.islam_cases()
    ctrl = q6run.make_controller(kind, reading=reading or q6.MAIN_READING)
    return q6run.simulate(ctrl, Trajectory(traj), cs[case_name], duration, Ts=STEP, seed=seed)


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
    effort_weighted_rms: float = float("nan")
    effort_weighted_peak: float = float("nan")
    rmse_psi: float = float("nan")
    end_time: float = float("nan")


@dataclass
class Study:
    """The study as data: rows plus the runs (time series) they came from."""

    rows: list[StudyRow]
    runs: dict[tuple[str, str, str], q6run.RunResult] = field(default_factory=dict, repr=False)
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
              controllers: Sequence[str] | None = None, interface: dict | None = None) -> Study:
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
                    rr = run_fmu(traj, case, label, fmu_dir=fmu_dir, duration=duration, seed=seed,
                                 interface=interface)
                else:
                    rr = run_inprocess(traj, case, label, duration=duration, seed=seed)
                runs[(traj, case, label)] = rr
                rows.append(StudyRow(traj, case, label, tuple(float(v) for v in rr.rmse_pct),
                                     paper_value(traj, case, label),
                                     tuple(float(v) for v in rr.effort_rms),
                                     tuple(float(v) for v in rr.effort_peak), rr.crashed,
                                     rr.effort_weighted_rms, rr.effort_weighted_peak, rr.rmse_psi,
                                     float(rr.time[-1])))
    return Study(rows, runs, via=via, duration=duration, wall_time=time.perf_counter() - t0)


# ----------------------------------------------------------------------------- plots
def plot_study(study: Study, out_dir: Path | str, labels: Sequence[str] | None = None,
               input_cases: Sequence[str] | None = None) -> list[Path]:
    """PNG plots: per trajectory and case the 3-D paths of the controllers, and their inputs.

    ``labels``: the controllers to draw (default every one in the study);
    ``input_cases``: the cases with an inputs plot (default every one).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    trajs = sorted({k[0] for k in study.runs}, key=TRAJECTORIES.index)
    cases = sorted({k[1] for k in study.runs}, key=CASES.index)
    want = None if labels is None else set(labels)
    labels = [c[0] for c in CONTROLLERS if any(k[2] == c[0] for k in study.runs)
              and (want is None or c[0] in want)]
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
            if input_cases is not None and case not in input_cases:
                continue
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


# ----------------------------------------------------------------------------- report
QUAD6_FMUS = ("Trajectory", "Quadrotor6DOF", "Quad6LQR", "Quad6LQG")
AXES_XYZ = ("x", "y", "z")
#: controllers drawn in the report's figures (the main three and the MATLAB reading)
FIGURE_LABELS = ("LQR", "LQG-1DOF", "LQG-2DOF", "LQG-2DOF matlab")
FIGURE_INPUT_CASES = ("clean", "disturbance+noise")


class MissingFmuError(FileNotFoundError):
    """An FMU the study needs is not in the FMU folder."""


def _num(v: Any) -> float | None:
    """A finite float, or None (JSON has no NaN)."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _crash_text(msg: str | None) -> str | None:
    """The plant's own crash message (first line), without the master's wrapper."""
    if msg is None:
        return None
    if "quadrotor crash" in msg:
        msg = msg[msg.index("quadrotor crash"):]
    return msg.splitlines()[0]


def _max_axis(row: StudyRow) -> float:
    return float(max(row.rmse_pct))


def study_claims(study: Study) -> dict[str, dict[str, Any]]:
    """Islam's three claims, checked on the main configuration of ``study``.

    Keys and definitions (each ``{"verdict": True/False/None, "detail": str}``; None when
    the runs needed are missing):

    * ``2dof_under_5pct``: the 2-DOF LQG (main reading) runs every trajectory under
      disturbance + noise without a crash and with RMSE < 5 % on x, y and z;
    * ``lqr_worst_with_disturbance``: under the input disturbance (without noise) the
      LQR has the largest error (largest axis RMSE) of the three controllers, on both
      trajectories;
    * ``effort_order``: in every trajectory and condition the 1-DOF LQG has the largest
      and the 2-DOF LQG the smallest control effort of the three (effort: RMS of
      ``sqrt(du' R du)``, ``R`` Table 2's input weight, :func:`experiments.quad6_inprocess.effort_weight`).
    """
    have = {(r.trajectory, r.case, r.controller): r for r in study.rows}
    trajs = [t for t in TRAJECTORIES if any(k[0] == t for k in have)]
    out: dict[str, dict[str, Any]] = {}

    # 2-DOF under 5 %
    rows = [have.get((t, "disturbance+noise", "LQG-2DOF")) for t in trajs]
    if not trajs or None in rows:
        out["2dof_under_5pct"] = {"verdict": None, "detail": "2-DOF LQG disturbance+noise runs missing"}
    else:
        ok = all(r.crashed is None and _max_axis(r) < 5.0 for r in rows)
        parts = [f"{r.trajectory} x/y/z {'/'.join(f'{v:.2f}' for v in r.rmse_pct)} %"
                 + (" (crash)" if r.crashed else "") for r in rows]
        other = [have.get((t, "disturbance+noise", "LQG-2DOF matlab")) for t in trajs]
        tail = ""
        if None not in other:
            tail = ("; MATLAB lqg 2dof reading: max " + ", ".join(f"{_max_axis(r):.1f} %" for r in other))
        out["2dof_under_5pct"] = {"verdict": ok, "detail": (f"2-DOF LQG ({q6.MAIN_READING}), disturbance + "
                                                            f"noise: " + "; ".join(parts) + tail)}

    # LQR worst with disturbance
    need = [(t, c, k) for t in trajs for c in ("clean", "disturbance") for k in MAIN_LABELS]
    if not trajs or any(k not in have for k in need):
        out["lqr_worst_with_disturbance"] = {"verdict": None, "detail": "clean/disturbance runs missing"}
    else:
        ok, parts = True, []
        for t in trajs:
            m = {k: _max_axis(have[(t, "disturbance", k)]) for k in MAIN_LABELS}
            g = {k: m[k] - _max_axis(have[(t, "clean", k)]) for k in MAIN_LABELS}
            ok &= m["LQR"] >= max(m.values())
            parts.append(f"{t}: max-axis RMSE under disturbance " +
                         ", ".join(f"{k} {m[k]:.2f} %" for k in MAIN_LABELS) +
                         " (rise from clean " + ", ".join(f"{g[k]:+.2f}" for k in MAIN_LABELS) + ")")
        out["lqr_worst_with_disturbance"] = {"verdict": bool(ok), "detail": "; ".join(parts)}

    # effort order
    need = [(t, c, k) for t in trajs for c in CASES for k in MAIN_LABELS]
    if not trajs or any(k not in have for k in need):
        out["effort_order"] = {"verdict": None, "detail": "runs missing"}
    else:
        n_one = n_two = n = 0
        for t in trajs:
            for c in CASES:
                e = {k: have[(t, c, k)].effort_weighted_rms for k in MAIN_LABELS}
                n += 1
                n_one += e["LQG-1DOF"] >= max(e.values())
                n_two += e["LQG-2DOF"] <= min(e.values())
        ex = {k: have[(trajs[0], "clean", k)].effort_weighted_rms for k in MAIN_LABELS}
        exn = {k: have[(trajs[0], "disturbance+noise", k)].effort_weighted_rms for k in MAIN_LABELS}
        out["effort_order"] = {"verdict": bool(n_one == n and n_two == n), "detail": (
            f"RMS of sqrt(du' R du): 1-DOF LQG the largest in {n_one}/{n}, 2-DOF LQG the smallest in "
            f"{n_two}/{n} trajectory x condition cases; {trajs[0]} clean " +
            ", ".join(f"{k} {v:.4f}" for k, v in ex.items()) + f"; {trajs[0]} disturbance+noise " +
            ", ".join(f"{k} {v:.4f}" for k, v in exn.items()))}
    return out


def study_results(study: Study, cases: dict[str, q6run.StudyCase] | None = None) -> dict[str, Any]:
    """Every number of ``study`` as a JSON-able dict (no NaN: None), with the claims."""
    cs = cases if cases is not None else q6run.islam_cases()
    runs: dict[str, Any] = {}
    for r in study.rows:
        runs.setdefault(r.trajectory, {}).setdefault(r.case, {})[r.controller] = {
            "rmse_pct": {a: _num(v) for a, v in zip(AXES_XYZ, r.rmse_pct)},
            "paper_pct": None if r.paper_pct is None else {a: float(v) for a, v in zip(AXES_XYZ, r.paper_pct)},
            "rmse_psi_rad": _num(r.rmse_psi),
            "effort_rms": {f"dU{i + 1}": _num(v) for i, v in enumerate(r.effort_rms)},
            "effort_peak": {f"dU{i + 1}": _num(v) for i, v in enumerate(r.effort_peak)},
            "effort_weighted_rms": _num(r.effort_weighted_rms),
            "effort_weighted_peak": _num(r.effort_weighted_peak),
            "crashed": r.crashed is not None,
            "crash": _crash_text(r.crashed),
            "end_time_s": _num(r.end_time),
        }
    trajs = {t: {k: (float(v) if isinstance(v, (int, float)) else v)
                 for k, v in vars(Trajectory(t)).items()} for t in TRAJECTORIES}
    return {
        "via": study.via,
        "duration_s": float(study.duration),
        "step_s": STEP,
        "seed": 0,
        "main_reading": q6.MAIN_READING,
        "readings": {k: {kk: (float(vv) if isinstance(vv, float) else vv) for kk, vv in v.items()}
                     for k, v in q6.LQG_READINGS.items()},
        "controllers": {lab: {"kind": kind, "reading": reading} for lab, kind, reading in CONTROLLERS},
        "conditions": {name: {"disturbance": [float(v) for v in c.disturbance],
                              "noise_std": [float(v) for v in c.noise_std]} for name, c in cs.items()},
        "trajectories": trajs,
        "effort_weight": [float(v) for v in q6run.effort_weight()],
        "runs": runs,
        "claims": study_claims(study),
    }


def _cell(row: StudyRow, i: int) -> Any:
    if row.crashed is not None:
        return f"crash {row.end_time:.2f} s"
    return _num(row.rmse_pct[i])


def report_section(out_dir: Path, progress: Any = None, *, fmu_dir: Path | str | None = None,
                   duration: float = DURATION, interface: dict | None = None):
    """The 6-DOF study for the main report: ``(Section, results dict)``.

    Runs every case through the FMUs in ``fmu_dir`` (default ``ROOT/"fmus"``) with the
    cosim master, writes the figures under ``out_dir/"figures"`` and returns the
    section (tables: RMSE ours | paper, control effort, claims; figures: 3-D paths and
    inputs) and every number as a JSON-able dict (:func:`study_results`).  Deterministic:
    seeded noise, no time stamps.  ``progress`` is accepted for the caller's protocol
    and not used.
    """
    from experiments.report import Section, Table

    fmu_dir = Path(fmu_dir) if fmu_dir is not None else ROOT / "fmus"
    missing = [n for n in QUAD6_FMUS if not (fmu_dir / f"{n}.fmu").is_file()]
    if missing:
        raise MissingFmuError(f"6-DOF study: {', '.join(m + '.fmu' for m in missing)} not found in {fmu_dir}; "
                              f"build them with: python build_fmus.py")
    out_dir = Path(out_dir)
    study = run_study(via="fmu", fmu_dir=fmu_dir, duration=duration, interface=interface)
    res = study_results(study)
    fig_dir = out_dir / "figures"
    files = plot_study(study, fig_dir, labels=FIGURE_LABELS, input_cases=FIGURE_INPUT_CASES)

    # RMSE table: ours | paper per axis
    rows = []
    for r in study.rows:
        p = r.paper_pct
        rows.append([r.trajectory, r.case, r.controller]
                    + [v for i in range(3) for v in (_cell(r, i), None if p is None else float(p[i]))]
                    + [None if r.crashed else _num(r.rmse_psi)])
    header = ["trajectory", "case", "controller"] + [f"{a} {w}" for a in AXES_XYZ for w in ("ours", "paper")] \
        + ["psi RMSE [rad]"]
    t_rmse = Table("Tracking RMSE [% of the trajectory's amplitude], ours beside Islam's Tables 5-6",
                   header, rows, note=(
                       "Islam's numbers are our reading of the garbled Tables 5-6 (module docstring); the paper "
                       "has one 2-DOF row, shown beside every reading of ours. 'crash t s': the craft overturned "
                       "(tilt > 80 deg) at t, the run ended there."))
    erows = []
    for r in study.rows:
        erows.append([r.trajectory, r.case, r.controller] + [_num(v) for v in r.effort_rms]
                     + [_num(r.effort_peak[1]), _num(r.effort_weighted_rms), _num(r.effort_weighted_peak)]
                     + (["crash"] if r.crashed else [""]))
    t_eff = Table("Control effort (commands minus hover trim, du = u - u_ss)",
                  ["trajectory", "case", "controller", "RMS dU1 [N]", "RMS dU2 [N m]", "RMS dU3 [N m]",
                   "RMS dU4 [N m]", "peak |dU2| [N m]", "RMS sqrt(du' R du)", "peak sqrt(du' R du)", ""],
                  erows, note=("R = Table 2's input weight diag(1, 0.1, 0.1, 0.1) in the paper's units "
                               "[u1 N, u2 N, u3 N, u4 N m], i.e. diag(1, 0.1/l^2, 0.1/l^2, 0.1) on "
                               "[U1 N, U2 N m, U3 N m, U4 N m]: the scalar effort adds the channels as the "
                               "paper's cost does. Under the disturbance every integrating controller must "
                               "supply the same constant counter-input, which dominates the RMS."))
    cl = res["claims"]
    names = {"2dof_under_5pct": "2-DOF LQG < 5 % RMSE on every axis with disturbance and noise",
             "lqr_worst_with_disturbance": "the LQR cannot reject the disturbance (largest error under it)",
             "effort_order": "1-DOF LQG: remarkably high effort; 2-DOF LQG: the least"}
    t_cl = Table("Islam's claims on our run (main configuration)", ["claim", "verdict", "numbers"],
                 [[names[k], {True: "supported", False: "not supported", None: "not evaluated"}[v["verdict"]],
                   v["detail"]] for k, v in cl.items()])
    paras = _report_paragraphs(study, res)
    figures = []
    for f in files:
        rel = str(f.relative_to(out_dir))
        if f.name.startswith("quad6_paths_"):
            traj = f.stem.split("_")[-1]
            cap = f"3-D paths, {traj}: reference and {', '.join(FIGURE_LABELS)} in each condition"
        else:
            traj, case = next((t, c) for t in TRAJECTORIES for c in CASES
                              if f.stem == f"quad6_inputs_{t}_{c.replace('+', '_')}")
            cap = f"control inputs U1..U4, {traj}, {case}: {', '.join(FIGURE_LABELS)}"
        figures.append((rel, cap))
    sec = Section("6-DOF quadrotor: Islam et al.'s LQR / 1-DOF LQG / 2-DOF LQG tracking study",
                  paragraphs=paras, tables=[t_rmse, t_eff, t_cl], figures=figures)
    return sec, res


def _report_paragraphs(study: Study, res: dict[str, Any]) -> list[str]:
    """The section's text: conditions, weights and readings, results, why ours disagree."""
    def mx(t, c, k):
        try:
            r = study.row(t, c, k)
        except KeyError:
            return float("nan")
        return _max_axis(r)

    return _setup_paragraphs(study) + [_results_paragraph(study, mx), _disagreement_paragraph(study, mx)]


def _setup_paragraphs(study: Study) -> list[str]:
    """Conditions (trajectories, disturbance, noise) and weights / readings of the controllers."""
    cs = q6run.islam_cases()
    d = cs["disturbance"].disturbance
    tr = Trajectory("helix")
    return [
        (f"Conditions: every case is the system Trajectory.fmu -> Quad6LQR/Quad6LQG.fmu <-> Quadrotor6DOF.fmu "
         f"(systems/quad6_*.ssd), Gauss-Seidel at {STEP} s through the cosim master, {study.duration:g} s "
         f"(two revolutions), controllers sampled at Ts = 0.01 s. Trajectories: circle and helix of radius "
         f"{tr.radius:g} m, period {tr.period:g} s, starting at z = {tr.z0:g} m; the helix climbs "
         f"{tr.climb_rate:g} m/s. RMSE in percent of each axis' amplitude (radius for x, y; the final "
         f"altitude for z). Disturbance: Islam's [4; 4; 4; 4] at the control input taken as a shape with "
         f"scale 0.01 (the paper's values literally - 4 N m on a 7.5e-3 kg m^2 roll inertia - overturn every "
         f"controller), constant, i.e. dU1 = {d[0]:g} N, dU2 = dU3 = {d[1]:g} N m (l times 0.04 N), "
         f"dU4 = {d[3]:g} N m. Noise: Islam's [1, 1, 1] along X, Y, Z as white Gaussian noise of "
         f"{cs['disturbance+noise'].noise_std[0] * 100:g} cm std on the measured x, y, z (seed 0; 1 m "
         f"noise on a 1 m circle is not a tracking problem). Both scales are our choice; the paper does "
         f"not fix them."),
        ("Weights: Islam's Table 2 for the LQR (Q = diag(10, 20, 80, 5, 5, 15, 10, 20, 100, 8, 5, 1), "
         "R = diag(1, 0.1, 0.1, 0.1)); Tables 3-4 for the LQGs: QWV = blkdiag(5 I, I), QXU = QI = 1e5 I "
         "(integrators on x, y, z, psi; with equal exponents only the ratio QXU : QI = 1 matters), read as "
         "continuous-time weights and sampled at Ts. Readings of the LQG (parameter 'reading' of "
         "Quad6LQG.fmu): 'state_reference' (main; the Kalman filter estimates the state from u and y only, "
         "the regulator acts on x_hat - x_ref with x_ref the reference positions and heading with their "
         "differentiated velocities - what the LQR uses too - plus integral action on r - y: Islam's "
         "eq. (16)-(18), x = x_d - x_a, u = -K x + u_ss, r and y on separate paths as in their Fig. 2); "
         "'matlab' (MATLAB lqg(..., '2dof'): the reference enters only the integrators); 'matlab_qxu_neg' "
         "(the same with QXU = 1e-5 I, the minus sign the extraction drops restored). The 1-DOF LQG is fed "
         "only e = r - y (its estimator estimates the error state) and is the same under 'state_reference' "
         "and 'matlab'."),
    ]


def _results_paragraph(study: Study, mx) -> str:
    """The headline results; ``mx(traj, case, label)`` the largest axis RMSE of a row."""
    two = [mx(t, "disturbance+noise", "LQG-2DOF") for t in TRAJECTORIES]
    mat = [mx(t, "clean", "LQG-2DOF matlab") for t in TRAJECTORIES]
    one_better = all(mx(t, c, "LQG-1DOF") < mx(t, c, "LQG-2DOF") for t in TRAJECTORIES for c in CASES)
    lqr_better = [c for c in CASES if all(mx(t, c, "LQR") < mx(t, c, "LQG-2DOF") for t in TRAJECTORIES)]
    neg_crash = [r.end_time for r in study.rows if r.controller == "LQG-2DOF matlab_qxu_neg" and r.crashed]
    return (
        f"Results: in the main configuration the 2-DOF LQG stays under 5 % on every axis with disturbance "
        f"and noise (largest axis {two[0]:.2f} % circle, {two[1]:.2f} % helix), as Islam claims, but it is "
        f"not the best tracker here"
        + (": the 1-DOF LQG is better in every condition" if one_better else "")
        + (f", the LQR better under {' and '.join(lqr_better)}" if lqr_better else "")
        + ", and the paper's sub-1 % and 0.0 % 2-DOF entries are not reached. The MATLAB reading of the "
        f"2-DOF LQG is stable but follows the moving reference only through its integrators, so it lags "
        f"the circle by {mat[0]:.0f} % (helix {mat[1]:.0f} %) even without disturbance"
        + (f"; with QXU = 1e-5 I it tracks the clean case, but the noise, fed straight into the fast "
           f"integrators, overturns it within {max(neg_crash):.1f} s" if neg_crash else "")
        + ". This is why the state-reference servo is the main reading: with Islam's weights MATLAB's "
        "structure cannot produce Islam's numbers.")


def _disagreement_paragraph(study: Study, mx) -> str:
    """Why our numbers disagree with the paper's elsewhere (disturbance scale, effort, tables)."""
    lqr_z = mx("circle", "disturbance", "LQR")
    try:
        lqr_zd = study.row("circle", "disturbance", "LQR").rmse_pct[2]
        e1 = study.row("circle", "clean", "LQG-1DOF matlab_qxu_neg").effort_weighted_rms
        e2 = study.row("circle", "clean", "LQG-2DOF matlab_qxu_neg").effort_weighted_rms
        e0 = study.row("circle", "clean", "LQG-1DOF").effort_weighted_rms
    except KeyError:
        lqr_zd = e1 = e2 = e0 = float("nan")
    return (
        "Why ours disagree elsewhere: (1) the disturbance is scaled by 0.01 (see above), so the LQR's "
        f"missing integrator costs it only a small steady offset (the paper's 9.8 % z error of the LQR "
        f"under a 4 N thrust disturbance is {lqr_zd:.2f} % here, its largest axis {lqr_z:.2f} %); the LQGs, "
        "whose weights QXU = QI = I make the loops much softer than the LQR's Table 2 weights, take "
        "seconds to wind their integrators up against the yaw moment (psi RMSE about 0.04 rad against the "
        "LQR's 0.0035 rad) and the roll/pitch moments, so their error rises more under the disturbance than "
        "the LQR's - the opposite of the paper's claim. (2) Control effort: the noise raises the LQR's "
        "effort (it feeds the noisy positions straight into its gain) while the Kalman filters remove it; "
        "with equal exponents the 1-DOF LQG shows no 'remarkably high' effort, as both LQGs start "
        "bumplessly at hover trim on the trajectory's first point, and the state-reference 2-DOF LQG has "
        "the larger first peak (the differentiated reference velocity steps at the second sample and acts "
        "through Kx directly; the 1-DOF form filters it through the estimator). Under the 'matlab_qxu_neg' "
        f"reading the 1-DOF LQG does need remarkably high effort ({e1:.3f} against {e0:.4f}, the 2-DOF "
        f"{e2:.3f}, circle clean), as the paper says, but both LQGs then overturn under the noise. "
        "(3) The paper's tables are garbled in the extraction; our reading of them is in "
        "experiments/quad6_study.py.")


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
