"""Run one master on one case, every step of the case, in this process.

``python -m masterbench.worker JOB.json`` -- the suite starts one worker per
(case, master) so that a crash or a hang of the master costs only that
cell.  The job names the master, the case, the SSP and the folders; the
runs are written to the job's ``out`` file after every step (a killed
worker leaves the steps it finished).
"""
from __future__ import annotations

import json
import sys
import traceback
from pathlib import Path

import numpy as np

from .case import Context, Run
from .cases import load as load_case
from .masters import load as load_master


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    job = json.loads(Path(argv[0]).read_text())
    case, master = load_case(job["case"]), load_master(job["master"])
    ctx = Context(ssp=Path(job["ssp"]), fmu_dir=Path(job["fmu_dir"]), workdir=Path(job["workdir"]))
    ctx.workdir.mkdir(parents=True, exist_ok=True)
    out = Path(job["out"])
    runs: list[dict] = []
    for h in job["steps"]:
        try:
            run = master.run(case, float(h), ctx)
        except Exception as exc:  # an adapter bug or an exception of the master's own API
            tb = traceback.format_exc(limit=3).strip().splitlines()
            run = Run(float(h), np.zeros(0), {}, error=f"adapter error: {type(exc).__name__}: {exc} "
                                                      f"({' | '.join(tb[-3:])})")
        runs.append(run.to_json())
        out.write_text(json.dumps({"runs": runs}))
        if run.unsupported is not None:
            break
    return 0


if __name__ == "__main__":
    sys.exit(main())
