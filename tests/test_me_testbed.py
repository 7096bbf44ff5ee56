"""Model Exchange of the native QuadrotorTestbed (FMI 2.0 and 3.0) == its Co-Simulation; the rigid stops.

The plant FMU (CS + ME in one FMU, both FMI versions) is the session's build of build_fmus.py
(tests/conftest.py fmu_dir). Its ME interface is integrated by fmpy (CVode, BDF, ``relative_tolerance`` RTOL,
absolute tolerance RTOL * nominal = RTOL: every nominal is 1) and compared with its CS interface (RK4,
``max_substep`` 0.0125 s, communication step H = noise_period = 0.1 s) at the communication points.

Tolerance (per state and row, derived, not tuned to pass):
    tol = SAFETY * (e_rk4 + e_cvode)
    e_rk4   the global RK4 error of the CS run, by Richardson from a run with max_substep halved:
            RK4 is 4th order, err(h) = (x_h - x_{h/2}) * 16 / 15 (running maximum over time: the
            difference of two runs may cross zero where the error does not);
    e_cvode the global error of CVode at RTOL, by the same extrapolation over the tolerance (the
            error of a tolerance-controlled solver scales with the tolerance):
            err(RTOL) = (x_RTOL - x_{RTOL/10}) * 10 / 9 (running maximum), plus the floor
            RTOL * (1 + |x|) (the solver cannot do better than its own tolerance);
    SAFETY = 3 for two estimates that are asymptotic, not bounds.
The true angles (``*_true``, encoder degrees) get the tolerance of their angle states (rad) times
180/pi. An event time gets the angle tolerance at the event divided by the speed of the impact.
The measured numbers are printed (``pytest -s``).

Noise: the ME flavour holds the sensor noise sample and the turbulence on the grid
start + k noise_period (time events) and draws them from the CS streams in the CS order, so CS
stepped with h = noise_period sees exactly the same random sequence: with quantization off,
``pitch - pitch_true`` is the same sample in both (to rounding); with the encoder quantization on,
a measurement differs only where the two true angles straddle a quantization boundary (by one
count).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fmu_support import native_build as nb
from helpers.me_tolerance import cvode_error, rk4_error, step_signal as held

ROOT = Path(__file__).resolve().parent.parent
NAME = "QuadrotorTestbed"
SYSTEM = ROOT / "systems" / "testbed_physical_lqr.ssd"
H = 0.1            # communication step of the CS runs = noise_period (the parameter's start value)
RTOL = 1e-10       # fmpy's relative_tolerance of the ME runs
SAFETY = 3.0
REPLAY_T = 55.0    # seconds of the recorded closed-loop commands replayed open loop (steps at 5 s, 30 s)
V_NAMES = ("Vf", "Vr", "Vl", "Vb")
ANGLES = ("pitch_angle", "roll_angle", "yaw_angle")
STATES = ANGLES + ("pitch_rate", "roll_rate", "yaw_rate", "F_f", "F_r", "F_l", "F_b")
TRUE = ("pitch_true", "roll_true", "yaw_true")
MEAS = ("pitch", "roll", "yaw")
OUT = list(STATES + TRUE + MEAS) + ["stop_contact"]
QUIET = {"noise_std": 0.0, "quantization": 0.0, "turbulence_rms": 0.0}
HALF_SUBSTEP = '{"max_substep": 0.00625}'

pytestmark = pytest.mark.skipif(nb.find_c_compiler() is None,
                                reason="no C compiler: the native (Model Exchange) flavours cannot be built")


# ---------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def fmus(fmu_dir) -> dict[int, Path]:
    """{2: FMI 2.0 FMU, 3: FMI 3.0 FMU}, both CS + ME (the session's build, tests/conftest.py fmu_dir)."""
    return {2: fmu_dir / "native" / f"{NAME}.fmu", 3: fmu_dir / "fmi3" / f"{NAME}.fmu"}


@pytest.fixture(scope="module")
def trim_v() -> list[float]:
    from plant_model.params import TestbedParams
    from plant_model.testbed import trim

    V, res = trim(TestbedParams(), 22.0, 20.0)
    assert res < 1e-9
    return V


@pytest.fixture(scope="module")
def recorded(fmu_dir):
    """PhysicalLQR's commands U[k] (held on [t_k, t_k + H)) of the closed-loop CS run of
    systems/testbed_physical_lqr.ssd (the step schedule 22/20/0 -> 30/25/10 at 5 s -> 22/20/0 at 30 s) on
    the native FMUs, the first REPLAY_T seconds, and the run. The plant steps first on row k's commands."""
    import cosim

    res = cosim.simulate(SYSTEM, fmu_dir=fmu_dir / "native")
    assert res.order.index("plant") < res.order.index("controller")
    n = int(round(REPLAY_T / res.step))
    assert res.step == H
    data = res.data
    U = np.stack([data[f"controller.{v}"][:n] for v in V_NAMES], axis=1)
    assert np.all(data["plant.stop_contact"][: n + 1] == 0.0)  # the loop stays off the stops
    return U, data[: n + 1]


def step_signal(U: np.ndarray, h: float = H) -> np.ndarray:
    """fmpy input: U[k] held on [t_k, t_k + h); the disturbance inputs stay 0."""
    return held(U, h, V_NAMES, tuple("d" + v for v in V_NAMES))


def run(fmu: Path, kind: str, stop: float, *, start=None, signal=None, rtol=RTOL, **kw):
    from fmpy import simulate_fmu

    args = dict(fmi_type=kind, stop_time=stop, output_interval=H, start_values=dict(start or {}),
                input=signal, output=OUT)
    if kind == "ModelExchange":
        args.update(relative_tolerance=rtol, record_events=False)
    args.update(kw)
    return simulate_fmu(str(fmu), **args)


def cols(res, names) -> np.ndarray:
    return np.stack([res[n] for n in names], axis=1)


def tolerance(fmu: Path, stop: float, start: dict, signal, cs: np.ndarray, me: np.ndarray) -> np.ndarray:
    """SAFETY * (e_rk4 + e_cvode) per row and state (see the module docstring)."""
    start = dict(start or {})
    pj = start.pop("params_json", None)
    assert pj is None, "the Richardson run sets params_json itself"
    cs2 = cols(run(fmu, "CoSimulation", stop, start={**start, "params_json": HALF_SUBSTEP}, signal=signal), STATES)
    me_tight = cols(run(fmu, "ModelExchange", stop, start=start, signal=signal, rtol=RTOL / 10), STATES)
    e_rk4 = rk4_error(cs, cs2)
    e_cvode = cvode_error(me, me_tight, RTOL, 10.0 / 9.0)
    print(f"\n  e_rk4 max {e_rk4.max():.3g}, e_cvode max {e_cvode.max():.3g} (angles: rk4 "
          f"{e_rk4[:, :3].max():.3g} rad, cvode {e_cvode[:, :3].max():.3g} rad)")
    return SAFETY * (e_rk4 + e_cvode)


def compare(label: str, cs_res, me_res, tol: np.ndarray) -> float:
    """States and true angles within tol; returns the largest |ME - CS| of the true angles [deg]."""
    cs, me = cols(cs_res, STATES), cols(me_res, STATES)
    assert cs.shape == me.shape
    diff = np.abs(me - cs)
    ratio = np.max(diff / tol)
    j = int(np.argmax(np.max(diff / tol, axis=0)))
    dtrue = np.abs(cols(me_res, TRUE) - cols(cs_res, TRUE))
    print(f"  {label}: max |ME - CS| angles {diff[:, :3].max():.3g} rad, rates {diff[:, 3:6].max():.3g} rad/s, "
          f"thrusts {diff[:, 6:].max():.3g} N; *_true {dtrue.max():.3g} deg; max ratio to tol {ratio:.3g} "
          f"({STATES[j]}); tol range [{tol.min():.3g}, {tol.max():.3g}]")
    assert np.all(diff <= tol), label
    assert np.all(dtrue <= tol[:, :3] * (180.0 / math.pi) + 1e-12), label
    return float(dtrue.max())


def compare_measured(label: str, cs_res, me_res, q: float) -> None:
    """Quantized measurements: equal, or one count apart (true angles straddling a boundary)."""
    a, b = cols(me_res, MEAS), cols(cs_res, MEAS)
    d = np.abs(a - b)
    off = d > 1e-9
    print(f"  {label}: measured outputs differ in {int(off.sum())} of {d.size} samples")
    assert np.all(np.abs(d[off] - q) <= 1e-9)
    assert off.sum() <= max(2, d.size // 200)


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
    assert md.numberOfEventIndicators == 6
    v = {x.name: x for x in md.modelVariables}
    assert float(v["noise_period"].start) == H and v["noise_period"].causality == "parameter"
    assert "rests on a stop" in v["stop_contact"].description


@pytest.mark.parametrize("noise", ["off", "on", "on, no quantization"])
def test_trim_hold_me_equals_cs(fmus, trim_v, noise):
    """Trim voltages of the horizontal posture held for 10 s: ME equals CS within the derived
    tolerance; with noise and turbulence on both see the same random sequence."""
    fmu = fmus[2]
    start = {**dict(zip(V_NAMES, trim_v)), "seed": 7}
    if noise == "off":
        start.update(QUIET)
    elif noise == "on, no quantization":
        start.update(quantization=0.0)
    stop = 10.0
    cs_res = run(fmu, "CoSimulation", stop, start=start)
    me_res = run(fmu, "ModelExchange", stop, start=start)
    tol = tolerance(fmu, stop, start, None, cols(cs_res, STATES), cols(me_res, STATES))
    compare(f"trim hold, noise {noise}", cs_res, me_res, tol)
    assert np.all(cs_res["stop_contact"] == 0.0) and np.all(me_res["stop_contact"] == 0.0)
    if noise == "off":  # it is a trim: at rest after the start-up transient of the rotors
        assert np.max(np.abs(cols(cs_res, TRUE)[-1] - (22.0, 20.0, 0.0))) < 0.25
        assert np.max(np.abs(cols(cs_res, STATES[3:6])[-20:])) < 1e-5
        return
    # the same noise sample in both
    n_cs = cols(cs_res, MEAS) - cols(cs_res, TRUE)
    n_me = cols(me_res, MEAS) - cols(me_res, TRUE)
    if noise == "on":
        compare_measured("trim hold", cs_res, me_res, 360.0 / 4096.0)
    else:
        assert np.std(n_cs[:, 0]) > 0.01  # noise is on
        dn = np.abs(n_me - n_cs)
        print(f"  noise sample |ME - CS| max {dn.max():.3g} deg")
        assert dn.max() <= 1e-9
        # and the turbulence: without it the trajectory differs by far more than tol
        quiet = run(fmu, "CoSimulation", stop, start={**start, "turbulence_rms": 0.0})
        assert np.max(np.abs(cols(quiet, TRUE) - cols(cs_res, TRUE))) > 100 * tol[:, :3].max() * 180 / math.pi


def test_recorded_step_schedule_me_equals_cs(fmus, recorded):
    """PhysicalLQR's recorded commands (the closed loop of testbed_physical_lqr.ssd, noise and
    turbulence on, seed 3) replayed open loop: CS replays the closed loop (to rounding: fmpy's step
    sizes are (k + 1) H - k H, which differ from H in the last bits), ME agrees with CS within the
    derived tolerance, the measurements to one encoder count."""
    fmu = fmus[2]
    U, closed = recorded
    sig = step_signal(U)
    start = {"seed": 3}
    cs_res = run(fmu, "CoSimulation", REPLAY_T, start=start, signal=sig)
    replay = max(float(np.max(np.abs(cs_res[n] - closed[f"plant.{n}"]))) for n in TRUE + MEAS)
    print(f"\n  CS replay vs the closed loop: max |diff| {replay:.3g} deg")
    assert replay <= 1e-9
    me_res = run(fmu, "ModelExchange", REPLAY_T, start=start, signal=sig)
    tol = tolerance(fmu, REPLAY_T, start, sig, cols(cs_res, STATES), cols(me_res, STATES))
    compare("recorded step schedule", cs_res, me_res, tol)
    compare_measured("recorded step schedule", cs_res, me_res, 360.0 / 4096.0)
    assert np.max(np.abs(cs_res["pitch_true"][100:300] - 30.0)) < 2.0  # the steps happened
    assert np.max(np.abs(cs_res["pitch_true"][400:] - 22.0)) < 2.0


def _fall_start(trim_v):
    """Trim plus 3 V on the front rotor (1.5 V less on each side), noise off: pitch falls onto its
    lower stop (0 deg) at about 0.77 s and rests on it."""
    V = [trim_v[0] + 3.0, trim_v[1] - 1.5, trim_v[2] - 1.5, trim_v[3]]
    return {**dict(zip(V_NAMES, V)), **QUIET}


def _fall_signal(trim_v, stop: float, t_switch: float = 2.0) -> np.ndarray:
    """The fall command until t_switch, then trim minus 3 V on the front rotor: the reaction turns,
    the pitch axis is released at t_switch (an input event), swings up to its upper stop (44 deg,
    at about 2.8 s) and rests there."""
    fall = [trim_v[0] + 3.0, trim_v[1] - 1.5, trim_v[2] - 1.5, trim_v[3]]
    up = [trim_v[0] - 3.0, trim_v[1] + 1.5, trim_v[2] + 1.5, trim_v[3]]
    n, k = int(round(stop / H)), int(round(t_switch / H))
    return step_signal(np.array([fall] * k + [up] * (n - k)))


def cs_event_time(fmu: Path, start: dict, t_max: float) -> float:
    """The CS flavour's first impact time: the step of H in which stop_contact turns 1, then a
    bisection of the step length from its start (FMU state restored before every try)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=NAME, instanceName="bisect")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.setReal([vr[k] for k in start], [float(v) for v in start.values()])
    f.exitInitializationMode()
    t = 0.0
    try:
        for k in range(int(round(t_max / H))):
            s = f.getFMUstate()
            f.doStep(t, H)
            if f.getReal([vr["stop_contact"]])[0] == 1.0:
                break
            f.freeFMUstate(s)
            t = (k + 1) * H
        else:
            raise AssertionError("no impact in the CS run")
        lo, hi = 0.0, H
        for _ in range(55):
            mid = 0.5 * (lo + hi)
            f.setFMUstate(s)
            f.doStep(t, mid)
            if f.getReal([vr["stop_contact"]])[0] == 1.0:
                hi = mid
            else:
                lo = mid
        f.freeFMUstate(s)
        return t + hi
    finally:
        f.terminate()
        f.freeInstance()


@pytest.mark.parametrize("version", [2, 3])
def test_fall_onto_a_stop_me_equals_cs(fmus, trim_v, version):
    """Open-loop fall onto the lower pitch stop, release by the reversed command, swing onto the
    upper stop: each impact and the release are state events, the first impact at the CS flavour's
    impact time (within the derived tolerance); the axis rests exactly on the stops in both
    interfaces; the states agree within the derived tolerance over the whole run (impacts, resting,
    release); the event count is bounded: one state event per impact or release, none while resting.

    The release comes about 5 ms after the command switch at 2.0 s (the rotor lag turns the reaction
    continuously): a state event in ME (the indicator is the reaction), located by bisection inside
    the RK4 substep in CS, like the impacts."""
    from plant_model.params import TestbedParams

    fmu = fmus[version]
    start = QUIET
    stop = 6.0
    sig = _fall_signal(trim_v, stop)
    event_times = []

    def step_finished(time, recorder):
        if abs(time / H - round(time / H)) > 1e-6:  # steps end on the 0.1 s grid or at a state event
            event_times.append(time)
        return True

    me_res = run(fmu, "ModelExchange", stop, start=start, signal=sig, step_finished=step_finished)
    cs_res = run(fmu, "CoSimulation", stop, start=start, signal=sig)
    tol = tolerance(fmu, stop, start, sig, cols(cs_res, STATES), cols(me_res, STATES))
    compare(f"FMI {version}.0 fall onto the stops", cs_res, me_res, tol)
    p = TestbedParams()
    lo, hi = p.pitch_stops_deg
    print(f"  state events at {[round(t, 6) for t in event_times]}")
    assert 0.5 < event_times[0] < 1.0  # impact on the lower stop
    assert 2.0 < event_times[1] < 2.05  # release (the reaction crosses 0)
    assert 2.05 < event_times[2] < 3.0  # impact on the upper stop
    assert len(event_times) <= 4
    t = me_res["time"]
    for res in (me_res, cs_res):
        for rest, stop_deg in (((t >= 1.0) & (t <= 2.0), lo), (t >= 3.0, hi)):
            assert np.all(np.abs(res["pitch_true"][rest] - stop_deg) <= 1e-9)
            assert np.all(np.abs(res["pitch_rate"][rest]) <= 1e-9)
            assert np.all(res["stop_contact"][rest] == 1.0)
        free = (t > 2.15) & (t < 2.7)  # released: off the stops
        assert np.all(res["stop_contact"][free] == 0.0) and np.all(res["pitch_true"][free] > lo + 0.1)
    # the impact time: ME's state event against the CS flavour's bisection (the CS interface of the
    # FMI 2.0 FMU: the same C core behind both layers)
    t_cs = cs_event_time(fmus[2], _fall_start(trim_v), 2.0)
    t_me = event_times[0]
    k = int(t_cs / H)  # the row before the impact
    speed = abs(float(cs_res["pitch_rate"][k]))
    tol_t = tol[k, 0] / speed + H * 2.0 ** -55
    print(f"  impact of pitch: ME t {t_me!r}, CS t {t_cs!r}, |diff| {abs(t_me - t_cs):.3g} s (tol {tol_t:.3g} s)")
    assert abs(t_me - t_cs) <= tol_t
    # stop_contact: both 0 before the impact
    before = t < t_cs - 1e-9
    assert np.all(me_res["stop_contact"][before] == 0.0) and np.all(cs_res["stop_contact"][before] == 0.0)


def test_fmi3_me_equals_fmi2_me(fmus, trim_v):
    """The two FMI layers drive the same C model: the same ME trajectories (noise on; fall)."""
    worst = 0.0
    for start, stop, sig in (({**dict(zip(V_NAMES, trim_v)), "seed": 5}, 5.0, None),
                             (QUIET, 4.0, _fall_signal(trim_v, 4.0))):
        r2 = run(fmus[2], "ModelExchange", stop, start=start, signal=sig)
        r3 = run(fmus[3], "ModelExchange", stop, start=start, signal=sig)
        a, b = cols(r2, OUT), cols(r3, OUT)
        assert a.shape == b.shape
        worst = max(worst, float(np.max(np.abs(a - b))))
    print(f"\n  FMI 3.0 ME vs FMI 2.0 ME: max |diff| {worst:.3g}")
    assert worst <= 1e-12


# ---------------------------------------------------------------------------------- the Python core
def test_python_core_free_fall_onto_a_stop_is_the_closed_form():
    """Eq. (5) plant (every effect off), pitch stops at 12/44: a constant front-rotor command gives
    the constant acceleration a = -Kfc Lf V / Jp, so pitch(t) = -a t^2 / 2 (RK4 is exact on it) until
    the impact at t* = sqrt(2 * 10 deg / |a|); the axis then rests on the stop (exactly, rate 0) with
    the reaction torque -Jp a; the reversed command releases it at once: pitch(t) = stop + a (t - tr)^2 / 2."""
    from plant_model.params import NominalParams, TestbedParams
    from plant_model.testbed import DEG, TestbedPlant, body_rhs_modes, thrust_command, motor_voltages

    n = NominalParams()
    p = TestbedParams.ideal(n).with_(pitch_stops_deg=(12.0, 44.0))
    V = 2.0
    acc = -n.Kfc * n.Lf * V / n.Jp
    lo = (12.0 - 22.0) * DEG
    t_star = math.sqrt(2.0 * lo / acc)
    assert 0.3 < t_star < 2.0
    # the impact time: a step ending 1e-9 s before it touches no stop, one ending 1e-9 s after it does
    for dt, hit in ((-1e-9, False), (1e-9, True)):
        pl = TestbedPlant(p)
        pl.step([V, 0.0, 0.0, 0.0], [0.0] * 4, t_star + dt)
        assert pl.stop_contact() == hit and (pl.resting[0] == -1) == hit
        if not hit:
            assert pl.x[0] == pytest.approx(0.5 * acc * (t_star + dt) ** 2, rel=1e-12)
            assert pl.x[0] > lo
    pl = TestbedPlant(p)
    ts = [0.0]
    for k in range(30):
        pl.step([V, 0.0, 0.0, 0.0], [0.0] * 4, 0.1)
        ts.append(pl.t)
        t = pl.t
        if t < t_star:
            assert pl.x[0] == pytest.approx(0.5 * acc * t * t, rel=1e-12, abs=1e-15)
            assert pl.x[3] == pytest.approx(acc * t, rel=1e-12)
            assert not pl.stop_contact()
        else:
            assert pl.x[0] == lo and pl.x[3] == 0.0 and pl.resting == (-1, 0, 0) and pl.stop_contact()
    assert pl.events == 1
    d = pl._d
    F = thrust_command(motor_voltages([V, 0.0, 0.0, 0.0], [0.0] * 4, [0.0] * 4, p), p, d)
    f, lam = body_rhs_modes(pl.x[:6], F, pl.mode, p, d)
    assert f[0] == 0.0 and f[3] == 0.0
    assert lam[0] == pytest.approx(-n.Jp * acc, rel=1e-12) and lam[0] > 0.0  # the stop pushes up
    # release: the reversed command pulls away from the stop
    tr = pl.t
    for k in range(3):
        pl.step([-V, 0.0, 0.0, 0.0], [0.0] * 4, 0.1)
        assert pl.resting == (0, 0, 0)
        assert pl.x[0] - lo == pytest.approx(-0.5 * acc * (pl.t - tr) ** 2, rel=1e-9)
    assert pl.events == 1


def test_python_core_resting_axis_reaction_is_the_reduced_inertia_dynamics():
    """With pitch resting, the free axes move as the inertia matrix reduced to them says:
    J_ff a_f = tau_f (rows and columns of roll and yaw), and the stop's reaction is the pitch row's
    balance (J a)_pitch - tau_pitch; products of inertia on, everything else ideal."""
    from plant_model.params import NominalParams, TestbedParams
    from plant_model.testbed import derive, rhs

    n = NominalParams()
    p = TestbedParams.ideal(n).with_(Jxy=0.004, Jxz=-0.003, Jyz=0.005)
    d = derive(p)
    J = np.array([[p.Jr, -p.Jxy, -p.Jxz], [-p.Jxy, p.Jp, -p.Jyz], [-p.Jxz, -p.Jyz, p.Jy]])  # X roll, Y pitch, Z yaw
    rng = np.random.default_rng(4)
    for _ in range(20):
        F = list(rng.uniform(-2.0, 2.0, 4))
        tx = p.La * (F[1] - F[2])
        ty = p.Lc * (F[1] + F[2]) - p.Lf * F[0]
        tz = p.Lb * F[3]
        tau = np.array([tx, ty, tz])
        x = [0.1, -0.05, 0.2, 0.0, 0.0, 0.0] + [0.0] * 4
        f = rhs(x, F, p, d, mode=(1, 0, 0))
        assert f[0] == 0.0 and f[3] == 0.0
        a = np.linalg.solve(J[np.ix_([0, 2], [0, 2])], tau[[0, 2]])  # roll, yaw
        assert [f[4], f[5]] == pytest.approx(list(a), rel=1e-10, abs=1e-12)
        from plant_model.testbed import body_rhs_modes

        _, lam = body_rhs_modes(x[:6], F, (1, 0, 0), p, d)
        full = np.array([f[4], 0.0, f[5]])
        assert lam[0] == pytest.approx(float((J @ full)[1] - ty), rel=1e-10, abs=1e-12)
