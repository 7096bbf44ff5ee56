"""two-mass-stiff: the two-mass oscillator with a stiff coupling spring (kc = 100).

With exact sub-steps and a held coupling force, one Jacobi macro step has a
spectral radius above one (1.0066 at h = 0.02 s: the amplitude grows as
1.0066^n), while Gauss-Seidel's is exactly one (computed from the step
matrices in ``spectral_radius``).  Over 10 s at h = 0.02 s Jacobi's
positions grow to about 18 m from an initial 1 m; Gauss-Seidel stays within
1.2 m.  Reference: the closed form expm(A t) z0.
"""
from __future__ import annotations

import math

import numpy as np

from ...case import Case
from ..two_mass import CONNECTIONS, K1, K2, M1, M2, oscillator_parts, oscillator_reference, sweep_score

KC_STIFF = 100.0
_REF = oscillator_reference(kc=KC_STIFF)


def _step_matrix(m, k, kc, h):
    """[x, v](t+h) = A [x, v](t) + B x_other, the MbMass step."""
    w = math.sqrt((k + kc) / m)
    c, s, g = math.cos(w * h), math.sin(w * h), kc / (k + kc)
    return np.array([[c, s / w], [-w * s, c]]), np.array([g * (1 - c), g * w * s])


def spectral_radius(algorithm: str, h: float, kc: float = KC_STIFF) -> float:
    """Spectral radius of one macro step of the scheme ('jacobi' or 'gauss-seidel')."""
    a1, b1 = _step_matrix(M1, K1, kc, h)
    a2, b2 = _step_matrix(M2, K2, kc, h)
    m = np.zeros((4, 4))
    m[0:2, 0:2], m[0:2, 2] = a1, b1
    m[2:4, 2:4] = a2
    if algorithm == "jacobi":
        m[2:4, 0] = b2
    else:  # m2 sees m1's new position
        m[2:4, :] += np.outer(b2, m[0, :])
    return float(max(abs(np.linalg.eigvals(m))))


CASE = Case(
    name="two-mass-stiff",
    title="Two-mass oscillator, stiff coupling (kc = 100 N/m)",
    description=" ".join(__doc__.split()),
    criterion="completes at h = 0.02, 0.01, 0.005 s and stays bounded: max |x| at most 1.5 times the "
              "reference amplitude at every step (Jacobi diverges at h = 0.02 s, Gauss-Seidel survives)",
    parts=oscillator_parts(kc=KC_STIFF),
    connections=CONNECTIONS,
    stop_time=10.0,
    steps=(0.02, 0.01, 0.005),
    outputs=("m1.x", "m2.x"),
    score=lambda case, runs: sweep_score(case, runs, _REF, order_range=None, bounded=1.5),
    reference_note="closed form expm(A t) z0",
)
