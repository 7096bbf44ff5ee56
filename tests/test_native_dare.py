"""The C DARE (native/common/dare.c) against scipy.linalg.solve_discrete_are.

200 seeded random stabilisable (A, B, Q, R) of the RBF-ARX size: 15 states (3 outputs x (n = 4
lags + 1 integral)), 4 inputs, drawn as the identified RBF-ARX model's local state space
(eq. 27) at random model indices, with perturbed coefficients and random weights, plus dense
random pairs. The C solution must equal scipy's to 1e-9 relative; a warm start from a nearby
solution must converge in fewer iterations than the cold start.

The C library is compiled here (gcc, the native FMUs' flags) and driven through ctypes.
"""
from __future__ import annotations

import ctypes
import shutil

import numpy as np
import pytest
import scipy.linalg

from controller_fmu.gain_scheduled_arx import weights
from experiments.identification import identify
from controller_fmu.lqr import _newton_from
from helpers.native_lib import NATIVE, build_native_lib
from sysid.statespace import incremental_state_space

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


class DareOpts(ctypes.Structure):
    _fields_ = [("max_newton", ctypes.c_int), ("tol", ctypes.c_double), ("max_doublings", ctypes.c_int),
                ("stein_tol", ctypes.c_double), ("max_sda", ctypes.c_int), ("sda_tol", ctypes.c_double)]


class DareInfo(ctypes.Structure):
    _fields_ = [("newton_steps", ctypes.c_int), ("doublings", ctypes.c_int), ("sda_steps", ctypes.c_int),
                ("cold", ctypes.c_int), ("warm_failed", ctypes.c_int), ("residual", ctypes.c_double)]


class CDare:
    """ctypes view of qf_dare_solve."""

    def __init__(self, lib: ctypes.CDLL) -> None:
        self.lib = lib
        D = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
        lib.qf_dare_solve.argtypes = [ctypes.c_int, ctypes.c_int, D, D, D, D, ctypes.c_void_p,
                                      ctypes.POINTER(DareOpts), D, D, ctypes.POINTER(DareInfo)]
        lib.qf_dare_solve.restype = ctypes.c_int
        lib.qf_dare_strerror.restype = ctypes.c_char_p
        self.opts = DareOpts()
        lib.qf_dare_default_opts(ctypes.byref(self.opts))

    def solve(self, A, B, Q, R, P0=None):
        """(rc, P, K, info); P and K are NaN-free (zeros) when rc != 0."""
        A, B, Q, R = (np.ascontiguousarray(x, dtype=float) for x in (A, B, Q, R))
        n, m = B.shape
        P, K, info = np.zeros((n, n)), np.zeros((m, n)), DareInfo()
        p0 = None if P0 is None else np.ascontiguousarray(P0, dtype=float)
        rc = self.lib.qf_dare_solve(n, m, A, B, Q, R, None if p0 is None else p0.ctypes.data,
                                    ctypes.byref(self.opts), P, K, ctypes.byref(info))
        return rc, P, K, info


@pytest.fixture(scope="module")
def cdare(tmp_path_factory) -> CDare:
    out = tmp_path_factory.mktemp("dare")
    return CDare(build_native_lib(out, [NATIVE / "common" / "dare.c", NATIVE / "common" / "lu.c"]))


def random_problems(count: int = 200, seed: int = 9):
    """(A, B, Q, R) of the RBF-ARX size, stabilisable and detectable (scipy solves each)."""
    model = identify().rbfarx
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        if len(out) % 4 == 3:  # dense random pair, spectral radius 0.5 .. 1.2
            n, m = 15, 4
            A = rng.standard_normal((n, n))
            A *= rng.uniform(0.5, 1.2) / np.abs(np.linalg.eigvals(A)).max()
            B = rng.standard_normal((n, m))
            C = rng.standard_normal((rng.integers(3, n + 1), n))
            Q = C.T @ C
            L = rng.standard_normal((m, m))
            R = L @ L.T + m * np.eye(m)
        else:  # the identified model's local state space, perturbed, random weights
            loc = model.local(rng.uniform([2.0, 5.0], [42.0, 35.0]))
            Ap = loc.A + 0.02 * rng.standard_normal(loc.A.shape)
            Bp = loc.B * (1.0 + 0.2 * rng.standard_normal(loc.B.shape))
            ss = incremental_state_space(Ap, Bp, loc.nk)
            A, B = ss.A, ss.B
            Q, R = weights(ss.n, rng.uniform(0.1, 10.0, 3), rng.uniform(1e-4, 1e-1, 3), rng.uniform(0.1, 10.0, 4))
        try:
            P = scipy.linalg.solve_discrete_are(A, B, Q, R)
        except (np.linalg.LinAlgError, ValueError):
            continue
        out.append((A, B, Q, R, P))
    return out


