"""libcosim (Open Simulation Platform) through libcosimpy: its SSP import and
fixed-step algorithm (a Jacobi scheme: all outputs read, all inputs set, all
FMUs stepped; per-component steps from ``osp:StepSizeHint``).

Runs in the worker process; pythonfmu FMUs (a project-FMU case without the
native flavour built) need libpython preloaded in this C host, which
:meth:`Libcosim.env` arranges.
"""
from __future__ import annotations

import sysconfig
import time
from pathlib import Path

import numpy as np

from ..case import Case, Context, Run
from . import Master


def _pythonfmu_case(case: Case, fmu_dir: Path) -> bool:
    from ..build import project_fmu_dir

    project = [p.fmu_name for p in case.parts if p.model is None]
    return bool(project) and project_fmu_dir(project, fmu_dir.parent).name != "native"


class Libcosim(Master):
    name = "libcosim"
    description = "libcosim via libcosimpy: CosimExecution.from_ssp_file, fixed-step (Jacobi) algorithm"
    features = frozenset({"multi-rate"})
    missing_reasons = {
        "model-exchange": "libcosim imports Co-Simulation FMUs only (no Model Exchange, no solver of its own)",
        "rollback": "libcosim's fixed-step algorithm does not retry a discarded step",
        "loop-iteration": "libcosim's fixed-step algorithm does not iterate algebraic loops",
    }

    def env(self, case: Case) -> dict[str, str]:
        from ..build import DEFAULT_DEST

        if not _pythonfmu_case(case, DEFAULT_DEST):
            return {}
        libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
        return {"LD_PRELOAD": str(libpython), "PYTHONPATH": sysconfig.get_paths()["purelib"]}

    def run(self, case: Case, h: float, ctx: Context) -> Run:
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

        log_output_level(CosimLogLevel.WARNING)  # first (docs/design.md section 5)
        from libcosimpy._internal import get_last_error_message
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimObserver import CosimObserver

        from ..build import write_case_ssp

        ssp = ctx.ssp
        if h != case.steps[0]:
            ssp = write_case_ssp(case, ctx.workdir / f"{case.name}_h{h:g}.ssp", ctx.fmu_dir, h)
        ex = CosimExecution.from_ssp_file(str(ssp))
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        index = {info.name.decode(): info.index for info in ex.slave_infos()}
        readers = []
        for name in case.outputs:
            comp, var = name.split(".", 1)
            idx = index[comp]
            v = next(v for v in ex.slave_variables(idx) if v.name.decode() == var)
            get = {CosimVariableType.REAL.value: obs.last_real_values,
                   CosimVariableType.INTEGER.value: obs.last_integer_values,
                   CosimVariableType.BOOLEAN.value: obs.last_boolean_values}[v.type]
            readers.append((name, get, idx, v.reference))
        n = int(round((case.stop_time - case.start_time) / h))
        times, rows, err, wall = [], [], None, 0.0
        for _ in range(n):
            t0 = time.perf_counter()
            ok = ex.step(1)
            wall += time.perf_counter() - t0
            if not ok:
                err = f"CosimExecution.step failed at t = {ex.status().current_time * 1e-9:.9g}: {get_last_error_message()}"
                break
            times.append(ex.status().current_time * 1e-9)
            rows.append([float(get(idx, [ref])[0]) for _, get, idx, ref in readers])
        data = np.array(rows, dtype=float).reshape(len(rows), len(readers))
        values = {name: data[:, i] for i, (name, *_r) in enumerate(readers)}
        k = len(times)
        return Run(h, np.array(times), values, error=err, us_per_step=wall / k * 1e6 if k else None, n_steps=k)


MASTERS = [Libcosim()]
