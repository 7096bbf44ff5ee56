"""Nonlinear 12-state quadrotor of Islam et al., eq. (1)-(13), and its hover linearisation.

Runtime code: depends only on numpy, the standard library and :mod:`prng`.

State order (the paper's, ``xs = [x, y, z, xdot, ydot, zdot, phi, theta, psi, p, q, r]``,
so that the diagonal of the paper's Table 2 ``Q`` maps onto it one to one)::

    index  0  1  2    3     4     5     6     7      8    9  10 11
    name   x  y  z  xdot  ydot  zdot  phi  theta  psi   p  q  r

Inputs ``u = [U1, U2, U3, U4]``: total thrust ``U1`` [N] and body moments ``U2, U3, U4``
[N m] (roll, pitch, yaw).  The paper writes the roll/pitch inputs as forces
``u2 = kf (w4^2 - w2^2)``, ``u3 = kf (w1^2 - w3^2)`` and multiplies them by the arm
length ``l`` in eq. (8)-(9); the design contract fixes moments, so here
``U2 = l u2`` and ``U3 = l u3``.

Equations (clean reading of the garbled eq. (5)-(13); ``z`` points up)::

    xddot = ( U1 (cos phi sin theta cos psi + sin phi sin psi) - ktx xdot ) / m
    yddot = ( U1 (cos phi sin theta sin psi - sin phi cos psi) - kty ydot ) / m
    zddot = ( U1 cos phi cos theta - ktz zdot ) / m - g
    pdot  = ( U2 - krx p + (Jy - Jz) q r - Jr q Omega_r ) / Jx
    qdot  = ( U3 - kry q + (Jz - Jx) p r + Jr p Omega_r ) / Jy
    rdot  = ( U4 - krz r + (Jx - Jy) p q ) / Jz
    phidot   = p + q sin phi tan theta + r cos phi tan theta
    thetadot = q cos phi - r sin phi
    psidot   = (q sin phi + r cos phi) / cos theta

with ``Omega_r = w1 - w2 + w3 - w4`` from the rotor speeds that produce the (disturbed)
inputs through eq. (1)-(4)::

    U1 = kf (w1^2 + w2^2 + w3^2 + w4^2)       U2 = l kf (w4^2 - w2^2)
    U3 = l kf (w1^2 - w3^2)                   U4 = kM (w1^2 - w2^2 + w3^2 - w4^2)

The extraction leaves the order inside ``u3`` uncertain; ``Omega_r`` is symmetric
under ``w1 <-> w3`` (and ``w2 <-> w4``), so the dynamics do not depend on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import prng

STATE_NAMES: tuple[str, ...] = (
    "x", "y", "z", "xdot", "ydot", "zdot", "phi", "theta", "psi", "p", "q", "r",
)
#: SI unit of each state (FMI unit names)
STATE_UNITS: dict[str, str] = {"x": "m", "y": "m", "z": "m", "xdot": "m/s", "ydot": "m/s", "zdot": "m/s",
                               "phi": "rad", "theta": "rad", "psi": "rad", "p": "rad/s", "q": "rad/s", "r": "rad/s"}
INPUT_NAMES: tuple[str, ...] = ("U1", "U2", "U3", "U4")
N_STATES = 12
N_INPUTS = 4

# Index constants (paper order).
IX, IY, IZ, IXD, IYD, IZD, IPHI, ITHETA, IPSI, IP, IQ, IR = range(12)


class QuadrotorCrash(ArithmeticError):
    """The simulated quadrotor left its valid flight envelope.

    Attributes
    ----------
    state : str
        Name of the offending state (``"z"``, ``"phi"``, ``"theta"`` or ``"non-finite"``
        followed by the state name).
    value : float
        Its value at detection.
    time : float
        Simulation time [s] at the end of the step in which the crash was detected.
    """

    def __init__(self, state: str, value: float, time: float, reason: str):
        self.state = state
        self.value = value
        self.time = time
        super().__init__(f"quadrotor crash at t = {time:.6g} s: {reason} ({state} = {value:.6g})")


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical parameters of Islam et al. Table 1 plus the crash envelope.

    Attributes
    ----------
    Jx, Jy, Jz : float
        Body moments of inertia [kg m^2].
    Jr : float
        Rotor (motor) inertia [kg m^2].
    l : float
        Arm length [m].
    kf : float
        Thrust coefficient [N s^2].
    kM : float
        Moment (drag) coefficient [N m s^2].
    m : float
        Mass [kg].
    g : float
        Gravity [m/s^2].
    ktx, kty, ktz : float
        Translational (aerodynamic thrust) drag [N s/m].
    krx, kry, krz : float
        Rotational (aerodynamic moment) drag [N m s].
    z_floor : float
        A crash is declared when ``z < z_floor`` [m] (the ground, ``z`` up).
    max_tilt : float
        A crash is declared when ``|phi|`` or ``|theta|`` exceeds this [rad] (80 deg;
        eq. (13) is singular at 90 deg).
    """

    Jx: float = 7.5e-3
    Jy: float = 7.5e-3
    Jz: float = 1.3e-2
    Jr: float = 6e-5
    l: float = 0.23
    kf: float = 3.13e-5
    kM: float = 7.5e-7
    m: float = 0.65
    g: float = 9.81
    ktx: float = 0.1
    kty: float = 0.1
    ktz: float = 0.15
    krx: float = 0.1
    kry: float = 0.1
    krz: float = 0.15
    z_floor: float = 0.0
    max_tilt: float = math.radians(80.0)

    #: parameters that divide in eq. (1)-(13): must be > 0
    POSITIVE = ("Jx", "Jy", "Jz", "l", "kf", "kM", "m")

    def __post_init__(self) -> None:
        bad = [f"{k} must be > 0 (it divides in the model), got {getattr(self, k)!r}"
               for k in self.POSITIVE if not getattr(self, k) > 0.0]
        if bad:
            raise ValueError("QuadrotorParams: " + "; ".join(bad))

    @property
    def u_hover(self) -> np.ndarray:
        """Hover input ``u_ss = [m g, 0, 0, 0]``."""
        return np.array([self.m * self.g, 0.0, 0.0, 0.0])

    def to_dict(self) -> dict[str, float]:
        """JSON-able form (for FMU resources)."""
        return {k: float(v) for k, v in self.__dict__.items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "QuadrotorParams":
        return cls(**{k: float(v) for k, v in d.items()})


def rotor_speeds(u: np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """Rotor speeds ``[w1, w2, w3, w4]`` [rad/s] realising ``u`` by inverting eq. (1)-(4).

    Squared speeds that come out negative (an input the rotors cannot produce) are
    clipped to zero: rotors do not reverse.
    """
    U1, U2, U3, U4 = (float(v) for v in u)
    kf, kM, l = params.kf, params.kM, params.l
    s13 = 0.5 * (U1 / kf + U4 / kM)  # w1^2 + w3^2
    s24 = 0.5 * (U1 / kf - U4 / kM)  # w2^2 + w4^2
    d13 = U3 / (l * kf)  # w1^2 - w3^2
    d42 = U2 / (l * kf)  # w4^2 - w2^2
    w2 = np.array([0.5 * (s13 + d13), 0.5 * (s24 - d42), 0.5 * (s13 - d13), 0.5 * (s24 + d42)])
    return np.sqrt(np.maximum(w2, 0.0))


def _omega_r(U1: float, U2: float, U3: float, U4: float, p: QuadrotorParams) -> float:
    s13 = 0.5 * (U1 / p.kf + U4 / p.kM)
    s24 = 0.5 * (U1 / p.kf - U4 / p.kM)
    d13 = U3 / (p.l * p.kf)
    d42 = U2 / (p.l * p.kf)
    w1 = math.sqrt(max(0.5 * (s13 + d13), 0.0))
    w3 = math.sqrt(max(0.5 * (s13 - d13), 0.0))
    w2 = math.sqrt(max(0.5 * (s24 - d42), 0.0))
    w4 = math.sqrt(max(0.5 * (s24 + d42), 0.0))
    return w1 - w2 + w3 - w4


def f(t: float, x: np.ndarray, u: np.ndarray, params: QuadrotorParams,
      d: np.ndarray | None = None) -> np.ndarray:
    """Right-hand side ``dx/dt`` of eq. (5)-(13).

    Parameters
    ----------
    t : float
        Time [s] (unused: the plant is time invariant; kept for the ``f(t, x, u, p)``
        protocol).
    x : array (12,)
        State in the module's order.
    u : array (4,)
        Commanded ``[U1, U2, U3, U4]``.
    params : QuadrotorParams
    d : array (4,), optional
        Additive input disturbance; the plant sees ``u + d``.
    """
    P = params
    U1, U2, U3, U4 = (float(v) for v in u)
    if d is not None:
        U1 += float(d[0]); U2 += float(d[1]); U3 += float(d[2]); U4 += float(d[3])
    _, _, _, xd, yd, zd, phi, th, psi, p, q, r = (float(v) for v in x)
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(th), math.sin(th)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    Om = _omega_r(U1, U2, U3, U4, P)
    out = np.empty(12)
    out[0] = xd
    out[1] = yd
    out[2] = zd
    out[3] = (U1 * (cphi * sth * cpsi + sphi * spsi) - P.ktx * xd) / P.m
    out[4] = (U1 * (cphi * sth * spsi - sphi * cpsi) - P.kty * yd) / P.m
    out[5] = (U1 * cphi * cth - P.ktz * zd) / P.m - P.g
    out[6] = p + (q * sphi + r * cphi) * sth / cth
    out[7] = q * cphi - r * sphi
    out[8] = (q * sphi + r * cphi) / cth
    out[9] = (U2 - P.krx * p + (P.Jy - P.Jz) * q * r - P.Jr * q * Om) / P.Jx
    out[10] = (U3 - P.kry * q + (P.Jz - P.Jx) * p * r + P.Jr * p * Om) / P.Jy
    out[11] = (U4 - P.krz * r + (P.Jx - P.Jy) * p * q) / P.Jz
    return out


def check_envelope(x: np.ndarray, t: float, params: QuadrotorParams) -> None:
    """Raise :class:`QuadrotorCrash` if ``x`` is non-finite, below the floor or overturned."""
    for i, v in enumerate(x):
        if not math.isfinite(v):
            raise QuadrotorCrash(STATE_NAMES[i], float(v), t, "non-finite state")
    if x[IZ] < params.z_floor:
        raise QuadrotorCrash("z", float(x[IZ]), t, f"below the floor z_floor = {params.z_floor:g} m")
    for i in (IPHI, ITHETA):
        if abs(x[i]) > params.max_tilt:
            raise QuadrotorCrash(STATE_NAMES[i], float(x[i]), t,
                                 f"tilt beyond max_tilt = {math.degrees(params.max_tilt):g} deg")


#: RK4 substeps per call of :func:`step`. With dt = 0.01 s, one RK4 step already
#: matches solve_ivp (rtol 1e-10) to about 1e-9 on an aggressive manoeuvre; two give
#: margin for dt up to 0.02 s (tests/test_quad6_plant.py checks < 1e-7).
DEFAULT_SUBSTEPS = 2


def step(x: np.ndarray, u: np.ndarray, dt: float, params: QuadrotorParams | None = None, *,
         d: np.ndarray | None = None, t: float = 0.0,
         substeps: int = DEFAULT_SUBSTEPS) -> np.ndarray:
    """Advance the state by ``dt`` with ``u`` (and ``d``) held constant (zero-order hold).

    Classical RK4 with ``substeps`` equal substeps.  After the step the envelope is
    checked (:func:`check_envelope`) at time ``t + dt``.

    Returns
    -------
    ndarray (12,)
        The new state.

    Raises
    ------
    QuadrotorCrash
        If the new state is non-finite, below ``z_floor`` or tilted beyond ``max_tilt``.
    """
    P = params if params is not None else QuadrotorParams()
    h = dt / substeps
    xk = np.asarray(x, dtype=float).copy()
    uk = np.asarray(u, dtype=float)
    if not np.all(np.isfinite(xk)):  # name the culprit before RK4 smears it over all states
        check_envelope(xk, t, P)
    if not (np.all(np.isfinite(uk)) and (d is None or np.all(np.isfinite(d)))):
        raise QuadrotorCrash("u", float("nan"), t, "non-finite input or disturbance")
    with np.errstate(all="ignore"):
        try:
            for _ in range(substeps):
                k1 = f(t, xk, uk, P, d)
                k2 = f(t, xk + 0.5 * h * k1, uk, P, d)
                k3 = f(t, xk + 0.5 * h * k2, uk, P, d)
                k4 = f(t, xk + h * k3, uk, P, d)
                xk = xk + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        except ValueError:  # math.cos/sin of an infinite angle: the state blew up within the step
            xk = np.full(12, np.nan)  # (the native plant does the same)
    check_envelope(xk, t + dt, P)
    return xk


def hover_state(x: float = 0.0, y: float = 0.0, z: float = 1.0, psi: float = 0.0) -> np.ndarray:
    """Hover equilibrium ``x_ss`` at position ``(x, y, z)`` and heading ``psi``."""
    xs = np.zeros(12)
    xs[IX], xs[IY], xs[IZ], xs[IPSI] = x, y, z, psi
    return xs


def linearize_hover(params: QuadrotorParams | None = None, psi_ss: float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Analytic Jacobians ``A = df/dx``, ``B = df/du`` at hover (eq. (15)-(17)).

    At hover ``p = q = r = 0`` and the gyroscopic terms ``Jr q Omega_r``, ``Jr p Omega_r``
    are products of two zero-valued signals, so they drop out; the position is free
    (A does not depend on it).  Only the heading ``psi_ss`` enters, through the
    direction of the tilt-to-acceleration coupling.

    Returns
    -------
    A : ndarray (12, 12)
    B : ndarray (12, 4)
    """
    P = params if params is not None else QuadrotorParams()
    g, c, s = P.g, math.cos(psi_ss), math.sin(psi_ss)
    A = np.zeros((12, 12))
    B = np.zeros((12, 4))
    A[IX, IXD] = A[IY, IYD] = A[IZ, IZD] = 1.0
    A[IXD, IXD] = -P.ktx / P.m
    A[IYD, IYD] = -P.kty / P.m
    A[IZD, IZD] = -P.ktz / P.m
    # xddot ~ g (theta cos psi + phi sin psi), yddot ~ g (theta sin psi - phi cos psi)
    A[IXD, IPHI], A[IXD, ITHETA] = g * s, g * c
    A[IYD, IPHI], A[IYD, ITHETA] = -g * c, g * s
    A[IPHI, IP] = A[ITHETA, IQ] = A[IPSI, IR] = 1.0
    A[IP, IP] = -P.krx / P.Jx
    A[IQ, IQ] = -P.kry / P.Jy
    A[IR, IR] = -P.krz / P.Jz
    B[IZD, 0] = 1.0 / P.m
    B[IP, 1] = 1.0 / P.Jx
    B[IQ, 2] = 1.0 / P.Jy
    B[IR, 3] = 1.0 / P.Jz
    return A, B


#: Purpose number of the sensor-noise stream ``prng.Stream(seed, SENSOR_NOISE_PURPOSE)``
#: (the 6-DOF plant's only stream; ``native/models/Quadrotor6DOF.c`` uses the same number).
SENSOR_NOISE_PURPOSE = 1


@dataclass
class QuadSensor:
    """Seeded additive Gaussian measurement noise on the 12 states.

    ``y = x + noise_std * n``, ``n ~ N(0, I)``: 12 normals per measurement, drawn in
    state order from the portable stream ``prng.Stream(seed, SENSOR_NOISE_PURPOSE)``
    (bit-identical to the native FMU's ``native/common/prng.c``).  The draws happen
    even where ``noise_std`` is zero, so a stream does not depend on which states are
    noisy.

    Attributes
    ----------
    noise_std : array (12,)
        Standard deviation per state (state order of this module); zero means clean.
    seed : int
    """

    noise_std: np.ndarray = field(default_factory=lambda: np.zeros(12))
    seed: int = 0

    def __post_init__(self) -> None:
        self.noise_std = np.broadcast_to(np.asarray(self.noise_std, dtype=float), (12,)).copy()
        self._rng = prng.Stream(self.seed, SENSOR_NOISE_PURPOSE)

    def measure(self, x: np.ndarray) -> np.ndarray:
        """Noisy measurement of the full state."""
        n = np.array(self._rng.normals(12))
        return np.asarray(x, dtype=float) + self.noise_std * n

    def get_state(self) -> dict[str, Any]:
        """JSON-able generator state (the stream's four state words)."""
        return {"noise_std": self.noise_std.tolist(), "seed": self.seed,
                "rng": self._rng.get_state()}

    def set_state(self, state: dict[str, Any]) -> None:
        self.noise_std = np.asarray(state["noise_std"], dtype=float)
        self.seed = int(state["seed"])
        self._rng = prng.Stream(self.seed, SENSOR_NOISE_PURPOSE)
        self._rng.set_state(state["rng"])


class QuadrotorPlant:
    """The 6-DOF quadrotor as a sampled plant: state, input disturbance, seeded sensor.

    This is the core ``Quadrotor6DOF.fmu`` runs and the in-process study uses, so
    both draw the same noise in the same order: one draw per published
    measurement, the first at construction (time ``t0``), then one after every
    :meth:`step`.

    Attributes
    ----------
    x : ndarray (12,)
        True state.
    y_meas : ndarray (12,)
        Latest noisy measurement of the state.
    t : float
        Time of ``x`` [s].
    """

    def __init__(self, params: QuadrotorParams | None = None, x0: np.ndarray | None = None, *,
                 noise_std: Any = 0.0, seed: int = 0, t0: float = 0.0,
                 substeps: int = DEFAULT_SUBSTEPS):
        self.params = params if params is not None else QuadrotorParams()
        self.x = hover_state() if x0 is None else np.asarray(x0, dtype=float).reshape(12).copy()
        self.sensor = QuadSensor(noise_std, seed=seed)
        self.substeps = int(substeps)
        self.t = float(t0)
        check_envelope(self.x, self.t, self.params)
        self.y_meas = self.sensor.measure(self.x)

    def step(self, u: Any, d: Any, h: float, t: float | None = None) -> np.ndarray:
        """Advance by ``h`` with ``u + d`` held; returns the new measurement.

        ``t`` (optional) is the start time of the step as the master computes it
        (``t0 + k h``); by default the plant's own clock.

        Raises
        ------
        QuadrotorCrash
            As :func:`step` (the state is left at its last valid value).
        """
        if t is not None:
            self.t = float(t)
        self.x = step(self.x, np.asarray(u, dtype=float), h, self.params,
                      d=np.asarray(d, dtype=float), t=self.t, substeps=self.substeps)
        self.t += h
        self.y_meas = self.sensor.measure(self.x)
        return self.y_meas

    def get_state(self) -> dict[str, Any]:
        """JSON-able state (true state, last measurement, time, sensor RNG)."""
        return {"x": self.x.tolist(), "y_meas": self.y_meas.tolist(), "t": self.t,
                "sensor": self.sensor.get_state()}

    def set_state(self, s: dict[str, Any]) -> None:
        self.x = np.asarray(s["x"], dtype=float)
        self.y_meas = np.asarray(s["y_meas"], dtype=float)
        self.t = float(s["t"])
        self.sensor.set_state(s["sensor"])
