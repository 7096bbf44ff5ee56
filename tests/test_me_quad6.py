"""Model Exchange of the native Quadrotor6DOF (FMI 2.0 and 3.0) == its Co-Simulation.

The ME-capable FMU is the session's build of build_fmus.py (tests/conftest.py fmu_dir: the
pythonfmu twin's variables + fmu_support.me_variables + ``build_native_fmu(model_exchange=True)``),
in both FMI versions. Its ME interface is integrated by fmpy (CVode, BDF,
``relative_tolerance`` RTOL, absolute tolerance RTOL * nominal = RTOL: every nominal is 1)
and compared with its CS interface (RK4, ``substeps`` = 2 per communication step of 0.01 s)
at the communication points.

Tolerance (per state and time, derived, not tuned to pass):
    tol = SAFETY * (e_rk4 + e_cvode)
    e_rk4   the global RK4 error of the CS run, by Richardson from the substeps halved: RK4 is
            4th order, so err(h) = (x_h - x_{h/2}) * 16 / 15 (running maximum over time:
            the difference of two runs may cross zero where the error does not);
    e_cvode the global error of CVode at RTOL, from a run at RTOL / 100: err(RTOL) =
            x_RTOL - x_{RTOL/100} (running maximum), plus the floor RTOL * (1 + |x|) (the solver
            does not do better than its own tolerance). Not RTOL / 10 with a 10/9 extrapolation:
            with a restart at every 0.01 s (input and noise events) CVode's error is not
            proportional to the tolerance (measured on the recorded-commands run against CS with
            64 substeps: 1.6e-7 at 1e-10, 1.4e-7 at 1e-11, 4.4e-9 at 1e-12);
    SAFETY = 3 for estimates that are asymptotic, not bounds.
The measured numbers are printed (``pytest -s``).

Noise: the ME flavour holds the sensor noise on the grid start + k noise_period (time events,
noise_period = 0.01 s = the DefaultExperiment step) drawing from the same stream as CS, which
draws at every communication point: so at the grid points *_meas - state is the same sample in
both (to rounding), and between grid points it is held.
"""
from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from helpers.me_tolerance import cvode_error, rk4_error, step_signal as held

ROOT = Path(__file__).resolve().parent.parent
SYSTEM = ROOT / "systems" / "quad6_circle_clean_lqr.ssd"
NAME = "Quadrotor6DOF"
STATES = ("x", "y", "z", "xdot", "ydot", "zdot", "phi", "theta", "psi", "p", "q", "r")
H = 0.01          # DefaultExperiment step = noise_period
RTOL = 1e-10      # fmpy's relative_tolerance of the ME runs
SAFETY = 3.0
REPLAY_T = 10.0   # seconds of the recorded closed-loop commands replayed open loop
NOISE = dict(seed=11, noise_pos=0.01, noise_vel=0.02, noise_angle=0.002, noise_rate=0.01)

pytestmark = [
    pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None, reason="no C compiler"),
]


# ---------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def fmus(fmu_dir) -> dict[int, Path]:
    """{2: FMI 2.0 FMU, 3: FMI 3.0 FMU}, both CS + ME (the session's build, tests/conftest.py fmu_dir)."""
    return {2: fmu_dir / "native" / f"{NAME}.fmu", 3: fmu_dir / "fmi3" / f"{NAME}.fmu"}


@pytest.fixture(scope="module")
def recorded(fmu_dir):
    """(start values of the plant, commands U[k] held on [t_k, t_k + H)) of a closed-loop CS run of
    systems/quad6_circle_clean_lqr.ssd on the native FMUs, first REPLAY_T seconds; and the run."""
    import warnings

    import cosim

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the plant's unconnected dU1..dU4 keep 0
        res = cosim.simulate(SYSTEM, fmu_dir=fmu_dir / "native")
    assert res.order.index("plant") < res.order.index("controller")  # plant steps [t_k, t_k+1) on row k's U
    data = res.data
    n = int(round(REPLAY_T / res.step))
    U = np.stack([data[f"controller.U{i}"][:n] for i in range(1, 5)], axis=1)
    start = {"x0": float(data["plant.x"][0]), "y0": float(data["plant.y"][0]), "z0": float(data["plant.z"][0]),
             "psi0": float(data["plant.psi"][0])}
    return start, U, data[: n + 1]


def step_signal(U: np.ndarray, h: float = H) -> np.ndarray:
    """fmpy input: U[k] held on [k h, (k + 1) h); dU1..dU4 stay 0."""
    return held(U, h, ("U1", "U2", "U3", "U4"), ("dU1", "dU2", "dU3", "dU4"))


def run(fmu: Path, kind: str, stop: float, *, start=None, signal=None, rtol=RTOL, interval=H, **kw):
    from fmpy import simulate_fmu

    args = dict(fmi_type=kind, stop_time=stop, output_interval=interval, start_values=dict(start or {}),
                input=signal, output=[*STATES, *(s + "_meas" for s in STATES)])
    if kind == "ModelExchange":
        args.update(relative_tolerance=rtol, record_events=False)
    args.update(kw)
    return simulate_fmu(str(fmu), **args)


