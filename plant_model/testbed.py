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

Mechanical stops (docs/design.md section 2, effect 8) are rigid and inelastic.
Each axis is *free* or *resting* on its lower or upper stop (``mode`` -1 / +1):

* a free axis that reaches a stop is reset to it with rate 0 (an inelastic
  impact, a state event); it then rests on the stop if its acceleration with
  rate 0 points into the stop, else it stays free;
* on the resting axes ``L`` the stops apply reaction torques ``lam`` that keep
  their acceleration at 0: with ``a = Minv (tau + E lam)`` (``Minv`` the
  inverse inertia of :func:`body_rhs`, axis order pitch, roll, yaw),
  ``Minv_LL lam = -(Minv tau)_L`` (:func:`_solve`, Gaussian elimination
  without pivoting: ``Minv_LL`` is positive definite); the other axes'
  accelerations include the reaction; a resting axis's angle and rate
  derivatives are exactly 0 (:func:`constrain`);
* a resting axis whose reaction would pull (``-mode lam < 0``) is released,
  the most pulling first, and the set is iterated until consistent
  (:func:`resolve_modes`).

The Co-Simulation integrator (:func:`integrate`) keeps the RK4 substeps of
:func:`rk4` (bit-identical while no axis touches a stop); releases are checked
at the start of each substep; after each substep every free axis is checked
for a crossing and every resting axis for a pulling reaction; such an event is
located inside the substep by a bisection of the substep length
(:data:`BISECTIONS` steps, each re-running the substep from its start), the
impacts are reset, the resting set resolved, and the rest of the substep is
integrated (several events per substep, at most :data:`MAX_EVENTS_PER_SUBSTEP`). An initial angle beyond
a stop starts on the stop (resting; the first substep releases it if the
torque points away). ``stop_contact()`` is true when an axis hit or rested on
a stop during the last step. The native twin's Model Exchange interface
integrates the same right-hand side with the stops as state events.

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
BISECTIONS = 60  #: bisection steps locating a stop impact inside an RK4 substep
MAX_EVENTS_PER_SUBSTEP = 16  #: more events in one substep are handled at its end, unlocated
MAX_MODE_ITERATIONS = 12  #: bound of the resting-set iteration (resolve_modes)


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
    minv: tuple  # inverse inertia in axis order (pitch, roll, yaw), 3 x 3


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
        # axis order: pitch = Y (index 1), roll = X (0), yaw = Z (2)
        minv=((Ji[1][1], Ji[0][1], Ji[1][2]), (Ji[0][1], Ji[0][0], Ji[0][2]), (Ji[1][2], Ji[0][2], Ji[2][2])),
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


def body_rhs(x: Sequence[float], F: Sequence[float], p: TestbedParams, d: _Derived) -> list[float]:
    """Derivative of the 6 body states ``[theta, phi, psi, rates]`` at rotor thrusts ``F`` [N],
    every axis free (the stops' reactions are added by :func:`constrain`)."""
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


def _solve(A: list[list[float]], b: list[float]) -> list[float]:
    """Solve ``A x = b`` (n <= 3, ``A`` positive definite): Gaussian elimination without
    pivoting, then back substitution; plain floats in a fixed order (C does the same)."""
    n = len(b)
    A = [list(r) for r in A]
    b = list(b)
    for k in range(n):
        for i in range(k + 1, n):
            f = A[i][k] / A[k][k]
            for j in range(k + 1, n):
                A[i][j] = A[i][j] - f * A[k][j]
            b[i] = b[i] - f * b[k]
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc = acc - A[i][j] * x[j]
        x[i] = acc / A[i][i]
    return x


