"""Truth model of the testbed: eq. (5) recovery, integrator accuracy, effects, determinism."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from controller_fmu.physical_model import eq5_accelerations
from plant_model.params import ENCODER_ZERO_DEG, NominalParams, TestbedParams
from plant_model.testbed import (DEG, PURPOSE_TURBULENCE, TestbedPlant, derive, motor_voltages, rhs, rk4,
                                 thrust_command, trim, turbulence_step)
from prng import Stream


def test_ideal_parameters_recover_eq5_exactly():
    """With every effect off, the truth model's accelerations are eq. (5) (1e-12 relative)."""
    n = NominalParams()
    p = TestbedParams.ideal(n)
    d = derive(p)
    rng = np.random.default_rng(1)
    for _ in range(50):
        V = rng.uniform(-20, 20, 4)
        x = list(rng.uniform(-0.3, 0.3, 6)) + [0.0] * 4
        F = thrust_command(motor_voltages(V, [0] * 4, [0] * 4, p), p, d)
        f = rhs(x, F, p, d)
        expect = eq5_accelerations(V, n)
        assert f[3:6] == pytest.approx(expect, rel=1e-12, abs=1e-12)
        assert f[0:3] == pytest.approx(x[3:6], rel=0, abs=0)


def _pd_excitation(p, N=200, amp=2.0, seed=0):
    """Random voltages around the horizontal trim plus a stabilising PD on the reference state,
    so a 20 s excitation keeps the rig inside the envelope (no stop contact)."""
    Vt, _ = trim(p, 22, 20)
    E = np.random.default_rng(seed).normal(0.0, amp, (N, 4))

    def law(x, k):
        th, ph, ps, thd, phd, psd = x[:6]
        tp, tr, ty = -(8 * th + 3 * thd), -(8 * ph + 3 * phd), -(6 * ps + 4 * psd)
        return [Vt[0] - tp / 1.5 + E[k, 0], Vt[1] + tr / 2 + tp / 3 + E[k, 1],
                Vt[2] - tr / 2 + tp / 3 + E[k, 2], Vt[3] + ty + E[k, 3]]
    return law


