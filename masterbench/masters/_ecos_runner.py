"""Run one SSP on Ecos; executed by the Ecos venv's Python, not ours.

``python _ecos_runner.py JOB.json`` with ``{"ssp": path, "h": step,
"n_steps": n, "start_time": t0, "parameter_set": name or null,
"outputs": [["comp.var", "Real" | "Integer" | "Boolean"], ...], "out": path}``.
Standard library + ecospy only (this file must not import the project).

``EcosSimulation(step_size=h, ssp_path=...)`` loads the SSP with Ecos's own
SSP 1.0 importer and its fixed-step algorithm; ``init(t0, parameter_set)``
applies the named parameter set; then ``step(1)`` per macro step, the rows
read after each step with the time ``step`` returns (Ecos's own clock,
``t + h`` accumulated).  Only ``step`` is timed, like the other adapters'
stepping loops.  An exception of ecospy (``init`` refused, an unknown
variable) ends the run with its message and keeps the rows so far; a
C++ exception that escapes libecosc aborts this process, which the
adapter reports as a crash.
"""
import json
import math
import sys
import time
import traceback


def main(job_path):
    with open(job_path) as f:
        job = json.load(f)
    names = [name for name, _type in job["outputs"]]
    out = {"time": [], "values": {n: [] for n in names}, "error": None, "us_per_step": None, "version": None}
    sim = None
    try:
        from ecospy import EcosLib, EcosSimulation

        # debug: Ecos logs the FMUs' own messages (a refused doStep says why) at this level, nothing per step
        EcosLib.set_log_level("debug")
        out["version"] = repr(EcosLib.version())
        sim = EcosSimulation(step_size=job["h"], ssp_path=job["ssp"])
        if not sim.init(job["start_time"], job["parameter_set"]):
            raise RuntimeError(f"EcosSimulation.init failed: {EcosLib.get_last_error()}")
        getters = {"Real": sim.get_real, "Integer": sim.get_integer, "Boolean": sim.get_bool}
        # Ecos names a variable "instance::variable"
        readers = [(name, getters[typ], name.replace(".", "::", 1)) for name, typ in job["outputs"]]
        wall = 0.0
        h = job["h"]
        for k in range(job["n_steps"]):
            t0 = time.perf_counter()
            t = sim.step(1)
            wall += time.perf_counter() - t0
            if not math.isfinite(t) or abs(t - (job["start_time"] + (k + 1) * h)) > 1e-6 * max(1.0, abs(t)):
                raise RuntimeError(f"EcosSimulation.step returned t = {t!r} after {k + 1} steps of {h!r} s "
                                   f"({EcosLib.get_last_error() or 'no error message'})")
            row = [float(get(ident)) for _name, get, ident in readers]
            out["time"].append(float(t))
            for (name, _g, _i), v in zip(readers, row):
                out["values"][name].append(v)
        if out["time"]:
            out["us_per_step"] = wall / len(out["time"]) * 1e6
    except Exception as exc:
        tb = traceback.format_exc(limit=4).strip().splitlines()
        out["error"] = f"{type(exc).__name__}: {' '.join(str(exc).split())} ({' | '.join(tb[-3:])})"
        n = min([len(out["time"])] + [len(v) for v in out["values"].values()])
        out["time"] = out["time"][:n]
        out["values"] = {k: v[:n] for k, v in out["values"].items()}
    finally:
        if sim is not None:
            try:
                sim.terminate()
            except Exception as exc:  # noqa: BLE001 -- a failed terminate is noted, the rows are kept
                if out["error"] is None:
                    out["error"] = f"EcosSimulation.terminate: {exc}"
            sim.free()
    with open(job["out"], "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main(sys.argv[1])
