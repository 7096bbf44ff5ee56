"""Cost per sample of the native (C) RBFARXLQR beside the Python core.

``python -m benchmarks.bench_native_rbfarx`` runs the RBF-ARX global LQR's Python core in closed
loop with the truth plant (the 60 s schedule of :mod:`benchmarks.bench_identification`), records
the measurements and setpoints it saw, replays them into the C model (native/models/RBFARXLQR.c
with native/common/*.c, compiled here with the native FMUs' flags) and prints, for both, the
median and 95th percentile cost of one sample (RBF-ARX linearisation, state space, warm-started
DARE, steady state, state rebuild, saturation), plus the largest difference of their commands.
The C figure is timed inside C (clock_gettime around qf_do_step); the goal is <= 50 us.
"""
from __future__ import annotations

import ctypes
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["bench_native_rbfarx", "main"]

ROOT = Path(__file__).resolve().parent.parent
NATIVE = ROOT / "native"
DESIGN_FILE = "rbfarx_lqr_design.json"

_SHIM = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include "qfmu.h"
#include "RBFARXLQR.h"

static char last[2048];
static void b_log(const qf_env *env, qf_status status, const char *fmt, ...)
{
    (void)env; (void)status;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(last, sizeof last, fmt, ap);
    va_end(ap);
}
const char *b_last(void) { return last; }
size_t b_size(void) { return sizeof(ModelData); }

/* n samples of h = Ts: inputs (n x 6: pitch roll yaw pitch_ref roll_ref yaw_ref) -> out (n x 4),
 * dt[2k], dt[2k+1] = wall and thread CPU seconds spent in qf_do_step of sample k,
 * steps[2k], steps[2k+1] = its DARE's Newton steps and Smith doublings. Returns 0 or the failing status. */
