"""ARX model-set gain-scheduled LQR of Wu et al. 2013, section 3 (eq. 16-23).

Per working region i (eq. 15) an identified MIMO ARX model (eq. 16) becomes,
in increments about its steady state (``dY = Y - Ys``, ``dU = U - Us``), a
state-space model with integral states (eq. 19-20,
:func:`sysid.statespace.incremental_state_space`). An infinite-horizon
discrete LQR on it (eq. 21-22, solved at build time) gives the region's gain
``K_i``, and the control law is eq. (23)::

    U(t) = Us_i(ref) - K_i X(t)

``Us_i(ref)`` is the steady input of region i's model for the setpoint
(:meth:`sysid.arx.ArxModel.steady_state`, minimum norm). The state is not
estimated: it is rebuilt every sample from the last ``n`` measured outputs
and ``n - 1`` applied inputs (:func:`sysid.statespace.observer_state`), and
the integral states sum ``Y - ref`` (``s(t+1) = s(t) + x1(t)``), frozen while
the command saturates (anti-windup).

Gain switching: relay with hysteresis. The active region changes only when
the measured (pitch, roll) leaves the active region's box widened by
``threshold`` degrees on every side; the new region is then the eq. (15)
region of the measurement. So the gain does not chatter when the rig sits on
a border. On a switch, the integral states are reset so that the command is
continuous (bumpless transfer: least squares over the three integral states,
the new law's other terms unchanged).

Choice of Q and R, and the setpoint prefilter
---------------------------------------------
Units are degrees and volts (those of the identified models). Per output
``Q`` weights the output deviation ``x1`` and the integral state; the lag
states ``x_k, k >= 2`` get no weight. Default ``q_y = (1, 1, 1)`` [1/deg^2],
``q_i = (0.001, 0.001, 0.001)`` [1/(deg sample)^2], ``R = I`` [1/V^2].
On the identified region models this gives a 10-degree step settled in
about 1 s with at most 5 V; the integral weight is small because the model's
``Us`` already supplies the trim, and every tenfold increase of ``q_i``
adds about 7 % overshoot (the integral of the transient error has to be paid
back). The setpoint reaches the law through a first-order prefilter
(``ref_tau = 0.7 s``, two degrees of freedom), which keeps the transient
error and so the overshoot at the noise level; measured on the truth plant
the region steps then overshoot no more than the physical LQR does.

numpy/scipy only at run time (this module runs inside GainScheduledARX.fmu).
"""
from __future__ import annotations

import json
import math
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from controller_fmu.lqr import dlqr
from sysid.arx import ArxModel, SteadyStateError
from sysid.regions import region_bounds, region_of  # noqa: F401 (region_of is part of this module's API)
from sysid.statespace import observer_state

from .plainla import RankError, lstsq, matvec, rows

DEFAULT_Q_Y = (1.0, 1.0, 1.0)
DEFAULT_Q_I = (0.001, 0.001, 0.001)
DEFAULT_R = (1.0, 1.0, 1.0, 1.0)
DEFAULT_REF_TAU = 0.7  # [s] time constant of the setpoint prefilter (0: off)
DEFAULT_THRESHOLD = 1.0  # [deg] relay hysteresis beyond a region's border


def region_box(region: int) -> tuple[float, float, float, float]:
    """(pitch_lo, pitch_hi, roll_lo, roll_hi) of a region [deg]."""
    (p0, p1), (r0, r1) = region_bounds(region)
    return (p0, p1, r0, r1)


class ModelResourceError(ValueError):
    """A controller's model resource is unusable (says which part and why)."""


def design_dict(text: str, kind: str, what: str) -> dict[str, Any]:
    """The JSON object of a design resource whose ``kind`` must be ``kind``.

    ``what`` names it in the error (``"a GainScheduledDesign"``); raises
    :class:`ModelResourceError`.
    """
    try:
        d = json.loads(text)
    except ValueError as e:
        raise ModelResourceError(f"not valid JSON ({e})") from None
    if not isinstance(d, dict) or d.get("kind") != kind:
        raise ModelResourceError(f"not {what} (missing kind={kind!r})")
    return d


@contextmanager
def malformed_design() -> Iterator[None]:
    """Turn a missing or ill-typed design field into a :class:`ModelResourceError`."""
    try:
        yield
    except (KeyError, TypeError, ValueError) as e:
        raise ModelResourceError(f"malformed design ({type(e).__name__}: {e})") from None


