"""Cost of one 0.1 s step of the testbed truth model: native (C) FMU vs the Python core.

Figures printed (noise, quantization and turbulence on, default parameters, 8 RK4
substeps per step, random commands around the yaw trim):

* native FMU, ``fmi2SetReal`` (4 inputs) + ``fmi2DoStep`` timed inside a small C host
  (dlopen of ``binaries/linux64/QuadrotorTestbed.so``, no Python in the loop);
* the same FMU driven from Python through fmpy (ctypes overhead included);
* the Python core ``plant_model.testbed.TestbedPlant.step``;
* the pythonfmu FMU through fmpy.

Goal (issue 9): native ``fmi2DoStep`` <= 5 us per 0.1 s step.

Times are CPU time of the process per step (robust to other processes sharing the
machine), best of 3 runs; the C host also prints the wall-clock time.

Usage: ``python -m benchmarks.bench_native_plant`` (builds the FMUs into a temporary
folder when ``fmus/`` has none).
"""
from __future__ import annotations

import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

STEPS = 20000

_HOST = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)c; fprintf(stderr, "[%s %d] %s\n", n, (int)s, m);
}
#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(h, #name); if (!name) { puts("no " #name); return 2; }
int main(int argc, char **argv) {
    void *h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!h) { printf("dlopen: %s\n", dlerror()); return 2; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2DoStep) LOAD(fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("bench", fmi2CoSimulation, argv[2], argv[3], &cb, fmi2False, fmi2False);
    if (!c) { puts("instantiate failed"); return 2; }
    int steps = atoi(argv[4]);
    unsigned int vr_in[4], vr_out[3];
    for (int i = 0; i < 4; i++) vr_in[i] = (unsigned)atoi(argv[5 + i]);
    for (int i = 0; i < 3; i++) vr_out[i] = (unsigned)atoi(argv[9 + i]);
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmi2EnterInitializationMode(c);
    fmi2ExitInitializationMode(c);
    double *u = malloc(sizeof(double) * 4 * steps), y[3], sum = 0.0;
    srand(1);
    for (int k = 0; k < 4 * steps; k++) u[k] = 4.0 * ((double)rand() / RAND_MAX - 0.5) + ((k % 4) == 3 ? 4.9 : 0.0);
    struct timespec t0, t1, c0, c1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
    for (int k = 0; k < steps; k++) {
        fmi2SetReal(c, vr_in, 4, u + 4 * k);
        if (fmi2DoStep(c, k * 0.1, 0.1, fmi2True) != fmi2OK) { printf("step %d failed\n", k); return 1; }
        fmi2GetReal(c, vr_out, 3, y);
        sum += y[0];
    }
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double us = ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / 1e3 / steps;
    double cpu = ((c1.tv_sec - c0.tv_sec) * 1e9 + (c1.tv_nsec - c0.tv_nsec)) / 1e3 / steps;
    printf("%.4f %.4f %.6f\n", cpu, us, sum / steps);
    fmi2FreeInstance(c);
    free(u);
    return 0;
}
"""


def _fmus() -> Path:
    d = ROOT / "fmus"
    if (d / "native" / "QuadrotorTestbed.fmu").is_file() and (d / "QuadrotorTestbed.fmu").is_file():
        return d
    import build_fmus

    out = Path(tempfile.mkdtemp(prefix="bench_native_")) / "fmus"
    build_fmus.build(out, only=["QuadrotorTestbed"], quiet=True, flavours=("pythonfmu", "native"))
    return out


def _c_host(fmu: Path, steps: int) -> tuple[float, float]:
    from fmpy import extract, read_model_description

    from fmu_support.native_build import compile_native_library, find_c_compiler, fmi_headers_dir

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unz = Path(extract(str(fmu)))
    tmp = Path(tempfile.mkdtemp(prefix="bench_host_"))
    src = tmp / "host.c"
    src.write_text(_HOST)
    exe = tmp / "host"
    cmd = [find_c_compiler(), "-std=c99", "-O2", "-D_POSIX_C_SOURCE=199309L", f"-I{fmi_headers_dir()}", "-o",
           str(exe), str(src), "-ldl"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    del compile_native_library
    so = unz / "binaries" / "linux64" / "QuadrotorTestbed.so"
    args = [str(exe), str(so), md.guid, (unz / "resources").as_uri(), str(steps),
            *[str(vr[n]) for n in ("Vf", "Vr", "Vl", "Vb")], *[str(vr[n]) for n in ("pitch", "roll", "yaw")]]
    res = subprocess.run(args, capture_output=True, text=True, check=True, timeout=600)
    cpu, wall = res.stdout.split()[:2]
    return float(cpu), float(wall)


def _fmpy(fmu: Path, steps: int) -> float:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier="QuadrotorTestbed",
                  instanceName="bench")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    rng = random.Random(1)
    vin = [vr[n] for n in ("Vf", "Vr", "Vl", "Vb")]
    vout = [vr[n] for n in ("pitch", "roll", "yaw")]
    u = [[rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-2, 2), 4.9 + rng.uniform(-2, 2)] for _ in range(steps)]
    t0 = time.process_time()
    for k in range(steps):
        f.setReal(vin, u[k])
        f.doStep(k * 0.1, 0.1)
        f.getReal(vout)
    dt = (time.process_time() - t0) / steps * 1e6
    f.terminate()
    f.freeInstance()
    return dt


def _core(steps: int) -> float:
    from plant_model.params import TestbedParams
    from plant_model.testbed import TestbedPlant

    pl = TestbedPlant(TestbedParams(), seed=0)
    rng = random.Random(1)
    u = [[rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-2, 2), 4.9 + rng.uniform(-2, 2)] for _ in range(steps)]
    z = [0.0] * 4
    t0 = time.process_time()
    for k in range(steps):
        pl.step(u[k], z, 0.1)
    return (time.process_time() - t0) / steps * 1e6


def main() -> None:
    fmus = _fmus()
    native = fmus / "native" / "QuadrotorTestbed.fmu"
    print("QuadrotorTestbed, one 0.1 s step (8 RK4 substeps, noise + turbulence on)")
    c_us, wall = min(_c_host(native, STEPS) for _ in range(3))
    print(f"  native FMU, fmi2SetReal + fmi2DoStep + fmi2GetReal in a C host : {c_us:8.2f} us  (goal <= 5 us; "
          f"wall clock {wall:.2f} us)")
    nat = min(_fmpy(native, STEPS // 4) for _ in range(3))
    print(f"  native FMU through fmpy (ctypes)                               : {nat:8.2f} us")
    core = min(_core(STEPS // 10) for _ in range(3))
    print(f"  Python core TestbedPlant.step                                  : {core:8.2f} us")
    py = min(_fmpy(fmus / "QuadrotorTestbed.fmu", STEPS // 20) for _ in range(3))
    print(f"  pythonfmu FMU through fmpy                                     : {py:8.2f} us")
    print(f"  native (C host) vs Python core: {core / c_us:.0f}x faster")


if __name__ == "__main__":
    main()
