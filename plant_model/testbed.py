"""Truth model of the 3-DOF quadrotor testbed (Wu et al. 2013), pure core.

State vector (SI, relative to the horizontal posture)::

    x = [theta, phi, psi, theta_dot, phi_dot, psi_dot, F_f, F_r, F_l, F_b]

``theta`` is pitch (about Y), ``phi`` roll (about X), ``psi`` yaw (about Z);
``F_*`` are the thrusts [N] of the front, right, left and back (yaw) rotors.
The motor voltage sets a steady rotor speed (soft dead zone), the speed a
steady thrust (quadratic, weaker in reverse), and the thrust follows it with
a first-order lag ``tau_motor`` (docs/design.md section 2, effect 2). Rotor speeds for the
gyroscopic torque are recovered from the thrusts. Putting the lag on the
thrust keeps the forcing a single exponential inside a step, which RK4
integrates accurately with few substeps.

Inputs are the four command voltages ``V = [Vf, Vr, Vl, Vb]`` (deviations
from the motor driver's bias, docs/design.md section 2) plus additive disturbance
voltages ``dV``. The motor driver applies::

    v_motor = V_bias + clip(V + dV, -Vmax, Vmax) + turbulence   (V_bias = 0 for Vb)

Body rates are approximated by the Euler-angle rates (the universal joint
keeps pitch and roll within +-22 deg); the approximation is part of the truth
model, not an error of it. Integration: classic RK4 with the inputs held over
the communication step (zero-order hold), at most ``max_substep`` per
substep; ``tests/test_plant_testbed.py`` shows the error against
``solve_ivp(rtol=1e-10)`` stays below 1e-3 deg.

Noise: the portable generator :class:`prng.Stream` (bit-identical in C), one
stream per purpose, keyed by the ``seed``:

* purpose 1 (:data:`PURPOSE_SENSOR`), sensor noise: 3 normals per measurement,
  in the order pitch, roll, yaw; one measurement at reset (t0) and one after
  every step (drawn only while ``noise_std_deg > 0``);
* purpose 2 (:data:`PURPOSE_TURBULENCE`), turbulence: 4 normals per step, in
  the order Vf, Vr, Vl, Vb (drawn only while ``turbulence_rms > 0``), after the
  state has advanced (the new value acts over the next step).

The native twin ``native/models/QuadrotorTestbed.c`` runs the same floating-point
operations in the same order (same libm), so both give identical trajectories.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

from prng import Stream

from .params import ENCODER_ZERO_DEG, TestbedParams, inertia_cofactors, thrust_slope_denominator

DEG = math.pi / 180.0
STATE_NAMES = ("pitch", "roll", "yaw", "pitch_rate", "roll_rate", "yaw_rate",
               "F_f", "F_r", "F_l", "F_b")
INPUT_NAMES = ("Vf", "Vr", "Vl", "Vb")
ANGLE_NAMES = ("pitch", "roll", "yaw")
PURPOSE_SENSOR = 1  #: prng purpose of the sensor noise stream
PURPOSE_TURBULENCE = 2  #: prng purpose of the turbulence stream
MAX_SUBSTEPS = 1000000  #: a step needing more RK4 substeps is refused (it would never end)


class PlantDivergedError(ArithmeticError):
    """The truth model produced a non-finite state (names the state and time)."""


def _softdz(v: float, w: float) -> float:
    """Soft dead zone: ``v - w tanh(v/w)``; slope 0 at 0 and 1 far from it."""
    if w <= 0.0:
        return v
    return v - w * math.tanh(v / w)


@dataclass(frozen=True)
class _Derived:
    """Constants derived once from :class:`TestbedParams` (plain floats for speed)."""

    ct: float  # thrust coefficient of horizontal rotors, F = ct w|w| (or kf w)
    ctb: float  # same, yaw rotor
    quadratic: bool
    rev: float
    i00: float  # inverse inertia, XYZ order (roll X, pitch Y, yaw Z)
    i01: float
    i02: float
    i11: float
    i12: float
    i22: float
    Jxx: float
    Jyy: float
    Jzz: float
    Jxy: float
    Jxz: float
    Jyz: float
    mgx: float  # m g times cg coordinates
    mgy: float
    mgz: float
    stops: tuple  # ((lo, hi) rad) for pitch, roll, yaw
    inv_tau: float


def derive(p: TestbedParams) -> _Derived:
    if p.thrust_law == "quadratic":
        # slope kf at the bias of F = ct g|g|, g = soft dead zone: ct = kf / (2 g g')
        ct = p.kf_bias / thrust_slope_denominator(p.V_bias, p.v_deadzone)
        ctb = p.kf_yaw / thrust_slope_denominator(p.yaw_ref_voltage, p.v_deadzone_yaw)
    else:
        ct, ctb = p.kf_bias, p.kf_yaw
    # inverse inertia in XYZ order (X roll, Y pitch, Z yaw) of
    # J = [[Jr, -Jxy, -Jxz], [-Jxy, Jp, -Jyz], [-Jxz, -Jyz, Jy]]: adjugate / determinant,
    # plain floats in a fixed order (C runs the same; numpy's LAPACK inverse it could not)
    if p.Jxy == 0.0 and p.Jxz == 0.0 and p.Jyz == 0.0:
        Ji = ((1.0 / p.Jr, 0.0, 0.0), (0.0, 1.0 / p.Jp, 0.0), (0.0, 0.0, 1.0 / p.Jy))
    else:
        c00, c01, c02, c11, c12, c22, det = inertia_cofactors(p.Jr, p.Jp, p.Jy, p.Jxy, p.Jxz, p.Jyz)
        Ji = ((c00 / det, c01 / det, c02 / det), (c01 / det, c11 / det, c12 / det),
              (c02 / det, c12 / det, c22 / det))
    z0p, z0r, z0y = ENCODER_ZERO_DEG
    stops = tuple(((lo - z) * DEG, (hi - z) * DEG) for (lo, hi), z in
                  ((p.pitch_stops_deg, z0p), (p.roll_stops_deg, z0r), (p.yaw_stops_deg, z0y)))
    mg = p.mass * p.g
    return _Derived(
        ct=ct, ctb=ctb, quadratic=p.thrust_law == "quadratic", rev=p.reverse_ratio,
        i00=Ji[0][0], i01=Ji[0][1], i02=Ji[0][2], i11=Ji[1][1], i12=Ji[1][2], i22=Ji[2][2],
        Jxx=p.Jr, Jyy=p.Jp, Jzz=p.Jy, Jxy=-p.Jxy, Jxz=-p.Jxz, Jyz=-p.Jyz,
        mgx=mg * p.cg_x, mgy=mg * p.cg_y, mgz=mg * p.cg_z,
        stops=stops, inv_tau=(1.0 / p.tau_motor) if p.tau_motor > 0 else 0.0,
    )


def motor_speed_command(v_motor: Sequence[float], p: TestbedParams) -> tuple[float, float, float, float]:
    """Steady rotor speed [V-equivalent] for each motor voltage (soft dead zone)."""
    return (_softdz(v_motor[0], p.v_deadzone), _softdz(v_motor[1], p.v_deadzone),
            _softdz(v_motor[2], p.v_deadzone), _softdz(v_motor[3], p.v_deadzone_yaw))


def thrust(w: float, c: float, d: _Derived) -> float:
    """Rotor thrust [N] for rotor speed ``w`` [V-equivalent]."""
    if not d.quadratic:
        return c * w
    f = c * w * abs(w)
    return f if w >= 0.0 else d.rev * f


def rotor_speed(F: float, c: float, d: _Derived) -> float:
    """Rotor speed [V-equivalent] behind thrust ``F``, for the gyroscopic torque.

    Inverse of :func:`thrust`, regularised below 0.5 V of rotor speed so it
    stays smooth through zero thrust (an exact square root has an infinite
    slope there, which would cost the integrator its order at every thrust
    reversal of the yaw rotor).
    """
    if not d.quadratic:
        return F / c
    k = c if F >= 0.0 else d.rev * c
    return F / math.sqrt(k * (abs(F) + 0.25 * k))


def thrust_command(v_motor: Sequence[float], p: TestbedParams, d: _Derived) -> list[float]:
    """Steady thrusts [N] produced by the four motor voltages."""
    w = motor_speed_command(v_motor, p)
    return [thrust(w[0], d.ct, d), thrust(w[1], d.ct, d), thrust(w[2], d.ct, d), thrust(w[3], d.ctb, d)]


def _stop_torque(angle: float, rate: float, lo: float, hi: float, k: float, lam: float) -> float:
    """Hunt-Crossley contact torque of a mechanical stop (0 when not in contact).

    ``k dlt^1.5 (1 +- lam rate)``, with ``dlt^1.5`` as ``dlt sqrt(dlt)`` (same in C; never
    raises on overflow as ``**`` does: a diverging state ends in the non-finite check).
    """
    if angle > hi:
        dlt = angle - hi
        f = k * (dlt * math.sqrt(dlt)) * (1.0 + lam * rate)
        return -f if f > 0.0 else 0.0
    if angle < lo:
        dlt = lo - angle
        f = k * (dlt * math.sqrt(dlt)) * (1.0 - lam * rate)
        return f if f > 0.0 else 0.0
    return 0.0


def body_rhs(x: Sequence[float], F: Sequence[float], p: TestbedParams, d: _Derived) -> list[float]:
    """Derivative of the 6 body states ``[theta, phi, psi, rates]`` at rotor thrusts ``F`` [N]."""
    th, ph, ps, thd, phd, psd = x
    Ff, Fr, Fl, Fb = F
    # thrust torques (XYZ: X roll, Y pitch, Z yaw)
    tx = p.La * (Fr - Fl)
    ty = p.Lc * (Fr + Fl) - p.Lf * Ff + p.spin_b * p.kappa_yaw * Fb
    tz = p.Lb * Fb - p.kappa * (p.spin_f * Ff + p.spin_r * Fr + p.spin_l * Fl)
    # gravity: r_cg x m g_body, g_body = g (sin th, -cos th sin ph, -cos th cos ph)
    if d.mgx != 0.0 or d.mgy != 0.0 or d.mgz != 0.0:
        # (sin/cos of inf raise in Python; C gives nan: do the same, so divergence is one check)
        sth, cth = (math.sin(th), math.cos(th)) if th - th == 0.0 else (math.nan, math.nan)
        sph, cph = (math.sin(ph), math.cos(ph)) if ph - ph == 0.0 else (math.nan, math.nan)
        gx, gy, gz = sth, -cth * sph, -cth * cph
        tx += d.mgy * gz - d.mgz * gy
        ty += d.mgz * gx - d.mgx * gz
        tz += d.mgx * gy - d.mgy * gx
    # pivot friction: viscous + smooth Coulomb
    cw = p.coulomb_width
    if cw > 0.0:
        ty -= p.b_pitch * thd + p.tc_pitch * math.tanh(thd / cw)
        tx -= p.b_roll * phd + p.tc_roll * math.tanh(phd / cw)
        tz -= p.b_yaw * psd + p.tc_yaw * math.tanh(psd / cw)
    else:
        ty -= p.b_pitch * thd
        tx -= p.b_roll * phd
        tz -= p.b_yaw * psd
    # mechanical stops
    (plo, phi_), (rlo, rhi), (ylo, yhi) = d.stops
    k, lam = p.stop_stiffness, p.stop_damping
    ty += _stop_torque(th, thd, plo, phi_, k, lam)
    tx += _stop_torque(ph, phd, rlo, rhi, k, lam)
    tz += _stop_torque(ps, psd, ylo, yhi, k, lam)
    # gyroscopic torques: -Omega x (J Omega + H_rotor)
    ox, oy, oz = phd, thd, psd
    hx = hy = hz = 0.0
    if p.body_gyro:
        hx = d.Jxx * ox + d.Jxy * oy + d.Jxz * oz
        hy = d.Jxy * ox + d.Jyy * oy + d.Jyz * oz
        hz = d.Jxz * ox + d.Jyz * oy + d.Jzz * oz
    if p.h_rotor != 0.0:
        ct = d.ct
        hy -= p.h_rotor * p.spin_b * rotor_speed(Fb, d.ctb, d)
        hz += p.h_rotor * (p.spin_f * rotor_speed(Ff, ct, d) + p.spin_r * rotor_speed(Fr, ct, d)
                           + p.spin_l * rotor_speed(Fl, ct, d))
    if hx != 0.0 or hy != 0.0 or hz != 0.0:
        tx -= oy * hz - oz * hy
        ty -= oz * hx - ox * hz
        tz -= ox * hy - oy * hx
    ax = d.i00 * tx + d.i01 * ty + d.i02 * tz
    ay = d.i01 * tx + d.i11 * ty + d.i12 * tz
    az = d.i02 * tx + d.i12 * ty + d.i22 * tz
    return [thd, phd, psd, ay, ax, az]


def rhs(x: Sequence[float], wcmd: Sequence[float], p: TestbedParams, d: _Derived) -> list[float]:
    """Time derivative of the full 10-state ODE for held steady thrusts ``wcmd`` [N].

    This is the model's definition (used as the reference for integrator
    tests); :func:`rk4` integrates it with the linear rotor lag solved exactly.
    """
    if d.inv_tau > 0.0:
        w = x[6:10]
        dw = [(c - wi) * d.inv_tau for c, wi in zip(wcmd, w)]
    else:  # no lag: rotor speed follows the command instantly
        w = wcmd
        dw = [0.0, 0.0, 0.0, 0.0]
    return body_rhs(x[:6], w, p, d) + dw


def substep_grid(h: float, n: int, grading: float) -> list[float]:
    """Substep lengths: ``t_i = h (i/n)^grading`` (grading 1 = uniform).

    A grading above 1 puts short substeps at the start of the communication
    step, where the rotors respond to the new command (time constant
    ``tau/2`` in the thrust) and long ones where the response has settled.
    """
    ts = [h * (i / n) ** grading for i in range(n + 1)]
    ts[-1] = h
    return [b - a for a, b in zip(ts[:-1], ts[1:])]


def rk4(x: list[float], wcmd: Sequence[float], h: float, n: int, p: TestbedParams, d: _Derived,
        grading: float = 1.0) -> list[float]:
    """Advance ``x`` by ``h`` with ``n`` RK4 substeps, inputs held.

    The rotor lag is linear with a constant command inside the step, so the
    rotor speeds are taken from its exact solution
    ``F(t) = Fcmd + (F0 - Fcmd) exp(-t/tau)`` at the stage times; RK4 only
    integrates the six body states.
    """
    body = list(x[:6])
    it = d.inv_tau
    if it > 0.0:
        dev = [wi - c for wi, c in zip(x[6:10], wcmd)]
    else:
        dev = [0.0, 0.0, 0.0, 0.0]
    w0 = [c + dv for c, dv in zip(wcmd, dev)]
    for dt in (substep_grid(h, n, grading) if grading != 1.0 else [h / n] * n):
        half = 0.5 * dt
        if it > 0.0:
            e_half = math.exp(-half * it)
            dev = [dv * e_half for dv in dev]
            wm = [c + dv for c, dv in zip(wcmd, dev)]
            dev = [dv * e_half for dv in dev]
            w1 = [c + dv for c, dv in zip(wcmd, dev)]
        else:
            wm = w1 = w0
        k1 = body_rhs(body, w0, p, d)
        k2 = body_rhs([a + half * b for a, b in zip(body, k1)], wm, p, d)
        k3 = body_rhs([a + half * b for a, b in zip(body, k2)], wm, p, d)
        k4 = body_rhs([a + dt * b for a, b in zip(body, k3)], w1, p, d)
        sixth = dt / 6.0
        body = [a + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                for a, b1, b2, b3, b4 in zip(body, k1, k2, k3, k4)]
        w0 = w1
    return body + w0


def motor_voltages(V: Sequence[float], dV: Sequence[float], turb: Sequence[float],
                   p: TestbedParams) -> list[float]:
    """Motor voltages applied by the driver: bias + saturated command + turbulence."""
    vm = p.Vmax
    out = []
    for i in range(4):
        u = V[i] + dV[i]
        u = vm if u > vm else (-vm if u < -vm else u)
        bias = p.V_bias if i < 3 else 0.0
        out.append(bias + u + turb[i])
    return out


def turbulence_step(turb: Sequence[float], h: float, p: TestbedParams, rng: Stream) -> list[float]:
    """Exact discretisation over ``h`` of first-order filtered white noise
    (Ornstein-Uhlenbeck) with stationary rms ``turbulence_rms`` and time
    constant ``turbulence_tau``; one value per motor, held over the step.

    ``turb_i <- a turb_i + s e_i``, ``a = exp(-h/tau)``, ``s = rms sqrt(1 - a^2)``,
    ``e_i`` four normals of ``rng`` in motor order."""
    a = math.exp(-h / p.turbulence_tau) if p.turbulence_tau > 0 else 0.0
    s = p.turbulence_rms * math.sqrt(1.0 - a * a)
    return [a * tb + s * rng.normal() for tb in turb]


class TestbedPlant:
    """Stateful truth model of the testbed: the core the QuadrotorTestbed FMU runs.

    Parameters
    ----------
    params : TestbedParams
        Truth parameters.
    seed : int
        Seed of the sensor-noise and turbulence streams (``prng.Stream(seed, purpose)``,
        purposes :data:`PURPOSE_SENSOR` and :data:`PURPOSE_TURBULENCE`).
    initial_deg : 3 floats
        Initial (pitch, roll, yaw) in encoder degrees.
    t0 : float
        Initial time [s] (for messages).
    """

    def __init__(self, params: TestbedParams | None = None, seed: int = 0,
                 initial_deg: Sequence[float] = ENCODER_ZERO_DEG, t0: float = 0.0) -> None:
        self.params = params or TestbedParams()
        self._d = derive(self.params)
        self.seed = int(seed)
        self.reset(initial_deg, t0)

    # -- state --------------------------------------------------------------
    def reset(self, initial_deg: Sequence[float] = ENCODER_ZERO_DEG, t0: float = 0.0) -> None:
        p = self.params
        z = ENCODER_ZERO_DEG
        ang = [(float(initial_deg[i]) - z[i]) * DEG for i in range(3)]
        # rotors already spinning at the driver bias; the yaw rotor at rest
        F0 = thrust_command([p.V_bias, p.V_bias, p.V_bias, 0.0], p, self._d)
        self.x = ang + [0.0, 0.0, 0.0] + F0
        self.turb = [0.0, 0.0, 0.0, 0.0]
        self.rng_sensor = Stream(self.seed, PURPOSE_SENSOR)
        self.rng_turbulence = Stream(self.seed, PURPOSE_TURBULENCE)
        self.t = float(t0)
        self.y_meas = self._measure()

    def get_state(self) -> dict[str, Any]:
        """Complete internal state as JSON-able data (the generator streams included)."""
        return {"x": list(self.x), "turb": list(self.turb), "t": self.t,
                "y_meas": list(self.y_meas), "rng_sensor": self.rng_sensor.get_state(),
                "rng_turbulence": self.rng_turbulence.get_state()}

    def set_state(self, s: dict[str, Any]) -> None:
        self.x = [float(v) for v in s["x"]]
        self.turb = [float(v) for v in s["turb"]]
        self.t = float(s["t"])
        self.y_meas = [float(v) for v in s["y_meas"]]
        self.rng_sensor = Stream()
        self.rng_sensor.set_state(s["rng_sensor"])
        self.rng_turbulence = Stream()
        self.rng_turbulence.set_state(s["rng_turbulence"])

    # -- outputs ------------------------------------------------------------
    @property
    def angles_deg(self) -> tuple[float, float, float]:
        """True (noise-free) angles in encoder degrees."""
        z = ENCODER_ZERO_DEG
        return (self.x[0] / DEG + z[0], self.x[1] / DEG + z[1], self.x[2] / DEG + z[2])

    def stop_contact(self) -> bool:
        """True when any axis is beyond a mechanical stop."""
        return any(not (lo <= self.x[i] <= hi) for i, (lo, hi) in enumerate(self._d.stops))

    def _measure(self) -> list[float]:
        """``y = q floor((angle + std e) / q + 0.5)`` (e: 3 normals of the sensor stream).

        Raises PlantDivergedError if a measurement would not be finite (absurd noise or
        quantization parameters): an output is never inf or nan.
        """
        p = self.params
        ang = list(self.angles_deg)
        s = p.noise_std_deg
        if s > 0.0:
            rng = self.rng_sensor
            ang = [a + s * rng.normal() for a in ang]
        q = p.quantization_deg
        out = []
        for name, a in zip(ANGLE_NAMES, ang):
            r = a / q + 0.5 if q > 0.0 else a
            if not math.isfinite(r):
                raise PlantDivergedError(f"measured {name} = {a!r} (quantization {q!r} deg) is not finite "
                                         f"at t = {self.t:.6g} s")
            out.append(q * math.floor(r) if q > 0.0 else a)
        return out

    # -- dynamics -----------------------------------------------------------
    def step(self, V: Sequence[float], dV: Sequence[float], h: float) -> list[float]:
        """Advance by ``h`` seconds with voltages held; returns the new measurement.

        Raises
        ------
        ValueError
            If an input or ``h`` is not finite (or ``h <= 0``).
        PlantDivergedError
            If the state becomes non-finite.
        """
        if not (h > 0.0 and math.isfinite(h)):
            raise ValueError(f"step size h = {h!r} must be positive and finite")
        for name, v in zip(INPUT_NAMES, V):
            if not math.isfinite(v):
                raise ValueError(f"input {name} = {v!r} is not finite at t = {self.t:.6g} s")
        for name, v in zip(INPUT_NAMES, dV):
            if not math.isfinite(v):
                raise ValueError(f"input d{name} = {v!r} is not finite at t = {self.t:.6g} s")
        p = self.params
        r = h / p.max_substep - 1e-9
        if not r <= MAX_SUBSTEPS:
            raise ValueError(f"step size h = {h!r} would need more than {MAX_SUBSTEPS} RK4 substeps "
                             f"of max_substep = {p.max_substep!r} s")
        vm = motor_voltages(V, dV, self.turb, p)
        Fcmd = thrust_command(vm, p, self._d)
        n = max(1, math.ceil(r))
        x = rk4(self.x, Fcmd, h, n, p, self._d)
        for name, v in zip(STATE_NAMES, x):
            if not math.isfinite(v):
                raise PlantDivergedError(f"state {name} = {v!r} is not finite at t = {self.t + h:.6g} s")
        self.x = x
        if p.turbulence_rms > 0.0:
            self.turb = turbulence_step(self.turb, h, p, self.rng_turbulence)
        self.t += h
        self.y_meas = self._measure()
        return self.y_meas


def trim(params: TestbedParams, pitch_deg: float, roll_deg: float,
         yaw_rate: float = 0.0) -> tuple[list[float], float]:
    """Steady command voltages holding a posture (no turbulence).

    Solves for ``V = [Vf, Vr, Vl, Vb]`` with zero angular acceleration; the
    fourth condition that fixes the split among the three horizontal rotors
    is ``Vf + Vr + Vl = 0`` (a weighted residual, met exactly because the
    system is square). Returns ``(V, residual_norm)``. Used by tests and for
    documenting the calibration.
    """
    import numpy as np
    from scipy.optimize import least_squares

    d = derive(params)
    z = ENCODER_ZERO_DEG
    th, ph = (pitch_deg - z[0]) * DEG, (roll_deg - z[1]) * DEG

    def res(V):
        vm = motor_voltages(V, [0.0] * 4, [0.0] * 4, params)
        F = thrust_command(vm, params, d)
        x = [th, ph, 0.0, 0.0, 0.0, yaw_rate] + F
        f = rhs(x, F, params, d)
        return [f[3], f[4], f[5], 1e-3 * (V[0] + V[1] + V[2])]

    sol = least_squares(res, x0=[0.0, 0.0, 0.0, 4.0], xtol=1e-14, ftol=1e-14, gtol=1e-14)
    return [float(v) for v in sol.x], float(np.linalg.norm(sol.fun[:3]))