def weights(n: int, q_y: Sequence[float], q_i: Sequence[float], r: Sequence[float]
            ) -> tuple[np.ndarray, np.ndarray]:
    """``Q`` (3(n+1) diagonal: q_y on x1, q_i on the integral, 0 on lag states) and ``R``."""
    q = np.zeros(3 * (n + 1))
    for l in range(3):
        q[l * (n + 1)] = q_y[l]
        q[l * (n + 1) + n] = q_i[l]
    return np.diag(q), np.diag(np.asarray(r, dtype=float))


class IncrementalLQRCore:
    """Shared runtime of the identified-model LQRs: history, state rebuild, saturation.

    Subclasses call :meth:`_use_design` first in ``__init__`` and, every
    sample, :meth:`_push_y`, :meth:`_filter_ref` and :meth:`_apply` with the
    current model ``(F, G, nk)``, gain ``K`` and steady input ``Us``.
    """

    n: int
    Vmax: float
    Ts: float = 0.1
    ref_tau: float = 0.0

    def _use_design(self, design: Any, n: int) -> None:
        """Take ``Vmax``, ``ref_tau`` and ``Ts`` from ``design``; ``n`` states per output."""
        self.design = design
        self.Vmax = design.Vmax
        self.ref_tau = design.ref_tau
        self.Ts = design.Ts
        self.n = n
        self._steady_cache: dict = {}

    def _cached_steady(self, key: Any, compute: Callable[[], Any]) -> Any:
        """``compute()`` memoised per setpoint ``key`` (at most 65 entries, then cleared)."""
        out = self._steady_cache.get(key)
        if out is None:
            out = compute()
            if len(self._steady_cache) > 64:
                self._steady_cache.clear()
            self._steady_cache[key] = out
        return out

    def _integral_index(self) -> list[int]:
        """Positions of the three integral states in X."""
        n = self.n
        return [l * (n + 1) + n for l in range(3)]

    def _state(self, F, G, nk, dY, Us) -> np.ndarray:
        """X rebuilt from the output deviations ``dY`` and the applied inputs' history about ``Us``."""
        n = self.n
        dU = np.asarray(self.u_hist[:n - 1], dtype=float).reshape(n - 1, 4) - Us
        return observer_state(F, G, nk, dY, dU, np.asarray(self.s))

    def _reset_history(self, u_start: Sequence[float]) -> None:
        self.y_hist: list[list[float]] | None = None  # newest first, n entries
        self.u_hist = [list(map(float, u_start))] * max(1, self.n - 1)  # newest first
        self.s = [0.0, 0.0, 0.0]
        self.u = [float(v) for v in u_start]
        self._init_integral = True
        self.ref_f: list[float] | None = None

    def _history_state(self) -> dict[str, Any]:
        return {"y_hist": self.y_hist, "u_hist": [list(v) for v in self.u_hist], "s": list(self.s),
                "u": list(self.u), "init_integral": self._init_integral,
                "ref_f": None if self.ref_f is None else list(self.ref_f)}

    def _restore_history(self, st: dict[str, Any]) -> None:
        self.y_hist = None if st["y_hist"] is None else [list(map(float, v)) for v in st["y_hist"]]
        self.u_hist = [list(map(float, v)) for v in st["u_hist"]]
        self.s = [float(v) for v in st["s"]]
        self.u = [float(v) for v in st["u"]]
        self._init_integral = bool(st["init_integral"])
        self.ref_f = None if st["ref_f"] is None else [float(v) for v in st["ref_f"]]

    def _filter_ref(self, ref: Sequence[float]) -> tuple[float, float, float]:
        """Setpoint prefilter ``ref_f(t) = a ref_f(t-1) + (1 - a) ref(t)``, ``a = exp(-Ts/ref_tau)``.

        Two degrees of freedom: the LQR with integral states overshoots a
        setpoint *step* by 10-30 % (the integral of the transient error must
        be paid back); following a first-order-filtered setpoint keeps the
        error and so the overshoot small. Snaps to ``ref`` once within 1e-6 deg.
        """
        ref = [float(v) for v in ref]
        if self.ref_f is None or self.ref_tau <= 0.0:
            self.ref_f = ref
        else:
            a = math.exp(-self.Ts / self.ref_tau)
            f = [a * x + (1.0 - a) * r for x, r in zip(self.ref_f, ref)]
            self.ref_f = ref if max(abs(x - r) for x, r in zip(f, ref)) < 1e-6 else f
        return tuple(self.ref_f)

    def _apply(self, F, G, nk, K, Us, ref, x1_offset=None) -> list[float]:
        """U = Us - K X with X rebuilt from history; integral update with anti-windup."""
        n = self.n
        Ys = np.asarray(ref, dtype=float)
        dY = np.asarray(self.y_hist, dtype=float) - Ys
        if x1_offset is not None:
            dY = dY - x1_offset
        X = self._state(F, G, nk, dY, Us)
        idx = self._integral_index()
        if self._init_integral:
            # bumpless start: integral states so that U equals the start command
            Ki = K[:, idx]
            rest = Us - K @ X + Ki @ X[idx]
            z = np.linalg.lstsq(-Ki, np.asarray(self.u) - rest, rcond=None)[0]
            X[idx] = z
            self.s = [float(v) for v in z]
            self._init_integral = False
        u = Us - K @ X
        vm = self.Vmax
        saturated = bool(np.any(np.abs(u) > vm))
        u = np.clip(u, -vm, vm)
        if not saturated:
            self.s = [self.s[l] + float(dY[0, l]) for l in range(3)]
        self.u = [float(v) for v in u]
        if n > 1:
            self.u_hist = [self.u] + self.u_hist[:n - 2] if n > 2 else [self.u]
        return self.u

    def _push_y(self, y: Sequence[float]) -> None:
        y = [float(v) for v in y]
        if self.y_hist is None:
            self.y_hist = [y] * self.n
        else:
            self.y_hist = [y] + self.y_hist[:self.n - 1]