def states(res) -> np.ndarray:
    return np.stack([res[s] for s in STATES], axis=1)


def meas(res) -> np.ndarray:
    return np.stack([res[s + "_meas"] for s in STATES], axis=1)


def tolerance(fmu: Path, stop: float, start: dict, signal, cs2: np.ndarray, me: np.ndarray) -> np.ndarray:
    """SAFETY * (e_rk4 + e_cvode) per row and state (see the module docstring)."""
    cs4 = states(run(fmu, "CoSimulation", stop, start={**start, "substeps": 4}, signal=signal))
    me_tight = states(run(fmu, "ModelExchange", stop, start=start, signal=signal, rtol=RTOL / 100))
    e_rk4 = rk4_error(cs2, cs4)
    e_cvode = cvode_error(me, me_tight, RTOL)
    print(f"\n  e_rk4 max {e_rk4.max():.3g}, e_cvode max {e_cvode.max():.3g}")
    return SAFETY * (e_rk4 + e_cvode)


def report(label: str, diff: np.ndarray, tol: np.ndarray) -> None:
    j = int(np.argmax(np.max(diff / tol, axis=0)))
    print(f"  {label}: max |ME - CS| {diff.max():.3g} (state {STATES[int(np.argmax(diff.max(axis=0)))]}), "
          f"max ratio to tol {np.max(diff / tol):.3g} (state {STATES[j]}); tol range "
          f"[{tol.min():.3g}, {tol.max():.3g}]")


def fall_time(z0: float, m: float, g: float, ktz: float, z_floor: float = 0.0) -> float:
    """Closed form: U = 0 from rest, zddot = -(ktz/m) zdot - g, time where z = z_floor (Newton)."""
    c = ktz / m
    z = lambda t: z0 - g / c * t + g / c ** 2 * (1.0 - math.exp(-c * t)) - z_floor
    dz = lambda t: -g / c * (1.0 - math.exp(-c * t))
    t = math.sqrt(2.0 * (z0 - z_floor) / g)
    for _ in range(50):
        t_new = t - z(t) / dz(t)
        if abs(t_new - t) <= 1e-16 * t:
            break
        t = t_new
    return t_new


# ---------------------------------------------------------------------------------- tests
@pytest.mark.parametrize("version", [2, 3])
def test_fmu_is_valid_and_offers_both_interfaces(fmus, version):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    fmu = fmus[version]
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.modelExchange is not None and md.coSimulation is not None
    assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier == NAME
    ders = {d.variable.name: d.variable.derivative.name for d in md.derivatives}
    assert ders == {f"der({s})": s for s in STATES}
    assert md.numberOfEventIndicators == 3
    assert md.defaultExperiment.stepSize in ("0.01", 0.01)


def test_hover_me_equals_cs(fmus):
    """Hover thrust held (the input's start value): both stay at the equilibrium, equal."""
    fmu = fmus[2]
    start = {"x0": 0.5, "y0": -0.25, "z0": 2.0, "psi0": 0.3}
    stop = 5.0
    cs = states(run(fmu, "CoSimulation", stop, start=start))
    me = states(run(fmu, "ModelExchange", stop, start=start))
    assert cs.shape == me.shape
    tol = tolerance(fmu, stop, start, None, cs, me)
    diff = np.abs(me - cs)
    report("hover", diff, tol)
    assert np.all(diff <= tol)
    assert np.max(np.abs(cs - cs[0])) < 1e-9  # it is hover


def test_recorded_commands_me_equals_cs(fmus, recorded):
    """The closed loop's commands replayed open loop: CS replays the closed loop exactly, ME agrees
    with CS within the derived tolerance."""
    fmu = fmus[2]
    start, U, closed = recorded
    sig = step_signal(U)
    cs_res = run(fmu, "CoSimulation", REPLAY_T, start=start, signal=sig)
    cs = states(cs_res)
    # the replay is the closed loop (to rounding: fmpy steps by differences of its grid times, the master
    # by its fixed h, so the step sizes differ in the last bits)
    replay = np.max(np.abs(cs - np.stack([closed[f"plant.{s}"] for s in STATES], axis=1)))
    print(f"\n  CS open-loop replay vs the closed loop: max |diff| {replay:.3g}")
    assert replay <= 1e-12
    me = states(run(fmu, "ModelExchange", REPLAY_T, start=start, signal=sig))
    assert cs.shape == me.shape
    tol = tolerance(fmu, REPLAY_T, start, sig, cs, me)
    diff = np.abs(me - cs)
    report("recorded commands", diff, tol)
    assert np.all(diff <= tol)


