"""Benchmarks of the identification and the identified-model controllers.

``python -m benchmarks.bench_identification`` prints

- SNPOM wall time on the 800-sample global identification set of the truth
  plant (3 seeded starts), at the paper's orders (3, 1, 2, 1) and at the
  orders our AIC selects (target: under 60 s on this 2-core machine);
- the RBF-ARX global LQR's median cost per sample in closed loop with the
  truth plant (linearise + state space + warm-started DARE + state rebuild;
  target under 2 ms), and the gain-scheduled ARX LQR's for comparison;
- the cost of a cached ``identify()`` (what ``build_fmus.py`` pays).
"""
from __future__ import annotations

import time

import numpy as np

__all__ = ["bench_snpom", "bench_controllers", "main"]


def bench_snpom(n_starts: int = 3) -> list[tuple[tuple[int, int, int, int], float, float]]:
    """``[(orders, wall time [s], AIC eq. 28)]`` of SNPOM on the global identification data."""
    from experiments.identification import identify
    from sysid.rbfarx import fit_rbfarx

    ident = identify()
    ident_data, _ = ident.global_split()
    m = ident.rbfarx
    out = []
    for orders in ((3, 1, 2, 1), (m.ny, m.nu, m.nk, m.h)):
        t = time.perf_counter()
        fit = fit_rbfarx(ident_data, *orders, n_starts=n_starts, seed=0)
        out.append((orders, time.perf_counter() - t, fit.model.aic("paper")))
    return out


def bench_controllers(stop: float = 60.0) -> dict[str, dict[str, float]]:
    """Median / 95th percentile cost per sample [ms] of each controller's ``step`` in closed loop."""
    from controller_fmu.gain_scheduled_arx import GainScheduledARXController, design_gain_scheduled
    from controller_fmu.rbfarx_lqr import RbfArxLqrDesign, RbfArxLQRController
    from experiments.inprocess import run_loop
    from plant_model.params import TestbedParams
    from plant_model.testbed import TestbedPlant, trim
    from signals.schedule import SetpointSchedule, WhiteNoise
    from experiments.identification import HOME, identify

    ident = identify()
    u0 = trim(TestbedParams(), HOME[0], HOME[1])[0]
    sched = SetpointSchedule.parse("0 22 20 0; 5 35 30 10; 20 8 8 -10; 35 30 12 0; 50 22 20 0")
    out = {}
    for name, ctrl in (("RBFARXLQR", RbfArxLQRController(RbfArxLqrDesign(ident.rbfarx), u_start=u0)),
                       ("GainScheduledARX", GainScheduledARXController(design_gain_scheduled(ident.arx),
                                                                      u_start=u0))):
        times: list[float] = []
        step = ctrl.step

        def timed(y, ref, _step=step):
            t = time.perf_counter()
            u = _step(y, ref)
            times.append(time.perf_counter() - t)
            return u

        ctrl.step = timed  # type: ignore[method-assign]
        run_loop(TestbedPlant(TestbedParams(), seed=11, initial_deg=HOME), ctrl, sched,
                 WhiteNoise((0.3,) * 4, 1), stop)
        ms = 1e3 * np.array(times)
        out[name] = {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
                     "samples": float(ms.size)}
        if name == "RBFARXLQR":
            out[name]["dare_fallbacks"] = float(ctrl.solver.n_fallback)
    return out


def main(argv: list[str] | None = None) -> None:
    from experiments.identification import identify

    t = time.perf_counter()
    identify()
    print(f"identify() from the cache: {1e3 * (time.perf_counter() - t):.0f} ms "
          f"(first run after a change: see build/identification/<key>/manifest.json)")
    for orders, wall, aic in bench_snpom():
        print(f"SNPOM on the 800-sample global set, orders (ny, nu, nk, h) = {orders}, 3 starts: "
              f"{wall:.2f} s (target < 60 s), AIC {aic:.1f}")
    for name, r in bench_controllers().items():
        extra = f", {int(r['dare_fallbacks'])} cold DARE fallbacks" if "dare_fallbacks" in r else ""
        print(f"{name}: median {r['median_ms']:.3f} ms per sample, p95 {r['p95_ms']:.3f} ms "
              f"({int(r['samples'])} samples{extra}); target < 2 ms")


if __name__ == "__main__":
    main()