def constrain(f: list[float], mode: Sequence[int], d: _Derived) -> tuple[list[float], list[float]]:
    """The body derivative ``f`` (free, from :func:`body_rhs`) with the stops' reactions on
    the resting axes (``mode[i]`` -1 lower stop, +1 upper, 0 free): returns the constrained
    derivative and the reaction torques ``lam`` [N m] (0 on free axes).

    ``Minv_LL lam_L = -a_L``; ``a_i += sum_L Minv_iL lam_L`` on the free axes (in the order of
    L); angle and rate derivatives of a resting axis are exactly 0. ``f`` itself when every
    axis is free (the no-contact arithmetic is :func:`body_rhs`'s alone).
    """
    lam = [0.0, 0.0, 0.0]
    if mode[0] == 0 and mode[1] == 0 and mode[2] == 0:
        return f, lam
    L = [i for i in range(3) if mode[i] != 0]
    mi = d.minv
    sol = _solve([[mi[r][c] for c in L] for r in L], [-f[3 + r] for r in L])
    out = list(f)
    for i in range(3):
        if mode[i] != 0:
            out[i] = 0.0
            out[3 + i] = 0.0
        else:
            acc = f[3 + i]
            for r, l in enumerate(L):
                acc = acc + mi[i][l] * sol[r]
            out[3 + i] = acc
    for r, l in enumerate(L):
        lam[l] = sol[r]
    return out, lam


def body_rhs_modes(x: Sequence[float], F: Sequence[float], mode: Sequence[int], p: TestbedParams,
                   d: _Derived) -> tuple[list[float], list[float]]:
    """:func:`body_rhs` with the resting axes' reactions (:func:`constrain`): ``(f, lam)``."""
    return constrain(body_rhs(x, F, p, d), mode, d)


def resolve_modes(body: Sequence[float], F: Sequence[float], mode: Sequence[int], cand: Sequence[int],
                  p: TestbedParams, d: _Derived) -> list[int]:
    """A consistent resting set at the body state ``body`` and thrusts ``F``.

    ``cand[i]`` (-1 / +1) marks a free axis just reset onto its lower / upper stop (rate 0):
    it rests if its acceleration (with the other resting axes' reactions) points into the
    stop or is 0. A resting axis whose reaction pulls (``-mode lam < 0``) is released, the
    most pulling first (lowest index on ties), and is no candidate any more. Repeated until
    nothing changes (at most :data:`MAX_MODE_ITERATIONS` times).
    """
    mode = list(mode)
    cand = list(cand)
    for _ in range(MAX_MODE_ITERATIONS):
        f, lam = body_rhs_modes(body, F, mode, p, d)
        worst, wi = 0.0, -1
        for i in range(3):
            if mode[i] != 0:
                z = -mode[i] * lam[i]
                if z < worst:
                    worst, wi = z, i
        if wi >= 0:
            mode[wi] = 0
            cand[wi] = 0
            continue
        changed = False
        for i in range(3):
            if mode[i] == 0 and cand[i] != 0 and cand[i] * f[3 + i] >= 0.0:
                mode[i] = cand[i]
                changed = True
        if not changed:
            break
    return mode


def rhs(x: Sequence[float], wcmd: Sequence[float], p: TestbedParams, d: _Derived,
        mode: Sequence[int] = (0, 0, 0)) -> list[float]:
    """Time derivative of the full 10-state ODE for held steady thrusts ``wcmd`` [N].

    This is the model's definition (used as the reference for integrator
    tests, and the right-hand side of the native Model Exchange interface);
    :func:`rk4` integrates it with the linear rotor lag solved exactly.
    ``mode``: the resting modes of the axes (:func:`constrain`).
    """
    if d.inv_tau > 0.0:
        w = x[6:10]
        dw = [(c - wi) * d.inv_tau for c, wi in zip(wcmd, w)]
    else:  # no lag: rotor speed follows the command instantly
        w = wcmd
        dw = [0.0, 0.0, 0.0, 0.0]
    return body_rhs_modes(x[:6], w, mode, p, d)[0] + dw