def test_noise_on_same_grid_me_equals_cs(fmus, recorded):
    """Noise on: at the grid points *_meas - state is the same sample in ME and CS (the same
    stream on the same grid), the measurements agree within the state tolerance, and between the
    grid points ME holds the sample whatever the output points."""
    fmu = fmus[2]
    start, U, _ = recorded
    start = {**start, **NOISE}
    stop = 2.0
    sig = step_signal(U[: int(round(stop / H))])
    cs_res = run(fmu, "CoSimulation", stop, start=start, signal=sig)
    me_res = run(fmu, "ModelExchange", stop, start=start, signal=sig)
    cs_n, me_n = meas(cs_res) - states(cs_res), meas(me_res) - states(me_res)
    assert np.std(cs_n[:, 0]) > 0.005  # noise is on
    diff_n = np.abs(me_n - cs_n)
    print(f"\n  noise sample |ME - CS| max {diff_n.max():.3g}")
    assert diff_n.max() <= 1e-12
    tol = tolerance(fmu, stop, start, sig, states(cs_res), states(me_res))
    diff = np.abs(meas(me_res) - meas(cs_res))
    report("noise on, *_meas", diff, tol)
    assert np.all(diff <= tol)
    # outputs every H/2: at k H + H/2 the sample of k H is held
    half = run(fmu, "ModelExchange", stop, start=start, signal=sig, interval=H / 2)
    n_half = meas(half) - states(half)
    np.testing.assert_allclose(n_half[0::2], me_n, rtol=0, atol=1e-12)
    np.testing.assert_allclose(n_half[1::2], me_n[:-1], rtol=0, atol=1e-12)


@pytest.mark.parametrize("version", [2, 3])
def test_free_fall_crash_event_at_closed_form_time(fmus, version):
    """U = 0 from hover at z0 = 1: the floor indicator's state event ends the run at the
    closed-form fall time, with the CS flavour's QuadrotorCrash text."""
    from fmpy import read_model_description, simulate_fmu

    fmu = fmus[version]
    md = read_model_description(str(fmu))
    p = {v.name: float(v.start) for v in md.modelVariables if v.name in ("m", "g", "ktz", "z_floor")}
    T = fall_time(1.0, p["m"], p["g"], p["ktz"], p["z_floor"])
    log: list[str] = []

    def collect(*args):  # FMI 2.0 (component, instance, status, category, message), FMI 3.0 (env, status,
        log.append(args[-1].decode())  # category, message)

    def fall(rtol):
        res = simulate_fmu(str(fmu), fmi_type="ModelExchange", stop_time=1.0, output_interval=H,
                           relative_tolerance=rtol, record_events=True, start_values={"U1": 0.0},
                           output=["z", "zdot"], logger=collect)
        return res, float(res["time"][-1])

    _, t_tight = fall(RTOL / 100)
    log.clear()
    res, t_event = fall(RTOL)
    zdot = abs(float(res["zdot"][-1]))
    # the event time is as good as z near the event, over |zdot|: as e_cvode above, the error at RTOL from
    # the run at RTOL / 100 plus the floor RTOL (1 + |z0|) / |zdot|, and CVode's root tolerance
    # 100 eps (|t| + |h|) <= 100 eps (2 |t|)
    tol_t = SAFETY * (abs(t_event - t_tight) + RTOL * (1.0 + 1.0) / zdot + 200 * np.finfo(float).eps * t_event)
    print(f"\n  FMI {version}.0 fall: event t {t_event!r}, closed form {T!r}, |diff| {abs(t_event - T):.3g} "
          f"(tol {tol_t:.3g})")
    assert abs(t_event - T) <= tol_t
    assert abs(float(res["z"][-1])) <= 1e-8
    me_log, log[:] = "\n".join(log), []
    pattern = r"quadrotor crash at t = (\S+) s: below the floor z_floor = 0 m \(z = (\S+)\)"
    m_me = re.search(pattern, me_log)
    assert m_me, me_log
    assert m_me.group(1) == format(t_event, ".6g")
    # the CS flavour, same crash: an error with the same text (its t and z are those of the step end)
    with pytest.raises(Exception):
        simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=1.0, output_interval=H,
                     start_values={"U1": 0.0}, logger=collect)
    cs_log = "\n".join(log)
    print(f"  ME: {me_log}\n  CS: {cs_log}")
    m_cs = re.search(pattern, cs_log)
    assert m_cs, cs_log
    assert abs(float(m_cs.group(1)) - T) <= H


def test_fmi3_me_equals_fmi2_me(fmus, recorded):
    start, U, _ = recorded
    start = {**start, **NOISE}
    stop = 2.0
    sig = step_signal(U[: int(round(stop / H))])
    r2 = run(fmus[2], "ModelExchange", stop, start=start, signal=sig)
    r3 = run(fmus[3], "ModelExchange", stop, start=start, signal=sig)
    a = np.concatenate([states(r2), meas(r2)], axis=1)
    b = np.concatenate([states(r3), meas(r3)], axis=1)
    assert a.shape == b.shape
    print(f"\n  FMI 3.0 ME vs FMI 2.0 ME: max |diff| {np.max(np.abs(a - b)):.3g}")
    assert np.max(np.abs(a - b)) <= 1e-12
