"""Known RBF-ARX systems and seeded data, for tests and benchmarks.

:func:`example_model` builds a stable state-dependent ARX system with known
RBF coefficients; :func:`example_data` drives it with slow sines plus white
noise (the paper's identification signal in spirit) so that ``w`` sweeps the
region where the Gaussians vary, and adds white output noise.
"""

from __future__ import annotations

import numpy as np

from sysid.data import IdData
from sysid.rbfarx import RbfArxModel

__all__ = ["example_model", "example_data", "max_spectral_radius"]


def _ar_from_poles(poles: np.ndarray) -> np.ndarray:
    """Predictor coefficients a_k of ``y(t) = sum a_k y(t-k)`` with these poles."""
    c = np.real(np.poly(poles))          # z^n + c1 z^(n-1) + ...
    return -c[1:]


def example_model(ny: int = 2, nu: int = 1, nk: int = 1, h: int = 1, seed: int = 0
                  ) -> RbfArxModel:
    """A stable MIMO RBF-ARX system with known coefficients (w in about [-1, 1]).

    Per output the AR part has a complex pole pair (radius 0.85, angle 0.25
    rad) when the Gaussians are zero, and radius 0.75, angle 0.4 at their
    peak; extra lags get small real poles. Cross-couplings, offsets and the
    input matrices are seeded; the B part changes by about 60 % across w.
    """
    rng = np.random.default_rng(seed)
    p, m = 3, 4

    def poles(r, th):
        extra = [0.2 * (-1) ** i for i in range(max(0, ny - 2))]
        base = [r * np.exp(1j * th), r * np.exp(-1j * th)] + extra
        return np.array(base[:ny]) if ny >= 2 else np.array([r])

    a0 = _ar_from_poles(poles(0.85, 0.25))
    a1 = _ar_from_poles(poles(0.75, 0.40))
    Aw = np.zeros((1 + h, ny, p, p))
    for k in range(ny):
        Aw[0, k] = np.diag(np.full(p, a0[k])) + (0.02 * rng.standard_normal((p, p))
                                                 if k == 0 else 0.0)
        np.fill_diagonal(Aw[0, k], a0[k])
        for j in range(1, h + 1):
            Aw[j, k] = np.diag(np.full(p, (a1[k] - a0[k]) / h))
    Cw = np.vstack([0.02 * rng.standard_normal(p)] +
                   [0.03 * rng.standard_normal(p) for _ in range(h)])
    B0 = 0.06 * rng.standard_normal((nu, p, m))
    B0[0] += 0.06 * np.array([[1.0, -0.6, 0.4, 0.0], [0.0, 1.0, -1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    Bw = np.zeros((1 + h, nu, p, m))
    Bw[0] = B0
    for j in range(1, h + 1):
        Bw[j] = 0.6 / h * B0
    ang = np.linspace(0, 2 * np.pi, h, endpoint=False)
    Z_Y = 0.35 * np.column_stack([np.cos(ang), np.sin(ang)]) + np.array([0.1, -0.1])
    Z_U = 0.35 * np.column_stack([np.cos(ang + np.pi), np.sin(ang + np.pi)]) - np.array([0.1, 0.0])
    lam_Y = np.tile([2.0, 3.0], (h, 1))
    lam_U = np.tile([1.5, 2.5], (h, 1))
    model = RbfArxModel(ny, nu, nk, h, Z_Y, lam_Y, Z_U, lam_U, Cw, Aw, Bw,
                        metadata={"kind": "synthetic example", "seed": seed})
    return model


def max_spectral_radius(model: RbfArxModel, grid: np.ndarray | None = None) -> float:
    """Largest spectral radius of the frozen AR companion matrix over a w grid."""
    if grid is None:
        g = np.linspace(-1.5, 1.5, 13)
        grid = np.array([[a, b] for a in g for b in g])
    worst = 0.0
    p, ny = 3, model.ny
    for w in grid:
        A = model.local(w).A
        comp = np.zeros((p * ny, p * ny))
        comp[:p] = np.hstack(list(A))
        comp[p:, :-p] = np.eye(p * (ny - 1))
        worst = max(worst, float(np.abs(np.linalg.eigvals(comp)).max()))
    return worst


def example_data(model: RbfArxModel, N: int = 800, seed: int = 1, noise_std: float = 0.01,
                 u_amp: float = 1.5, u_noise: float = 0.5) -> tuple[IdData, np.ndarray]:
    """Seeded data from ``model``: slow sines + white noise in, white noise out.

    The noise ``e`` enters the difference equation (equation error, as in
    the ARX/RBF-ARX model), so the one-step residual std of the true model
    equals ``noise_std``.

    Returns
    -------
    data : IdData
    e : (N, 3) the noise sequence
    """
    rng = np.random.default_rng(seed)
    t = np.arange(N) * 0.1
    freqs = np.array([0.05, 0.07, 0.11, 0.13])
    phases = rng.uniform(0, 2 * np.pi, 4)
    u = u_amp * np.sin(2 * np.pi * freqs * t[:, None] + phases) \
        + u_noise * rng.standard_normal((N, 4))
    e = noise_std * rng.standard_normal((N, 3))
    y = model.simulate(u, e=e)
    return IdData(u, y, 0.1, {"seed": seed, "noise_std": noise_std, "synthetic": True}), e
