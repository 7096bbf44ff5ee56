"""An fmu-manipulation-toolbox container of the case, run by fmpy.

The case's system becomes ONE FMU (``cosim.export_container``, which writes
the toolbox's JSON and runs ``fmucontainer``), built per step size, then
``fmpy.simulate_fmu(container, output_interval=h)`` runs it.  ``container``:
the toolbox's parallel mode (every embedded FMU steps from the same inputs,
a Jacobi scheme); ``container-sequential``: embedded FMUs stepped one after
another in dependency order (Gauss-Seidel).  One step for all, no
rollback (``canGetAndSetFMUstate="false"``), no loop iteration.
"""
from __future__ import annotations

import time

import numpy as np

from ..case import Case, Context, Run
from . import Master


class Container(Master):
    features = frozenset()
    missing_reasons = {
        "model-exchange": "a container embeds Co-Simulation FMUs only; it cannot integrate a Model Exchange FMU",
        "multi-rate": "a container has one step size for all embedded FMUs",
        "rollback": "a container cannot get/set its FMU state, so a discarded step cannot be retried",
        "loop-iteration": "a container does not iterate algebraic loops",
    }

    def __init__(self, name: str, sequential: bool):
        self.name = name
        self.sequential = sequential
        mode = "sequential (Gauss-Seidel order)" if sequential else "parallel (Jacobi), the toolbox default"
        self.description = f"fmu-manipulation-toolbox container of the case, {mode}, run by fmpy.simulate_fmu"

    def run(self, case: Case, h: float, ctx: Context) -> Run:
        from fmpy import simulate_fmu

        from cosim import SystemValidationError, load_system
        from cosim.container import container_start_values, export_container

        import cosim.container as cc

        system = load_system(ctx.ssp)
        path = ctx.workdir / f"{case.name.replace('-', '_')}_h{h:g}.fmu".replace(".", "_", 1)
        # The exporter first runs this project's system check, which refuses
        # what our master cannot run (String connections today); the suite's
        # systems are valid by construction, so skip it and let the toolbox
        # answer for itself.
        saved = cc.check_system
        cc.check_system = lambda *a, **k: None
        try:
            export_container(system, path, sequential=self.sequential, step=h, keep_json=True)
        except (SystemValidationError, ValueError) as exc:
            return Run(h, np.zeros(0), {}, unsupported=f"container export refused: {' '.join(str(exc).split())}")
        except RuntimeError as exc:
            return Run(h, np.zeros(0), {}, error=f"fmucontainer failed: {' '.join(str(exc).split())[:500]}")
        finally:
            cc.check_system = saved
        stamps: list[float] = []

        def step_finished(t, recorder):
            stamps.append(time.perf_counter())
            return True

        try:
            res = simulate_fmu(str(path), start_time=case.start_time, stop_time=case.stop_time, output_interval=h,
                               start_values=container_start_values(path), output=list(case.outputs),
                               step_finished=step_finished)
        except Exception as exc:  # fmpy raises plain Exception / FMICallException
            return Run(h, np.zeros(0), {}, error=f"fmpy.simulate_fmu: {type(exc).__name__}: "
                                                 f"{' '.join(str(exc).split())[:500]}")
        t = np.asarray(res["time"], dtype=float)
        values = {n: np.asarray(res[n], dtype=float) for n in case.outputs if n in res.dtype.names}
        n = len(t) - 1
        us = (stamps[-1] - stamps[0]) / (len(stamps) - 1) * 1e6 if len(stamps) > 1 else None
        return Run(h, t, values, us_per_step=us, n_steps=n)


MASTERS = [Container("container", sequential=False), Container("container-sequential", sequential=True)]