int b_run(const char *resource_dir, int n, const double *inp, double *out, double *dt, const double *u_start,
          int *steps)
{
    static ModelData d;
    qf_env env = {"bench", resource_dir, 0.0, b_log, NULL};
    memset(&d, 0, sizeof d);
    qf_set_start_values(&d);
    d.u_start_Vf = u_start[0]; d.u_start_Vr = u_start[1]; d.u_start_Vl = u_start[2]; d.u_start_Vb = u_start[3];
    int rc = qf_initialize(&d, 0.0, &env);
    if (rc) return rc;
    for (int k = 0; k < n; k++) {
        const double *x = inp + 6 * k;
        d.pitch = x[0]; d.roll = x[1]; d.yaw = x[2]; d.pitch_ref = x[3]; d.roll_ref = x[4]; d.yaw_ref = x[5];
        struct timespec a, b, ca, cb;
        env.time = k * d.Ts;
        clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ca);
        clock_gettime(CLOCK_MONOTONIC, &a);
        rc = qf_do_step(&d, k * d.Ts, d.Ts, &env);
        clock_gettime(CLOCK_MONOTONIC, &b);
        clock_gettime(CLOCK_THREAD_CPUTIME_ID, &cb);
        if (rc) return rc;
        dt[2 * k] = (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
        dt[2 * k + 1] = (double)(cb.tv_sec - ca.tv_sec) + 1e-9 * (double)(cb.tv_nsec - ca.tv_nsec);
        steps[2 * k] = d.dare_info.newton_steps; steps[2 * k + 1] = d.dare_info.doublings;
        out[4 * k] = d.Vf; out[4 * k + 1] = d.Vr; out[4 * k + 2] = d.Vl; out[4 * k + 3] = d.Vb;
    }
    return 0;
}
"""


def _build(out: Path) -> ctypes.CDLL:
    (out / "shim.c").write_text(_SHIM)
    sources = [str(p) for p in sorted((NATIVE / "common").glob("*.c"))]
    sources += [str(NATIVE / "models" / "RBFARXLQR.c"), str(out / "shim.c")]
    lib = out / "librbfarx_bench.so"
    cmd = ["gcc", "-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-shared",
           *(f"-I{NATIVE / d}" for d in ("common", "include", "models")), "-o", str(lib), *sources, "-lm"]
    subprocess.run(cmd, check=True, capture_output=True)
    dll = ctypes.CDLL(str(lib))
    dll.b_last.restype = ctypes.c_char_p
    return dll


def bench_native_rbfarx(stop: float = 60.0, repeats: int = 5) -> dict[str, float]:
    """Median / p95 cost per sample [us] of the Python core and of the C model on the same inputs."""
    from controller_fmu.rbfarx_lqr import RbfArxLqrDesign, RbfArxLQRController
    from experiments.inprocess import run_loop
    from plant_model.params import TestbedParams
    from plant_model.testbed import TestbedPlant, trim
    from signals.schedule import SetpointSchedule, WhiteNoise
    from experiments.identification import HOME, identify

    design = RbfArxLqrDesign(identify().rbfarx)
    u0 = tuple(float(v) for v in trim(TestbedParams(), HOME[0], HOME[1])[0])
    sched = SetpointSchedule.parse("0 22 20 0; 5 35 30 10; 20 8 8 -10; 35 30 12 0; 50 22 20 0")
    ctrl = RbfArxLQRController(design, u_start=u0)
    times, inputs, outputs = [], [], []
    step = ctrl.step

    def timed(y, ref):
        inputs.append([*map(float, y), *map(float, ref)])
        t = time.perf_counter()
        u = step(y, ref)
        times.append(time.perf_counter() - t)
        outputs.append(list(u))
        return u

    ctrl.step = timed  # type: ignore[method-assign]
    run_loop(TestbedPlant(TestbedParams(), seed=11, initial_deg=HOME), ctrl, sched, WhiteNoise((0.3,) * 4, 1), stop)
    inp = np.ascontiguousarray(inputs, dtype=float)
    n = inp.shape[0]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        lib = _build(tmp)
        res = tmp / "resources"
        res.mkdir()
        (res / DESIGN_FILE).write_text(design.to_json())
        out = np.zeros((n, 4))
        dts = []
        steps = np.zeros((n, 2), dtype=np.intc)
        for _ in range(repeats):
            dt = np.zeros((n, 2))
            rc = lib.b_run(str(res).encode(), n, inp.ctypes.data_as(ctypes.c_void_p),
                           out.ctypes.data_as(ctypes.c_void_p), dt.ctypes.data_as(ctypes.c_void_p),
                           np.asarray(u0).ctypes.data_as(ctypes.c_void_p), steps.ctypes.data_as(ctypes.c_void_p))
            if rc:
                raise RuntimeError(f"native RBFARXLQR failed ({rc}): {lib.b_last().decode()}")
            dts.append(dt)
    c_us = 1e6 * np.min([d[:, 0] for d in dts], axis=0)  # best of the repeats per sample: the machine is shared
    c_cpu = 1e6 * np.min([d[:, 1] for d in dts], axis=0)
    py_us = 1e6 * np.array(times)
    return {"samples": float(n), "py_median_us": float(np.median(py_us)), "py_p95_us": float(np.percentile(py_us, 95)),
            "c_median_us": float(np.median(c_us)), "c_p95_us": float(np.percentile(c_us, 95)),
            "c_first_us": float(c_us[0]), "c_cpu_median_us": float(np.median(c_cpu)),
            "max_abs_du": float(np.abs(out - np.array(outputs)).max()),
            "py_cold": float(ctrl.solver.n_fallback),
            "newton_hist": {int(v): int(c) for v, c in zip(*np.unique(steps[1:, 0], return_counts=True))},
            "doublings_median": float(np.median(steps[1:, 1]))}


def main(argv: list[str] | None = None) -> None:
    r = bench_native_rbfarx()
    print(f"RBFARXLQR sample, {int(r['samples'])} samples of the 60 s closed loop "
          f"({int(r['py_cold'])} cold DARE start):")
    print(f"  Python core: median {r['py_median_us']:.0f} us, p95 {r['py_p95_us']:.0f} us")
    print(f"  native C:    median {r['c_median_us']:.0f} us, p95 {r['c_p95_us']:.0f} us "
          f"(first, cold: {r['c_first_us']:.0f} us); goal <= 50 us; "
          f"{r['py_median_us'] / r['c_median_us']:.1f}x faster")
    print(f"               thread CPU time median {r['c_cpu_median_us']:.0f} us")
    print(f"  max |U_C - U_Python| on the same inputs: {r['max_abs_du']:.1e} V")
    hist = ", ".join(f"{k}: {v}" for k, v in r["newton_hist"].items())
    print(f"  warm DARE: Newton steps per sample (count) {hist}; median {r['doublings_median']:.0f} Smith doublings")


if __name__ == "__main__":
    main()