@dataclass(frozen=True)
class GainScheduledDesign:
    """Region models and their LQR gains (the FMU's resource, JSON)."""

    models: tuple  # 16 ArxModel
    K: tuple  # 16 arrays (4, 3(n+1))
    q_y: tuple[float, ...] = DEFAULT_Q_Y
    q_i: tuple[float, ...] = DEFAULT_Q_I
    r: tuple[float, ...] = DEFAULT_R
    Ts: float = 0.1
    Vmax: float = 24.0
    ref_tau: float = DEFAULT_REF_TAU
    metadata: dict = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps({"kind": "GainScheduledDesign", "models": [m.to_dict() for m in self.models],
                           "K": [np.asarray(k).tolist() for k in self.K], "q_y": list(self.q_y),
                           "q_i": list(self.q_i), "r": list(self.r), "Ts": self.Ts, "Vmax": self.Vmax, "ref_tau": self.ref_tau,
                           "metadata": self.metadata})

    @classmethod
    def from_json(cls, text: str) -> "GainScheduledDesign":
        """Parse and check (raises :class:`ModelResourceError` saying what is wrong)."""
        d = design_dict(text, "GainScheduledDesign", "a GainScheduledDesign")
        with malformed_design():
            models = tuple(ArxModel.from_dict(m) for m in d["models"])
            K = tuple(np.asarray(k, dtype=float) for k in d["K"])
            des = cls(models, K, tuple(d["q_y"]), tuple(d["q_i"]), tuple(d["r"]), float(d["Ts"]),
                      float(d["Vmax"]), float(d.get("ref_tau", DEFAULT_REF_TAU)), dict(d.get("metadata", {})))
        problems = []
        if len(models) != 16 or len(K) != 16:
            problems.append(f"needs 16 region models and gains, has {len(models)} and {len(K)}")
        for i, (m, k) in enumerate(zip(models, K)):
            nx = 3 * (m.n + 1)
            if k.shape != (4, nx):
                problems.append(f"region {i + 1}: gain shape {k.shape}, expected (4, {nx})")
            for name, a in (("A", m.A), ("B", m.B), ("Y0", m.Y0), ("K", k)):
                if not np.all(np.isfinite(a)):
                    problems.append(f"region {i + 1}: {name} has non-finite values")
        if len({m.n for m in models}) > 1:
            problems.append("region models must share the state dimension n")
        if problems:
            raise ModelResourceError("; ".join(problems))
        return des


def design_gain_scheduled(models: Sequence[ArxModel], q_y=DEFAULT_Q_Y, q_i=DEFAULT_Q_I, r=DEFAULT_R,
                          Ts: float = 0.1, Vmax: float = 24.0, ref_tau: float = DEFAULT_REF_TAU
                          ) -> GainScheduledDesign:
    """DARE gain per region (eq. 21-23) for 16 region ARX models."""
    Ks = []
    for m in models:
        ss = m.state_space()
        Q, R = weights(ss.n, q_y, q_i, r)
        K, _ = dlqr(ss.A, ss.B, Q, R)
        Ks.append(K)
    return GainScheduledDesign(tuple(models), tuple(Ks), tuple(q_y), tuple(q_i), tuple(r), Ts, Vmax, ref_tau,
                               {"orders": [models[0].ny, models[0].nu, models[0].nk]})


