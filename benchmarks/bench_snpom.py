"""Timing of SNPOM and of the per-sample controller math.

``python -m benchmarks.bench_snpom`` prints

- SNPOM on an 800-sample, paper-order problem (ny=3, nu=1, nk=2, h=1,
  3 starts) from :mod:`experiments.identification.synthetic` (target: under 60 s on 2 cores);
- the per-sample cost of what the RBF-ARX global LQR does every 0.1 s:
  local linearisation, state space, DARE (cold and warm-started).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from controller_fmu.lqr import DareSolver, dlqr
from experiments.identification.synthetic import example_data, example_model
from sysid.rbfarx import RbfArxFit, fit_rbfarx

__all__ = ["bench_snpom", "bench_controller_step", "main"]


def bench_snpom(N: int = 800, ny: int = 3, nu: int = 1, nk: int = 2, h: int = 1,
                n_starts: int = 3, seed: int = 0) -> tuple[float, RbfArxFit]:
    """Wall time [s] of :func:`fit_rbfarx` on synthetic data, and the fit."""
    true = example_model(ny, nu, nk, h, seed=seed)
    data, _ = example_data(true, N, seed=seed + 1, noise_std=0.01)
    t = time.perf_counter()
    fit = fit_rbfarx(data, ny, nu, nk, h, n_starts=n_starts, seed=seed)
    return time.perf_counter() - t, fit


def bench_controller_step(n_samples: int = 300, seed: int = 0) -> dict[str, float]:
    """Median per-sample times [ms] of linearise + state space + DARE.

    w follows a slow sweep (as in closed loop), so consecutive (A, B) change
    slowly; the warm-started solver reuses the previous P.
    """
    model = example_model(3, 1, 2, 1, seed=seed)
    ss0 = model.local([0.0, 0.0]).state_space()
    Q = np.eye(ss0.n_states)
    R = 0.1 * np.eye(4)
    t = np.arange(n_samples) * 0.1
    ws = np.column_stack([np.sin(0.2 * t), np.cos(0.13 * t)])
    solver = DareSolver(Q, R)
    cold, warm, lin = [], [], []
    for w in ws:
        t0 = time.perf_counter()
        ss = model.local(w).state_space()
        t1 = time.perf_counter()
        dlqr(ss.A, ss.B, Q, R)
        t2 = time.perf_counter()
        solver.solve(ss.A, ss.B)
        t3 = time.perf_counter()
        lin.append(t1 - t0)
        cold.append(t2 - t1)
        warm.append(t3 - t2)
    return {"linearise_ms": 1e3 * float(np.median(lin)),
            "dare_cold_ms": 1e3 * float(np.median(cold)),
            "dare_warm_ms": 1e3 * float(np.median(warm)),
            "warm_fallbacks": float(solver.n_fallback), "samples": float(n_samples)}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--N", type=int, default=800)
    ap.add_argument("--starts", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    elapsed, fit = bench_snpom(N=args.N, n_starts=args.starts, seed=args.seed)
    print(f"SNPOM N={args.N} ny=3 nu=1 nk=2 h=1 starts={args.starts}: {elapsed:.2f} s "
          f"(target < 60 s)")
    print(fit.summary())
    c = bench_controller_step(seed=args.seed)
    print(f"per sample: linearise+state space {c['linearise_ms']:.3f} ms, "
          f"DARE cold {c['dare_cold_ms']:.3f} ms, warm {c['dare_warm_ms']:.3f} ms "
          f"({int(c['warm_fallbacks'])} fallbacks in {int(c['samples'])}); target < 2 ms")


if __name__ == "__main__":
    main()