def test_rk4_matches_solve_ivp_within_1e_3_deg_over_20_s():
    """Integrator choice: RK4, 8 substeps per 0.1 s, rotor lag solved exactly.

    Reference: the full 10-state ODE by DOP853 at rtol 1e-10, same held inputs.
    Noise, quantization and turbulence off. Bound from the issue: 1e-3 deg.
    """
    p = TestbedParams().noiseless()
    d = derive(p)
    law = _pd_excitation(p)
    x = np.array(TestbedPlant(p).x)
    xr = list(x)
    worst = 0.0
    for k in range(200):
        F = thrust_command(motor_voltages(law(x, k), [0] * 4, [0] * 4, p), p, d)
        sol = solve_ivp(lambda t, y: rhs(list(y), F, p, d), (0.0, 0.1), x, method="DOP853",
                        rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
        xr = rk4(xr, F, 0.1, 8, p, d)
        worst = max(worst, float(np.max(np.abs(np.array(xr[:3]) - x[:3]))) / DEG)
        assert np.max(np.abs(x[:2])) / DEG < 15.0  # stayed inside the envelope
    print(f"max angle error RK4(8) vs DOP853: {worst:.2e} deg")
    assert worst < 1e-3


def test_plant_step_uses_the_same_integrator():
    p = TestbedParams().noiseless()
    pl = TestbedPlant(p)
    d = derive(p)
    x = list(pl.x)
    V = [1.0, -2.0, 0.5, 4.0]
    pl.step(V, [0.0] * 4, 0.1)
    F = thrust_command(motor_voltages(V, [0] * 4, [0] * 4, p), p, d)
    assert pl.x == rk4(x, F, 0.1, 8, p, d)


def test_saturation_at_vmax():
    p = TestbedParams().noiseless()
    a, b = TestbedPlant(p), TestbedPlant(p)
    for _ in range(5):
        a.step([24.0, -24.0, 24.0, 24.0], [0.0] * 4, 0.1)
        b.step([30.0, -100.0, 10.0, 14.0], [0.0] * 4, 0.1)  # V + dV is saturated
    c = TestbedPlant(p)
    for _ in range(5):
        c.step([30.0, -100.0, 10.0, 4.0], [0.0, 0.0, 20.0, 20.0], 0.1)
    assert a.x == c.x
    assert a.x != b.x


def test_stops_hold_under_full_voltage_without_blow_up():
    """Full voltage for 20 s drives each axis into its stop: rigid stops, no penetration at all;
    the axes rest on them (angle exactly at the stop, rate exactly 0) after a bounded number of
    impacts, and stop_contact says so."""
    p = TestbedParams().noiseless()
    stops = (p.pitch_stops_deg, p.roll_stops_deg, p.yaw_stops_deg)
    for V in ([24, -24, -24, 24], [-24, 24, 24, -24], [0, 24, -24, 0], [0, -24, 24, 0]):
        pl = TestbedPlant(p)
        for _ in range(200):
            pl.step(V, [0.0] * 4, 0.1)
            for a, (lo, hi) in zip(pl.angles_deg, stops):
                assert lo - 1e-9 <= a <= hi + 1e-9
        assert all(math.isfinite(v) for v in pl.x)
        assert pl.stop_contact() and pl.resting != (0, 0, 0)
        for i, m in enumerate(pl.resting):
            if m:
                assert pl.angles_deg[i] == pytest.approx(stops[i][0 if m < 0 else 1], abs=1e-12)
                assert pl.x[i] == (pl._d.stops[i][0] if m < 0 else pl._d.stops[i][1]) and pl.x[3 + i] == 0.0
        assert 1 <= pl.events <= 6  # one inelastic impact per axis (and stop): no chattering
    # the state (resting modes included) round-trips
    s = pl.get_state()
    q = TestbedPlant(p)
    q.set_state(s)
    assert q.resting == pl.resting and q.get_state() == s
    a = [pl.step([0.0] * 4, [0.0] * 4, 0.1) for _ in range(20)]
    assert [q.step([0.0] * 4, [0.0] * 4, 0.1) for _ in range(20)] == a


def test_a_resting_axis_is_released_when_the_torque_turns_away():
    """Pitch pressed onto its upper stop, then the command reversed: released at the first
    substep, it leaves the stop, stop_contact goes back to 0; an initial angle beyond a stop
    starts resting on it."""
    p = TestbedParams().noiseless()
    pl = TestbedPlant(p)
    for _ in range(30):
        pl.step([-10.0, 5.0, 5.0, 4.0], [0.0] * 4, 0.1)
    assert pl.resting[0] == 1 and pl.angles_deg[0] == pytest.approx(p.pitch_stops_deg[1], abs=1e-12)
    pl.step([10.0, -5.0, -5.0, 4.0], [0.0] * 4, 0.1)
    assert pl.resting[0] == 0 and pl.angles_deg[0] < p.pitch_stops_deg[1] - 0.1 and pl.stop_contact()
    for _ in range(3):
        pl.step([0.0] * 4, [0.0] * 4, 0.1)
    assert not pl.stop_contact()
    q = TestbedPlant(p, initial_deg=(50.0, 20.0, 0.0))
    assert q.resting == (1, 0, 0) and q.angles_deg[0] == pytest.approx(44.0, abs=1e-12) and q.stop_contact()


def test_stop_parameters_of_the_contact_law_are_gone():
    """The Hunt-Crossley stiffness and damping went with the compliant contact: unknown keys."""
    with pytest.raises(ValueError, match="unknown TestbedParams fields: stop_damping, stop_stiffness"):
        TestbedParams.from_dict({"stop_stiffness": 800.0, "stop_damping": 1.5})


def test_integrate_is_rk4_bit_for_bit_without_contact():
    """The stop-aware integrator changes nothing while no axis touches a stop."""
    from plant_model.testbed import integrate

    p = TestbedParams().noiseless()
    d = derive(p)
    law = _pd_excitation(p, N=50, seed=3)
    x = list(TestbedPlant(p).x)
    for k in range(50):
        F = thrust_command(motor_voltages(law(x, k), [0] * 4, [0] * 4, p), p, d)
        y, mode, contact, events = integrate(x, [0, 0, 0], F, 0.1, 8, p, d)
        assert y == rk4(x, F, 0.1, 8, p, d) and mode == [0, 0, 0] and not contact and events == 0
        x = y


def test_gravity_makes_trim_depend_on_posture():
    p = TestbedParams()
    V0, r0 = trim(p, 22, 20)
    V1, r1 = trim(p, 42, 35)
    V2, r2 = trim(p, 2, 5)
    assert max(r0, r1, r2) < 1e-9
    assert np.linalg.norm(np.subtract(V1, V0)[:3]) > 2.0
    assert np.linalg.norm(np.subtract(V2, V0)[:3]) > 2.0
    # the yaw rotor trims against the three rotors' net reaction torque
    assert 3.0 < V0[3] < 7.0
    # and without gravity, pivot offset and reaction torque the trim vanishes
    q = p.with_(cg_x=0.0, cg_y=0.0, cg_z=0.0, kappa=0.0, kappa_yaw=0.0, Lf=0.185, Lc=0.0925)
    Vq, rq = trim(q, 30, 25)
    assert rq < 1e-9
    assert np.abs(Vq[:3]).max() < 1e-6
    assert abs(Vq[3]) < 0.05  # inside the yaw rotor's soft dead zone: no thrust


def test_same_seed_same_run_and_state_restore():
    p = TestbedParams()
    V = [1.0, -0.5, 0.3, 4.9]
    a, b = TestbedPlant(p, seed=7), TestbedPlant(p, seed=7)
    ya = [a.step(V, [0.0] * 4, 0.1) for _ in range(30)]
    yb = [b.step(V, [0.0] * 4, 0.1) for _ in range(30)]
    assert ya == yb
    s = a.get_state()
    cont1 = [a.step(V, [0.0] * 4, 0.1) for _ in range(30)]
    a.set_state(s)
    cont2 = [a.step(V, [0.0] * 4, 0.1) for _ in range(30)]
    assert cont1 == cont2
    c = TestbedPlant(p, seed=8)
    assert [c.step(V, [0.0] * 4, 0.1) for _ in range(30)] != ya


def test_sensor_noise_std_and_quantization_grid():
    Vt, _ = trim(TestbedParams(), 22, 20)
    p = TestbedParams().with_(turbulence_rms=0.0, quantization_deg=0.0)
    pl = TestbedPlant(p, seed=11)
    err = np.array([np.subtract(pl.step(Vt, [0.0] * 4, 0.1), pl.angles_deg) for _ in range(3000)])
    # 3000 seeded samples: the std is within 5 % of the parameter
    assert err.std(axis=0) == pytest.approx([p.noise_std_deg] * 3, rel=0.05)
    assert np.abs(err.mean(axis=0)).max() < 3 * p.noise_std_deg / math.sqrt(3000) * 2
    q = TestbedParams().quantization_deg
    pq = p.with_(quantization_deg=q)
    pl = TestbedPlant(pq, seed=11)
    for _ in range(300):
        y = pl.step(Vt, [0.0] * 4, 0.1)
        for v, a in zip(y, pl.angles_deg):
            assert abs(v / q - round(v / q)) < 1e-9  # on the encoder grid
            assert abs(v - a) < q / 2 + 6 * p.noise_std_deg


def test_turbulence_is_first_order_with_the_stated_rms():
    p = TestbedParams()
    rng = Stream(5, PURPOSE_TURBULENCE)  # the plant's own generator and stream
    tb, x = [], [0.0] * 4
    for _ in range(40000):
        x = turbulence_step(x, 0.1, p, rng)
        tb.append(x)
    tb = np.array(tb)
    # 40000 samples with correlation time 5 samples: about 1 % standard error
    assert tb.std(axis=0) == pytest.approx([p.turbulence_rms] * 4, rel=0.05)
    lag1 = np.mean([np.corrcoef(tb[:-1, i], tb[1:, i])[0, 1] for i in range(4)])
    assert lag1 == pytest.approx(math.exp(-0.1 / p.turbulence_tau), abs=0.01)


def test_turbulence_reaches_the_plant():
    p = TestbedParams().noiseless()
    a = TestbedPlant(p, seed=2)
    b = TestbedPlant(p.with_(turbulence_rms=0.3), seed=2)
    for _ in range(20):
        a.step([0.0] * 4, [0.0] * 4, 0.1)
        b.step([0.0] * 4, [0.0] * 4, 0.1)
    assert b.turb != [0.0] * 4
    assert abs(a.angles_deg[0] - b.angles_deg[0]) > 1e-3


def test_initial_posture_and_encoder_zero():
    p = TestbedParams().noiseless()
    pl = TestbedPlant(p)
    assert pl.y_meas == pytest.approx(list(ENCODER_ZERO_DEG), abs=1e-12)
    pl2 = TestbedPlant(p, initial_deg=(30.0, 25.0, 10.0))
    assert pl2.angles_deg == pytest.approx((30.0, 25.0, 10.0), abs=1e-12)


def test_bad_parameters_and_inputs_are_named():
    with pytest.raises(ValueError, match="Jp must be positive"):
        TestbedParams(Jp=-1.0)
    with pytest.raises(ValueError, match="thrust_law"):
        TestbedParams(thrust_law="cubic")
    with pytest.raises(ValueError, match="unknown TestbedParams fields: bogus"):
        TestbedParams.from_dict({"bogus": 1.0})
    pl = TestbedPlant(TestbedParams())
    with pytest.raises(ValueError, match=r"input Vr = nan is not finite at t = 0"):
        pl.step([0.0, float("nan"), 0.0, 0.0], [0.0] * 4, 0.1)
    with pytest.raises(ValueError, match="step size"):
        pl.step([0.0] * 4, [0.0] * 4, 0.0)


def test_params_dict_round_trip():
    p = TestbedParams().with_(tau_motor=0.05)
    assert TestbedParams.from_dict(p.to_dict()) == p


def test_gravity_torque_is_a_restoring_pendulum_about_pitch_and_roll():
    """CG below the pivot only (everything else ideal): eq. (5) plus the pendulum term
    ``J a = m g cg_z sin(angle)`` (cg_z < 0: restoring), checked against the closed form."""
    n = NominalParams()
    p = TestbedParams.ideal(n).with_(mass=2.6, cg_z=-0.011)
    d = derive(p)
    mgl = p.mass * p.g * p.cg_z
    for th in (0.05, -0.2, 0.3):
        f = rhs([th, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0] * 4, p, d)
        assert f[3] == pytest.approx(mgl * math.sin(th) / n.Jp, rel=1e-12)
        assert f[3] * th < 0.0 and f[4] == 0.0 and f[5] == 0.0
    for ph in (0.05, -0.2):
        f = rhs([0.0, ph, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0] * 4, p, d)
        assert f[4] == pytest.approx(mgl * math.sin(ph) / n.Jr, rel=1e-12)
        assert f[4] * ph < 0.0 and f[3] == 0.0
    # CG forward of the pivot at level: the nose goes down, i.e. the way front thrust does not
    q = TestbedParams.ideal(n).with_(mass=2.6, cg_x=0.002)
    f = rhs([0.0] * 10, [0.0] * 4, q, derive(q))
    front = eq5_accelerations([1.0, 0.0, 0.0, 0.0], n)[0]
    assert f[3] == pytest.approx(q.mass * q.g * q.cg_x / n.Jp, rel=1e-12) and f[3] * front < 0.0


@pytest.mark.parametrize("change, match", [
    ({"V_bias": 0.0}, "V_bias must be positive with thrust_law='quadratic'"),
    ({"yaw_ref_voltage": 0.0}, "yaw_ref_voltage must be positive with thrust_law='quadratic'"),
    ({"kf_bias": 0.0}, "kf_bias must be positive"),
    ({"kf_yaw": -0.1}, "kf_yaw must be positive"),
    ({"reverse_ratio": -1.0}, "reverse_ratio must not be negative")])
def test_thrust_law_parameters_that_would_divide_by_zero_are_named(change, match):
    """These used to pass validation and fail later in derive() with a bare ZeroDivisionError."""
    with pytest.raises(ValueError, match=match):
        TestbedParams().with_(**change)
    TestbedParams.ideal().with_(V_bias=0.0, yaw_ref_voltage=0.0)  # fine with the linear law


def test_fmu_names_a_bad_params_json_and_refuses_to_step_uninitialised(fmu_dir):
    from fmpy.fmi1 import FMICallException
    from helpers.fmi import open_fmu2, texts as _texts

    for value, match in (("{oops", "parameter params_json is not valid JSON"),
                         ('{"V_bias": 0.0}', "V_bias must be positive")):
        fmu, vr, msgs = open_fmu2(fmu_dir / "QuadrotorTestbed.fmu")
        try:
            fmu.setString([vr["params_json"]], [value])
            with pytest.raises(FMICallException) as exc:
                fmu.exitInitializationMode()
            assert exc.value.status == 3
            assert any(match in m for m in _texts(msgs)), _texts(msgs)
            with pytest.raises(FMICallException):
                fmu.doStep(0.0, 0.1)
            # refused by the shell's FMI state machine (as by the native layer) or by the plant itself
            assert any("plant not initialised" in m or "fmi2DoStep called in the wrong state" in m
                       for m in _texts(msgs)), _texts(msgs)
        finally:
            fmu.freeInstance()


def test_from_dict_refuses_wrong_json_types_by_name():
    """params_json values of the wrong JSON type are named (the native flavour says the same)."""
    with pytest.raises(ValueError, match=r"invalid TestbedParams: Jp must be a number, got a string; "
                                         r"thrust_law must be a string, got a number; body_gyro must be true or "
                                         r"false, got a number; pitch_stops_deg must be an array of 2 numbers"):
        TestbedParams.from_dict({"Jp": "x", "thrust_law": 1, "body_gyro": 1, "pitch_stops_deg": [1]})
    p = TestbedParams.from_dict({"Jp": 1, "pitch_stops_deg": [0, 40]})
    assert p.Jp == 1.0 and isinstance(p.Jp, float) and p.pitch_stops_deg == (0.0, 40.0)
    with pytest.raises(ValueError, match="Lf = inf is not finite"):
        TestbedParams.from_dict({"Lf": 10 ** 400})


def test_values_that_would_divide_by_zero_later_are_named():
    with pytest.raises(ValueError, match="inertia matrix is not positive definite"):
        TestbedParams(Jxy=0.1)
    with pytest.raises(ValueError, match="V_bias = 1e-300 with v_deadzone = 1.0: the soft dead zone leaves no "
                                         "thrust slope"):
        TestbedParams(V_bias=1e-300)
    # a valid inertia with products: derive's cofactor inverse is the matrix inverse
    p = TestbedParams()
    d = derive(p)
    J = np.array([[p.Jr, -p.Jxy, -p.Jxz], [-p.Jxy, p.Jp, -p.Jyz], [-p.Jxz, -p.Jyz, p.Jy]])
    Ji = np.array([[d.i00, d.i01, d.i02], [d.i01, d.i11, d.i12], [d.i02, d.i12, d.i22]])
    assert np.abs(Ji @ J - np.eye(3)).max() < 1e-14


def test_a_step_that_would_never_end_and_absurd_noise_are_errors():
    from plant_model.testbed import PlantDivergedError

    pl = TestbedPlant(TestbedParams())
    with pytest.raises(ValueError, match="would need more than 1000000 RK4 substeps"):
        pl.step([0.0] * 4, [0.0] * 4, 1e5)
    with pytest.raises(PlantDivergedError, match="measured pitch = .* is not finite at t = 0"):
        TestbedPlant(TestbedParams(quantization_deg=1e-320))


def test_noise_streams_are_the_portable_generator_by_purpose():
    """Sensor noise: prng.Stream(seed, 1), 3 normals per measurement; turbulence: Stream(seed, 2)."""
    p = TestbedParams().with_(quantization_deg=0.0, turbulence_rms=0.0)
    pl = TestbedPlant(p, seed=-3)
    g = Stream(-3, 1)
    e = g.normals(3)
    assert pl.y_meas == [a + p.noise_std_deg * x for a, x in zip(pl.angles_deg, e)]
