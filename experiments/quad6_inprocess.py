"""Islam et al.'s 6-DOF study in process: the conditions, the closed loop on the pure cores, its metrics.

The controller cores (:class:`~controller_fmu.quad6.Quad6LQR`,
:class:`~controller_fmu.quad6.Quad6LQG`, the sample and hold
:class:`~controller_fmu.quad6.SampledController`) live in :mod:`controller_fmu.quad6`;
the plant core in :mod:`plant_model.quadrotor6dof`.  This module runs them together
with the FMU loop's semantics (:func:`simulate`), so the study through the FMUs
(:mod:`experiments.quad6_study`, ``via="fmu"``) equals it to rounding; it is the
6-DOF counterpart of :mod:`experiments.inprocess` (the testbed loop).

Usage (manual study, prints the table)::

    python -m experiments.quad6_inprocess
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from controller_fmu.quad6 import (ISLAM_R_DIAG, MAIN_READING, Quad6LQG, Quad6LQR, SampledController,
                                  design_quad6_lqg, design_quad6_lqr, input_weight_to_moments,
                                  reading_options)
from plant_model import quadrotor6dof as qp
from signals.trajectory import Trajectory


@dataclass(frozen=True)
class StudyCase:
    """One uncertainty condition.

    Attributes
    ----------
    name : str
    disturbance : tuple of 4 floats
        Constant additive input disturbance on ``[U1, U2, U3, U4]`` [N, N m, N m, N m].
    noise_std : tuple of 12 floats
        Measurement-noise std per state.
    """

    name: str
    disturbance: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    noise_std: tuple[float, ...] = (0.0,) * 12


def islam_cases(params: qp.QuadrotorParams | None = None, *, disturbance_scale: float = 0.01,
                noise_std_position: float = 0.01) -> dict[str, StudyCase]:
    """The three conditions of Tables 5-6.

    Islam: disturbance ``[4; 4; 4; 4]`` at the control input, noise ``[1, 1, 1]`` along
    X, Y, Z.  Taken literally (4 N m on ``Jx = 7.5e-3`` is 530 rad/s^2; 1 m noise on a
    1 m circle) no controller survives, so they are read as *shapes* with a scale:
    the disturbance is ``disturbance_scale * 4`` in the paper's input units
    ``[u1 N, u2 N, u3 N, u4 N m]``, mapped to moments (``U2 = l u2``, ``U3 = l u3``);
    the noise is white Gaussian with std ``noise_std_position * [1, 1, 1]`` m on the
    measured x, y, z (other states clean).
    """
    P = params if params is not None else qp.QuadrotorParams()
    d = disturbance_scale * 4.0 * np.array([1.0, P.l, P.l, 1.0])
    n = np.zeros(12)
    n[[qp.IX, qp.IY, qp.IZ]] = noise_std_position
    return {
        "clean": StudyCase("clean"),
        "disturbance": StudyCase("disturbance", tuple(d.tolist())),
        "disturbance+noise": StudyCase("disturbance+noise", tuple(d.tolist()), tuple(n.tolist())),
    }


@dataclass
class RunResult:
    """One closed-loop run.

    Attributes
    ----------
    time : ndarray (N+1,)
    x : ndarray (N+1, 12)
        True plant state.
    u : ndarray (N, 4)
        Commanded inputs (held over each sample).
    ref : ndarray (N+1, 4)
    rmse_pct : ndarray (3,)
        RMSE of x, y, z in percent of :meth:`Trajectory.scales`.
    rmse_psi : float
        RMSE of psi [rad].
    effort_rms : ndarray (4,)
        RMS of ``u - u_ss`` per channel.
    effort_peak : ndarray (4,)
        Peak ``|u - u_ss|`` per channel.
    crashed : str or None
        The crash message if the plant left its envelope (the run stops there).
    effort_weighted_rms, effort_weighted_peak : float
        RMS and peak over the run of ``sqrt(du' R du)``, ``du = u - u_ss``, with Islam's
        Table 2 input weight ``R`` in moment units (:func:`effort_weight`): one number
        per run that adds thrust [N] and moments [N m] the way the paper's cost does.
    """

    time: np.ndarray
    x: np.ndarray
    u: np.ndarray
    ref: np.ndarray
    rmse_pct: np.ndarray
    rmse_psi: float
    effort_rms: np.ndarray
    effort_peak: np.ndarray
    crashed: str | None = None
    effort_weighted_rms: float = 0.0
    effort_weighted_peak: float = 0.0


def effort_weight(params: qp.QuadrotorParams | None = None) -> np.ndarray:
    """Diagonal of the scalar effort's weight: Table 2's ``R`` mapped to ``[U1..U4]``."""
    P = params if params is not None else qp.QuadrotorParams()
    return np.diag(input_weight_to_moments(ISLAM_R_DIAG, P)).copy()


CONTROLLERS = ("LQR", "LQG-1DOF", "LQG-2DOF")


def make_controller(kind: str, params: qp.QuadrotorParams | None = None, *, Ts: float = 0.01,
                    feedforward: bool = True, reading: str = MAIN_READING, **lqg_options: Any):
    """``"LQR"``, ``"LQG-1DOF"`` or ``"LQG-2DOF"`` with Islam's weights.

    ``reading`` (:data:`controller_fmu.quad6.LQG_READINGS`, default
    :data:`~controller_fmu.quad6.MAIN_READING`) gives the LQG's options
    (:func:`~controller_fmu.quad6.reading_options`); ``lqg_options`` override them and go
    to :func:`~controller_fmu.quad6.design_quad6_lqg`.  Both are ignored for the LQR.
    """
    if kind == "LQR":
        return Quad6LQR(design_quad6_lqr(params, Ts=Ts), feedforward)
    if kind in ("LQG-1DOF", "LQG-2DOF"):
        dof = 1 if kind == "LQG-1DOF" else 2
        opts = {**reading_options(reading, dof), **lqg_options}
        return Quad6LQG(design_quad6_lqg(params, dof=dof, Ts=Ts, **opts), feedforward)
    raise ValueError(f"unknown controller kind {kind!r}; expected one of {CONTROLLERS}")


def simulate(controller, trajectory: Trajectory, case: StudyCase, duration: float, *,
             params: qp.QuadrotorParams | None = None, Ts: float = 0.01, seed: int = 0,
             substeps: int = qp.DEFAULT_SUBSTEPS, settle: float = 0.0,
             step: float | None = None) -> RunResult:
    """Closed loop plant + controller, in process, with the FMU loop's exact semantics.

    This is what the master does with ``trajectory -> controller <-> plant`` under
    Gauss-Seidel with the plant stepped first (systems/quad6_*.ssd), so FMU runs
    equal it to rounding:

    * the craft starts hovering at rest at the trajectory's first point; the plant
      publishes its first measurement at ``t0`` (first noise draw);
    * the controller's held output starts at hover trim ``u_ss``; at the first
      sample it starts bumplessly (:meth:`~controller_fmu.quad6.Quad6LQG.bumpless_start`);
    * macro step ``t_k -> t_k+1`` (``step``, default ``Ts``): the plant integrates
      with ``u + d`` held and measures ``y(t_k+1)``; the trajectory gives
      ``r(t_k+1)``; the controller (:class:`SampledController`, sample time ``Ts``)
      samples both and holds ``u`` over the next step.

    ``settle`` [s] excludes an initial interval from the RMSE (default 0).
    """
    P = params if params is not None else qp.QuadrotorParams()
    h = Ts if step is None else float(step)
    n = int(round(duration / h))
    dist = np.asarray(case.disturbance, dtype=float)
    r0 = np.asarray(trajectory.reference(0.0), dtype=float)
    plant = qp.QuadrotorPlant(P, qp.hover_state(r0[0], r0[1], r0[2], r0[3]),
                              noise_std=np.asarray(case.noise_std), seed=seed, substeps=substeps)
    sampled = SampledController(controller, Ts, P.u_hover)
    X = np.empty((n + 1, 12)); U = np.empty((n, 4)); Rf = np.empty((n + 1, 4))
    T = h * np.arange(n + 1)
    X[0], Rf[0] = plant.x, r0
    u = sampled.u
    crashed = None
    k_end = n
    for k in range(n):
        U[k] = u
        try:
            y = plant.step(u, dist, h, t=T[k])
        except qp.QuadrotorCrash as exc:
            crashed = str(exc)
            k_end = k
            break
        X[k + 1] = plant.x
        r = np.asarray(trajectory.reference(T[k + 1]), dtype=float)
        Rf[k + 1] = r
        u = sampled.sample(T[k], y, r)
    if crashed is not None:
        X, U, Rf, T = X[:k_end + 1], U[:k_end + 1], Rf[:k_end + 1], T[:k_end + 1]
    return run_result(T, X, U, Rf, trajectory, P, settle=settle, crashed=crashed)


def run_result(T: np.ndarray, X: np.ndarray, U: np.ndarray, Rf: np.ndarray, trajectory: Trajectory,
               params: qp.QuadrotorParams | None = None, *, settle: float = 0.0,
               crashed: str | None = None) -> RunResult:
    """Metrics of one run (docs/design.md section 6) from its time series.

    ``T (N+1,)``, true states ``X (N+1, 12)``, held commands ``U (N, 4)`` (``U[k]`` over
    ``[T[k], T[k+1]]``), references ``Rf (N+1, 4)``.  RMSE of x, y, z in percent of
    :meth:`Trajectory.scales` over ``T >= settle``; effort as RMS and peak of ``U - u_ss``
    per channel, and of ``sqrt(du' R du)`` (:func:`effort_weight`).
    """
    P = params if params is not None else qp.QuadrotorParams()
    mask = T >= settle
    err = X[mask][:, [qp.IX, qp.IY, qp.IZ]] - Rf[mask][:, :3]
    rmse = np.sqrt(np.mean(err ** 2, axis=0))
    rmse_psi = float(np.sqrt(np.mean((X[mask][:, qp.IPSI] - Rf[mask][:, 3]) ** 2)))
    du = U - P.u_hover
    w = np.sqrt(np.sum(du ** 2 * effort_weight(P), axis=1))
    scale = np.asarray(trajectory.scales(T[-1]), dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        rmse_pct = np.where(scale > 0.0, 100.0 * rmse / scale, np.nan)  # nan: no amplitude
    return RunResult(time=T, x=X, u=U, ref=Rf, rmse_pct=rmse_pct, rmse_psi=rmse_psi,
                     effort_rms=np.sqrt(np.mean(du ** 2, axis=0)) if len(du) else np.zeros(4),
                     effort_peak=np.max(np.abs(du), axis=0) if len(du) else np.zeros(4),
                     crashed=crashed,
                     effort_weighted_rms=float(np.sqrt(np.mean(w ** 2))) if len(w) else 0.0,
                     effort_weighted_peak=float(np.max(w)) if len(w) else 0.0)


@dataclass
class StudyResult:
    """All runs, keyed ``(trajectory kind, case name, controller kind)``."""

    runs: dict[tuple[str, str, str], RunResult] = field(default_factory=dict)

    def table(self) -> str:
        """Plain-text table of RMSE [%] (x, y, z) and RMS effort per run."""
        lines = [f"{'trajectory':9s} {'case':18s} {'controller':9s} "
                 f"{'x%':>6s} {'y%':>6s} {'z%':>6s} {'psi[rad]':>9s} "
                 f"{'dU1rms':>7s} {'dU2rms':>8s} {'dU3rms':>8s} {'dU4rms':>8s} "
                 f"{'dU1pk':>7s} {'dU2pk':>7s} {'dU3pk':>7s} {'dU4pk':>7s}"]
        for (tk, cn, ck), rr in self.runs.items():
            e, p = rr.effort_rms, rr.effort_peak
            tail = "" if rr.crashed is None else f"  CRASH: {rr.crashed}"
            lines.append(f"{tk:9s} {cn:18s} {ck:9s} {rr.rmse_pct[0]:6.2f} {rr.rmse_pct[1]:6.2f} "
                         f"{rr.rmse_pct[2]:6.2f} {rr.rmse_psi:9.2e} {e[0]:7.3f} {e[1]:8.4f} "
                         f"{e[2]:8.4f} {e[3]:8.4f} {p[0]:7.3f} {p[1]:7.4f} {p[2]:7.4f} "
                         f"{p[3]:7.4f}{tail}")
        return "\n".join(lines)


def run_study(duration: float = 40.0, *, trajectories: Sequence[Trajectory] | None = None,
              cases: dict[str, StudyCase] | None = None,
              controllers: Sequence[str] = CONTROLLERS,
              params: qp.QuadrotorParams | None = None, Ts: float = 0.01, seed: int = 0,
              lqg_options: dict[str, Any] | None = None, settle: float = 0.0,
              feedforward: bool = True, reading: str = MAIN_READING) -> StudyResult:
    """Islam's study: {circle, helix} x {clean, disturbance, disturbance+noise} x controllers.

    Every run uses the same noise seed, so the controllers see the same noise draws.
    The LQGs use ``reading`` (:data:`controller_fmu.quad6.LQG_READINGS`), overridden by
    ``lqg_options``.
    """
    P = params if params is not None else qp.QuadrotorParams()
    trajs = trajectories if trajectories is not None else (Trajectory("circle"), Trajectory("helix"))
    cs = cases if cases is not None else islam_cases(P)
    out = StudyResult()
    for tr in trajs:
        for cname, case in cs.items():
            for ck in controllers:
                ctrl = make_controller(ck, P, Ts=Ts, feedforward=feedforward, reading=reading,
                                       **((lqg_options or {}) if ck != "LQR" else {}))
                out.runs[(tr.kind, cname, ck)] = simulate(ctrl, tr, case, duration, params=P,
                                                          Ts=Ts, seed=seed, settle=settle)
    return out


if __name__ == "__main__":  # pragma: no cover - manual study
    t0 = _time.perf_counter()
    res = run_study()
    print(res.table())
    print(f"({_time.perf_counter() - t0:.1f} s)")
