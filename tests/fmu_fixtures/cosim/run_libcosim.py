"""Run an .ssp in libcosim (libcosimpy) and write every Real output to CSV.

``python run_libcosim.py SYSTEM.ssp OUT.csv N_STEPS [SYSTEM.ssp OUT.csv N_STEPS ...]``
(several systems in one process save its start-up) -- the columns are
``time`` then ``component.variable`` for every output, rows after each step
(libcosim has no row for the initial time).  Run with libpython preloaded
(``LD_PRELOAD``) since the FMUs are pythonfmu ones.
"""
import sys

import numpy as np
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

log_output_level(CosimLogLevel.WARNING)  # before anything else (docs/design.md section 5)

from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType  # noqa: E402
from libcosimpy.CosimExecution import CosimExecution  # noqa: E402
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402


def main(ssp: str, out: str, n_steps: int) -> None:
    ex = CosimExecution.from_ssp_file(ssp)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    columns = []
    for info in sorted(ex.slave_infos(), key=lambda i: i.index):
        for v in ex.slave_variables(info.index):
            if v.causality == CosimVariableCausality.OUTPUT.value and v.type == CosimVariableType.REAL.value:
                columns.append((info.name.decode(), v.name.decode(), info.index, v.reference))
    # one observer call per slave and step (not per variable): the long runs read tens of
    # thousands of steps; the columns keep their order
    by_slave: dict[int, list[int]] = {}
    for _, _, idx, ref in columns:
        by_slave.setdefault(idx, []).append(ref)
    rows = []
    for _ in range(n_steps):
        ex.step(1)
        row = [ex.status().current_time * 1e-9]
        for idx, refs in by_slave.items():
            row += obs.last_real_values(idx, refs)
        rows.append(row)
    header = ",".join(["time"] + [f"{c}.{v}" for c, v, _, _ in columns])
    np.savetxt(out, np.array(rows), delimiter=",", header=header, comments="")


if __name__ == "__main__":
    args = sys.argv[1:]
    for i in range(0, len(args), 3):
        main(args[i], args[i + 1], int(args[i + 2]))