def rk4(x: list[float], wcmd: Sequence[float], h: float, n: int, p: TestbedParams, d: _Derived) -> list[float]:
    """Advance ``x`` by ``h`` with ``n`` equal RK4 substeps, inputs held.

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
    dt = h / n
    for _ in range(n):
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


def _substep(body: list[float], dev: list[float], w0: list[float], wcmd: Sequence[float], s: float,
             mode: Sequence[int], p: TestbedParams, d: _Derived) -> tuple[list[float], list[float], list[float]]:
    """One RK4 substep of length ``s`` from ``body`` with the rotor deviation ``dev`` from
    ``wcmd`` (thrusts ``w0 = wcmd + dev``), the resting modes held: ``(body, dev, w)`` at its
    end. The same operations as one substep of :func:`rk4` (free axes: identical values)."""
    it = d.inv_tau
    half = 0.5 * s
    if it > 0.0:
        e_half = math.exp(-half * it)
        dev = [dv * e_half for dv in dev]
        wm = [c + dv for c, dv in zip(wcmd, dev)]
        dev = [dv * e_half for dv in dev]
        w1 = [c + dv for c, dv in zip(wcmd, dev)]
    else:
        wm = w1 = w0
    k1 = constrain(body_rhs(body, w0, p, d), mode, d)[0]
    k2 = constrain(body_rhs([a + half * b for a, b in zip(body, k1)], wm, p, d), mode, d)[0]
    k3 = constrain(body_rhs([a + half * b for a, b in zip(body, k2)], wm, p, d), mode, d)[0]
    k4 = constrain(body_rhs([a + s * b for a, b in zip(body, k3)], w1, p, d), mode, d)[0]
    sixth = s / 6.0
    body = [a + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(body, k1, k2, k3, k4)]
    return body, dev, w1


def _crossed(body: Sequence[float], mode: Sequence[int], stops) -> list[int] | None:
    """Free axes beyond a stop: -1 below the lower, +1 above the upper, 0 else; None if none."""
    out = None
    for i in range(3):
        if mode[i] == 0:
            a = body[i]
            lo, hi = stops[i]
            if a < lo or a > hi:
                if out is None:
                    out = [0, 0, 0]
                out[i] = -1 if a < lo else 1
    return out


def _impact(body: list[float], cr: Sequence[int], d: _Derived) -> None:
    """Inelastic impact of the axes in ``cr``: angle := stop, rate := 0 (in place)."""
    for i in range(3):
        if cr[i] != 0:
            body[i] = d.stops[i][0] if cr[i] < 0 else d.stops[i][1]
            body[3 + i] = 0.0


def _pulling(body: Sequence[float], w: Sequence[float], mode: Sequence[int], p: TestbedParams,
             d: _Derived) -> bool:
    """Whether a resting axis's reaction pulls at ``body`` and thrusts ``w`` (a release is due)."""
    if mode[0] == 0 and mode[1] == 0 and mode[2] == 0:
        return False
    lam = body_rhs_modes(body, w, mode, p, d)[1]
    return any(mode[i] != 0 and -mode[i] * lam[i] < 0.0 for i in range(3))


