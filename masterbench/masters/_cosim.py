"""Shared code of the adapters of this project's master (:mod:`cosim`)."""
from __future__ import annotations

import time
import warnings

import numpy as np

from ..case import Case, Context, Run
from . import Master


class CosimMaster(Master):
    """``cosim.Simulation(system, step=h, algorithm=..., **options)`` on the case's SSP."""

    missing_reasons = {
        "rollback": "on_discard='fail' (the default) stops at the first fmi2Discard; the -retry variant retries",
        "loop-iteration": "algebraic_loops='auto' does not iterate; the -iterate variant does",
    }

    def __init__(self, name: str, algorithm: str, *, options: dict | None = None,
                 features: frozenset[str] = frozenset({"multi-rate", "model-exchange"}),
                 tags: frozenset[str] | None = None,
                 description: str = ""):
        self.name = name
        self.algorithm = algorithm
        self.options = dict(options or {})
        self.features = frozenset(features)
        self.tags = tags
        opts = ", ".join(f"{k}={v!r}" for k, v in self.options.items())
        self.description = description or f"this project's master, algorithm={algorithm!r}" + (f", {opts}" if opts else "")

    def run(self, case: Case, h: float, ctx: Context) -> Run:
        from cosim import AlgebraicLoopError, FmuCallError, Simulation, SystemValidationError, load_system

        system = load_system(ctx.ssp)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                sim = Simulation(system, step=h, algorithm=self.algorithm, **self.options)
            except (SystemValidationError, AlgebraicLoopError, ValueError) as exc:
                return Run(h, np.zeros(0), {}, unsupported=f"refused: {' '.join(str(exc).split())}")
            err = None
            t0 = None
            try:
                sim.initialize()
                t0 = time.perf_counter()
                result = sim.run()  # the stepping loop only: initialized above
            except (FmuCallError, AlgebraicLoopError) as exc:
                result = exc.result
                err = " ".join(str(exc).split("\n")[0].split())
            finally:
                wall = time.perf_counter() - t0 if t0 is not None else 0.0
                sim.close()
        if result is None:
            return Run(h, np.zeros(0), {}, error=err or "no result")
        n = max(len(result) - 1, 0)
        values = {name: np.asarray(result[name], dtype=float) for name in case.outputs if name in result.names}
        note = ""
        if getattr(result, "rejections", None):
            note = f"{len(result.rejections)} step rejections"
        events = [{"component": e.component, "time": float(e.time), "kind": e.kind}
                  for e in getattr(result, "events", [])]
        return Run(h, np.asarray(result.time, dtype=float), values, error=err,
                   us_per_step=wall / n * 1e6 if n else None, n_steps=n, note=note, events=events)
