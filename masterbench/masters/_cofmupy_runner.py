"""Run one cofmupy configuration; executed by the cofmupy venv's Python, not ours.

``python _cofmupy_runner.py JOB.json`` with ``{"config": path, "h": step,
"n_steps": n, "outputs": ["comp.var", ...], "out": path}``.  Standard
library + cofmupy only (this file must not import the project).  Rows are
read after every ``Coordinator.do_step`` at ``master.current_time`` (the
time after the step); cofmupy's own results table labels each row with the
time at the start of its step.
"""
import json
import sys
import time
import traceback


def main(job_path):
    with open(job_path) as f:
        job = json.load(f)
    out = {"time": [], "values": {n: [] for n in job["outputs"]}, "error": None, "us_per_step": None}
    try:
        from cofmupy import Coordinator

        coordinator = Coordinator()
        coordinator.start(conf_path=job["config"])
        master = coordinator.master
        wall = 0.0
        for _ in range(job["n_steps"]):
            t0 = time.perf_counter()
            coordinator.do_step(job["h"])
            wall += time.perf_counter() - t0
            outputs = master.get_outputs()
            out["time"].append(float(master.current_time))
            for name in job["outputs"]:
                fmu, var = name.split(".", 1)
                out["values"][name].append(float(outputs[fmu][var][0]))
        if out["time"]:
            out["us_per_step"] = wall / len(out["time"]) * 1e6
    except Exception as exc:
        tb = traceback.format_exc(limit=4).strip().splitlines()
        out["error"] = f"{type(exc).__name__}: {exc} ({' | '.join(tb[-3:])})"
        # keep the rows recorded before the error (all values lists as long as time)
        n = len(out["time"])
        out["values"] = {k: v[:n] for k, v in out["values"].items()}
        out["time"] = out["time"][: min([n] + [len(v) for v in out["values"].values()])]
    with open(job["out"], "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main(sys.argv[1])