def integrate(x: list[float], mode: Sequence[int], wcmd: Sequence[float], h: float, n: int,
              p: TestbedParams, d: _Derived) -> tuple[list[float], list[int], bool, int]:
    """Advance ``x`` by ``h`` with ``n`` uniform RK4 substeps, inputs held, with the rigid stops.

    Before each substep the resting set is made consistent (releases); after it, an event is
    due if a free axis is beyond a stop (impact) or a resting axis's reaction pulls (release):
    it is located by bisecting the substep length (each try re-runs the substep from its start),
    the impacts are reset, the resting set is resolved, and the rest of the substep follows.

    Returns ``(x, mode, contact, events)``: the new state, the resting modes, whether an
    axis hit or rested on a stop during the step, and the number of impacts. Equal to
    :func:`rk4` bit for bit while no axis touches a stop.
    """
    body = list(x[:6])
    it = d.inv_tau
    if it > 0.0:
        dev = [wi - c for wi, c in zip(x[6:10], wcmd)]
    else:
        dev = [0.0, 0.0, 0.0, 0.0]
    w0 = [c + dv for c, dv in zip(wcmd, dev)]
    mode = list(mode)
    contact = mode[0] != 0 or mode[1] != 0 or mode[2] != 0
    events = 0
    stops = d.stops
    dt = h / n
    for _ in range(n):
        if mode[0] != 0 or mode[1] != 0 or mode[2] != 0:  # releases at the start of each substep
            mode = resolve_modes(body, w0, mode, (0, 0, 0), p, d)
        b1, dev1, w1 = _substep(body, dev, w0, wcmd, dt, mode, p, d)
        cr = _crossed(b1, mode, stops)
        rel = _pulling(b1, w1, mode, p, d)
        rem = dt
        k = 0
        while cr is not None or rel:  # locate the event in [0, rem] from (body, dev, w0)
            contact = True
            if k < MAX_EVENTS_PER_SUBSTEP:
                lo, hi = 0.0, rem
                for _ in range(BISECTIONS):
                    mid = 0.5 * (lo + hi)
                    bm, dm, wm = _substep(body, dev, w0, wcmd, mid, mode, p, d)
                    cm = _crossed(bm, mode, stops)
                    if cm is not None or _pulling(bm, wm, mode, p, d):
                        hi, b1, dev1, w1, cr = mid, bm, dm, wm, cm
                    else:
                        lo = mid
            else:  # too many: handled at the end of the substep, unlocated
                hi = rem
            if cr is not None:
                _impact(b1, cr, d)
                events += 1
            mode = resolve_modes(b1, w1, mode, cr if cr is not None else (0, 0, 0), p, d)
            k += 1
            rem = rem - hi
            body, dev, w0 = b1, dev1, w1
            if not rem > 0.0 or k > MAX_EVENTS_PER_SUBSTEP:
                break
            b1, dev1, w1 = _substep(body, dev, w0, wcmd, rem, mode, p, d)
            cr = _crossed(b1, mode, stops)
            rel = _pulling(b1, w1, mode, p, d)
        body, dev, w0 = b1, dev1, w1
        if mode[0] != 0 or mode[1] != 0 or mode[2] != 0:
            contact = True
    return body + w0, mode, contact, events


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
        # an initial angle beyond a stop starts on the stop, resting (released by the first
        # substep if the torque points away)
        self.mode = [0, 0, 0]
        for i, (lo, hi) in enumerate(self._d.stops):
            if ang[i] < lo:
                ang[i], self.mode[i] = lo, -1
            elif ang[i] > hi:
                ang[i], self.mode[i] = hi, 1
        self.x = ang + [0.0, 0.0, 0.0] + F0
        self.contact = self.mode != [0, 0, 0]
        self.events = 0
        self.turb = [0.0, 0.0, 0.0, 0.0]
        self.rng_sensor = Stream(self.seed, PURPOSE_SENSOR)
        self.rng_turbulence = Stream(self.seed, PURPOSE_TURBULENCE)
        self.t = float(t0)
        self.y_meas = self._measure()

    def get_state(self) -> dict[str, Any]:
        """Complete internal state as JSON-able data (the generator streams included)."""
        return {"x": list(self.x), "mode": list(self.mode), "contact": self.contact, "events": self.events,
                "turb": list(self.turb), "t": self.t,
                "y_meas": list(self.y_meas), "rng_sensor": self.rng_sensor.get_state(),
                "rng_turbulence": self.rng_turbulence.get_state()}

    def set_state(self, s: dict[str, Any]) -> None:
        self.x = [float(v) for v in s["x"]]
        self.mode = [int(v) for v in s["mode"]]
        self.contact = bool(s["contact"])
        self.events = int(s["events"])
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
        """True when an axis hit or rested on a mechanical stop during the last step (after
        reset: when an axis starts on a stop)."""
        return self.contact

    @property
    def resting(self) -> tuple[int, int, int]:
        """Resting modes of (pitch, roll, yaw): -1 on the lower stop, +1 on the upper, 0 free."""
        return tuple(self.mode)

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
        x, mode, contact, events = integrate(self.x, self.mode, Fcmd, h, n, p, self._d)
        for name, v in zip(STATE_NAMES, x):
            if not math.isfinite(v):
                raise PlantDivergedError(f"state {name} = {v!r} is not finite at t = {self.t + h:.6g} s")
        self.x = x
        self.mode, self.contact, self.events = mode, contact, self.events + events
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