class GainScheduledARXController(IncrementalLQRCore):
    """Sampled gain-scheduled LQR: ``step(y_deg, ref_deg) -> [Vf, Vr, Vl, Vb]``.

    Parameters
    ----------
    design : GainScheduledDesign
    threshold : float
        Relay hysteresis [deg] beyond the active region's border.
    u_start : 4 floats
        Command at the start (integrators start so that U = u_start).
    """

    def __init__(self, design: GainScheduledDesign, threshold: float = DEFAULT_THRESHOLD,
                 u_start: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> None:
        if not (math.isfinite(threshold) and threshold >= 0.0):
            raise ValueError(f"threshold must be finite and >= 0, got {threshold!r}")
        self._use_design(design, design.models[0].n)
        self.threshold = float(threshold)
        self._nk = [m.nk for m in design.models]
        # The law runs in plain Python floats (controller_fmu.plainla), in the order of its
        # C twin native/models/GainScheduledARX.c, so both give the same bits: per region
        # the lag matrices F_k, G_k (k = 1..n, zero where the model has none), the gain, and
        # the sums I + sum A_k and sum B_i of the steady state.
        n = self.n
        self._Fl, self._Gl, self._Kl, self._IA, self._Bsum, self._Y0 = [], [], [], [], [], []
        for m in design.models:
            zero3, zero4 = [[0.0] * 3 for _ in range(3)], [[0.0] * 4 for _ in range(3)]
            self._Fl.append([rows(-m.A[k]) if k < m.ny else zero3 for k in range(n)])
            self._Gl.append([rows(m.B[k - m.nk + 1]) if m.nk - 1 <= k < m.nk - 1 + m.nu else zero4
                             for k in range(n)])
            IA = [[0.0] * 3 for _ in range(3)]
            Bs = [[0.0] * 4 for _ in range(3)]
            for k in range(m.ny):
                IA = [[a + float(b) for a, b in zip(ra, rb)] for ra, rb in zip(IA, m.A[k])]
            for k in range(m.nu):
                Bs = [[a + float(b) for a, b in zip(ra, rb)] for ra, rb in zip(Bs, m.B[k])]
            self._IA.append([[(1.0 if r == c else 0.0) + IA[r][c] for c in range(3)] for r in range(3)])
            self._Bsum.append(Bs)
            self._Y0.append([float(v) for v in m.Y0])
        self._Kl = [rows(k) for k in design.K]
        self.reset(u_start)

    def reset(self, u_start: Sequence[float] = (0.0, 0.0, 0.0, 0.0)) -> None:
        self.region = 0  # 0: not yet chosen
        self.n_switches = 0
        self._reset_history(u_start)

    def get_state(self) -> dict[str, Any]:
        return {"region": self.region, "n_switches": self.n_switches, **self._history_state()}

    def set_state(self, s: dict[str, Any]) -> None:
        self.region = int(s["region"])
        self.n_switches = int(s["n_switches"])
        self._restore_history(s)

    def steady_input(self, region: int, ref: Sequence[float]) -> list[float]:
        """Minimum-norm ``Us`` of region's model for ``Ys = ref`` (as ``ArxModel.steady_state``).

        ``(I + sum A_k) Ys - Y0 = (sum B_i) Us``, solved by :func:`controller_fmu.plainla.lstsq`;
        residual bound ``1e-6 max(1, max |rhs|)``.
        """
        key = (region, tuple(float(v) for v in ref))
        return self._cached_steady(key, lambda: self._steady(region, list(key[1])))

    def _steady(self, region: int, Ys: list[float]) -> list[float]:
        i = region - 1
        rhs = [a - y0 for a, y0 in zip(matvec(self._IA[i], Ys), self._Y0[i])]
        Bsum = self._Bsum[i]
        try:
            Us = lstsq(Bsum, rhs)
        except RankError:
            raise SteadyStateError(f"steady state unreachable in region {region}: sum of B is rank "
                                   "deficient") from None
        err = [a - b for a, b in zip(matvec(Bsum, Us), rhs)]
        if max(abs(v) for v in err) > 1e-6 * max(1.0, max(abs(v) for v in rhs)):
            raise SteadyStateError(f"steady state unreachable in region {region}: equation residual "
                                   f"{max(abs(v) for v in err)!r}")
        return Us

    def _state(self, F, G, nk, dY, Us) -> list[float]:
        """X of :func:`sysid.statespace.observer_state` in plain floats (``F``, ``G``: the
        region's padded ``n`` lag matrices; ``nk`` unused, kept for the base signature)::

            x_1 = dY(t),  x_k = sum_{i=0}^{n-k} (F_{k+i} dY(t-1-i) + G_{k+i} dU(t-1-i)),  s
        """
        n = self.n
        dU = [[a - b for a, b in zip(self.u_hist[i], Us)] for i in range(n - 1)]
        X = [0.0] * (3 * (n + 1))
        for l in range(3):
            X[l * (n + 1)] = dY[0][l]
        for k in range(2, n + 1):
            acc = [0.0, 0.0, 0.0]
            for i in range(n - k + 1):
                f = matvec(F[k - 1 + i], dY[1 + i])
                g = matvec(G[k - 1 + i], dU[i])
                acc = [a + (b + c) for a, b, c in zip(acc, f, g)]
            for l in range(3):
                X[l * (n + 1) + k - 1] = acc[l]
        for l in range(3):
            X[l * (n + 1) + n] = self.s[l]
        return X

    def _apply(self, F, G, nk, K, Us, ref, x1_offset=None) -> list[float]:
        """``U = Us - K X`` (eq. 23), bumpless start, saturation, anti-windup: the base
        class's law in plain floats (``K``: the region's gain as lists)."""
        n = self.n
        dY = [[y - r for y, r in zip(row, ref)] for row in self.y_hist]
        X = self._state(F, G, nk, dY, Us)
        idx = self._integral_index()
        if self._init_integral:
            # bumpless start: integral states so that U equals the start command
            Ki = [[row[j] for j in idx] for row in K]
            rest = [(us - a) + b for us, a, b in zip(Us, matvec(K, X), matvec(Ki, [X[j] for j in idx]))]
            z = lstsq([[-v for v in row] for row in Ki], [u - r for u, r in zip(self.u, rest)])
            for j, v in zip(idx, z):
                X[j] = v
            self.s = list(z)
            self._init_integral = False
        u = [us - a for us, a in zip(Us, matvec(K, X))]
        vm = self.Vmax
        saturated = any(abs(v) > vm for v in u)
        u = [vm if v > vm else (-vm if v < -vm else v) for v in u]
        if not saturated:
            self.s = [self.s[l] + dY[0][l] for l in range(3)]
        self.u = u
        if n > 1:
            self.u_hist = [self.u] + self.u_hist[:n - 2] if n > 2 else [self.u]
        return self.u

    def schedule(self, pitch: float, roll: float) -> int:
        """Relay with hysteresis: keep the region until the posture leaves its widened box."""
        if self.region == 0:
            self.region = region_of(pitch, roll)
            return self.region
        p0, p1, r0, r1 = region_box(self.region)
        th = self.threshold
        if not (p0 - th <= pitch <= p1 + th and r0 - th <= roll <= r1 + th):
            new = region_of(pitch, roll)
            if new != self.region:
                self.region = new
                self.n_switches += 1
                return new
        return self.region

    def step(self, y_deg: Sequence[float], ref_deg: Sequence[float]) -> list[float]:
        self._push_y(y_deg)
        ref_deg = self._filter_ref(ref_deg)
        old = self.region
        i = self.schedule(float(y_deg[0]), float(y_deg[1]))
        if old and i != old:
            self._bumpless(old, i, ref_deg)
        return self._apply(self._Fl[i - 1], self._Gl[i - 1], self._nk[i - 1], self._Kl[i - 1],
                           self.steady_input(i, ref_deg), ref_deg)

    def _bumpless(self, old: int, new: int, ref) -> None:
        """Reset the integral states so the new region's law gives the old law's command."""
        dY = [[y - r for y, r in zip(row, ref)] for row in self.y_hist]

        def law(i):
            Us = self.steady_input(i, ref)
            X = self._state(self._Fl[i - 1], self._Gl[i - 1], self._nk[i - 1], dY, Us)
            return [us - a for us, a in zip(Us, matvec(self._Kl[i - 1], X))]

        u_old = law(old)
        u_new = law(new)
        Ki = [[row[j] for j in self._integral_index()] for row in self._Kl[new - 1]]
        # u_new(s') = u_new - Ki (s' - s) = u_old  ->  least squares in s'
        ds = lstsq([[-v for v in row] for row in Ki], [a - b for a, b in zip(u_old, u_new)])
        self.s = [a + b for a, b in zip(self.s, ds)]