def test_c_dare_equals_scipy_on_200_random_stabilisable_pairs(cdare):
    errs, sda = [], []
    for A, B, Q, R, Ps in random_problems():
        rc, P, K, info = cdare.solve(A, B, Q, R)
        assert rc == 0, cdare.lib.qf_dare_strerror(rc)
        errs.append(np.linalg.norm(P - Ps) / np.linalg.norm(Ps))
        sda.append(info.sda_steps)
        Ks = np.linalg.solve(R + B.T @ Ps @ B, B.T @ Ps @ A)
        assert np.abs(K - Ks).max() <= 1e-8 * np.abs(Ks).max()
        assert np.abs(np.linalg.eigvals(A - B @ K)).max() < 1.0
    print(f"\nC DARE vs scipy, 200 pairs: max relative error of P {max(errs):.2e} "
          f"(median {np.median(errs):.2e}); SDA iterations {min(sda)}..{max(sda)}")
    assert max(errs) <= 1e-9


def test_warm_start_from_a_nearby_solution_needs_fewer_iterations(cdare):
    model = identify().rbfarx
    rng = np.random.default_rng(3)
    rows = []
    for _ in range(20):
        w = rng.uniform([2.0, 5.0], [42.0, 35.0])
        ss0 = model.local(w).state_space()
        ss1 = model.local(w + rng.normal(0.0, 0.3, 2)).state_space()  # next sample's model index
        Q, R = weights(ss0.n, (1.0, 1.0, 1.0), (1e-3,) * 3, (1.0,) * 4)
        rc, P0, _, _ = cdare.solve(ss0.A, ss0.B, Q, R)
        assert rc == 0
        rc, Pc, _, cold = cdare.solve(ss1.A, ss1.B, Q, R)
        assert rc == 0 and cold.cold == 1
        rc, Pw, Kw, warm = cdare.solve(ss1.A, ss1.B, Q, R, P0)
        assert rc == 0 and warm.cold == 0 and warm.warm_failed == 0
        assert np.linalg.norm(Pw - Pc) <= 1e-12 * np.linalg.norm(Pc)
        # the same Newton-Kleinman iteration as the Python core's warm path
        Kp, Pp = _newton_from(ss1.A, ss1.B, Q, R, P0, 4, 1e-10)
        assert np.linalg.norm(Pw - Pp) <= 1e-12 * np.linalg.norm(Pp)
        rows.append((cold.sda_steps + cold.newton_steps, cold.doublings, warm.newton_steps, warm.doublings))
    rows = np.array(rows)
    print(f"\ncold: {rows[:, 0].min()}..{rows[:, 0].max()} iterations (SDA + Newton polish), "
          f"{rows[:, 1].min()}..{rows[:, 1].max()} Smith doublings; warm: {rows[:, 2].min()}..{rows[:, 2].max()} "
          f"Newton steps, {rows[:, 3].min()}..{rows[:, 3].max()} doublings")
    assert np.all(rows[:, 2] < rows[:, 0])


def test_failure_is_reported_and_leaves_no_nan(cdare):
    n, m = 15, 4
    rng = np.random.default_rng(0)
    # unstabilisable: an unstable mode that B does not reach
    A = np.diag(np.r_[1.5, rng.uniform(-0.5, 0.5, n - 1)])
    B = np.zeros((n, m))
    B[1:, :] = rng.standard_normal((n - 1, m))
    rc, P, K, info = cdare.solve(A, B, np.eye(n), np.eye(m))
    assert rc != 0 and np.all(np.isfinite(P)) and np.all(np.isfinite(K))
    # a warm start that fails (P0 far off and non-stabilising) falls back to the cold start
    A = rng.standard_normal((n, n))
    A *= 1.1 / np.abs(np.linalg.eigvals(A)).max()
    B = rng.standard_normal((n, m))
    rc, P, K, info = cdare.solve(A, B, np.eye(n), np.eye(m), np.zeros((n, n)))
    assert rc == 0 and info.warm_failed == 1 and info.cold == 1
    assert np.linalg.norm(P - scipy.linalg.solve_discrete_are(A, B, np.eye(n), np.eye(m))) <= 1e-9 * np.linalg.norm(P)
    # NaN in the data: an error, not NaN gains
    A[0, 0] = np.nan
    rc, P, K, info = cdare.solve(A, B, np.eye(n), np.eye(m))
    assert rc != 0 and np.all(np.isfinite(K))
    # sizes beyond the limits are refused
    big = 40
    rc, *_ = cdare.solve(np.eye(big) * 0.5, np.ones((big, 2)), np.eye(big), np.eye(2))
    assert rc == -1
