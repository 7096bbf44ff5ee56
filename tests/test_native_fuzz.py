"""Fuzz every native FMU (the session's fmus/native/*.fmu, fmus/fmi3/*.fmu, and the layer's test model),
each in its own process (tests/helpers/native_fuzz_worker.py): seeded random sequences of
set/get/doStep/state/serialize calls with NaN, inf, huge values, odd step sizes,
out-of-order calls and corrupted state bytes.

Pass: the process never crashes (no signal, exit 0), no call returns fmi2Fatal/fmi3Fatal,
and no Real output is non-finite after a step that returned OK. FMUs with Model Exchange
(the plants) are fuzzed as ME instances in every other sequence too (ME calls in any mode,
odd times and states, Euler integrations with events; no non-finite derivative, indicator or
output with an OK status).

``FUZZ_SEQUENCES`` / ``FUZZ_CALLS`` (environment) scale the run (default 40 x 60);
``FUZZ_SEED`` changes the seeds. ``FUZZ_ASAN=1`` rebuilds each FMU's binary from its
``sources/`` with ``-fsanitize=address,undefined`` and runs the worker with the sanitizer
runtimes preloaded: any invalid memory access or undefined behaviour then fails the test.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fmu_support import native_build as nb

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SEQUENCES = int(os.environ.get("FUZZ_SEQUENCES", "40"))
CALLS = int(os.environ.get("FUZZ_CALLS", "60"))
SEED = int(os.environ.get("FUZZ_SEED", "0"))

#: the native models: build_fmus.py makes fmus/native/<Name>.fmu and fmus/fmi3/<Name>.fmu of each
MODELS = sorted(p.stem for p in (ROOT / "native" / "models").glob("*.c"))

pytestmark = pytest.mark.skipif(nb.find_c_compiler() is None, reason="no C compiler: no native FMU to fuzz")


ASAN = os.environ.get("FUZZ_ASAN") == "1"


def _sanitized(fmu: Path, work: Path) -> tuple[Path, dict]:
    """The FMU extracted to ``work`` with its binary rebuilt under ASan + UBSan; env to run it."""
    import zipfile

    cc = nb.find_c_compiler()
    with zipfile.ZipFile(fmu) as z:
        z.extractall(work)
    so = next((work / "binaries").glob("*/*.so"))
    src = work / "sources"
    subprocess.run([cc, "-std=c99", "-g", "-O1", "-fPIC", "-shared", "-fvisibility=hidden", "-fno-omit-frame-pointer",
                    "-fsanitize=address,undefined", "-fno-sanitize-recover=undefined", f"-I{src}", "-o", str(so),
                    *map(str, sorted(src.glob("*.c"))), "-lm"], check=True, capture_output=True)
    libs = [subprocess.run([cc, f"-print-file-name={n}"], capture_output=True, text=True).stdout.strip()
            for n in ("libasan.so", "libubsan.so")]
    env = {**os.environ, "LD_PRELOAD": ":".join(libs), "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
           "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}
    return work, env


def fuzz(fmu: Path, seed: int, tmp: Path | None = None) -> dict:
    target, env = fmu, None
    if ASAN:
        import tempfile

        target, env = _sanitized(fmu, Path(tmp or tempfile.mkdtemp(prefix="asan_")) / fmu.stem)
    res = subprocess.run([sys.executable, str(HERE / "helpers" / "native_fuzz_worker.py"), str(target), str(seed),
                          str(SEQUENCES), str(CALLS)], capture_output=True, text=True, timeout=1200, cwd=str(ROOT),
                         env=env)
    assert res.returncode == 0, (f"{fmu}: the fuzz process died with status {res.returncode} "
                                 f"(negative = signal)\n{res.stderr[-3000:]}")
    report = json.loads(res.stdout.strip().splitlines()[-1])
    print(f"fuzz {fmu.parent.name}/{fmu.name}{' (ASan+UBSan)' if ASAN else ''}: {report['sequences']} sequences, "
          f"{report['calls']} calls, "
          f"statuses OK/Warning/Discard/Error/Fatal = {report['statuses']}")
    assert report["n_violations"] == 0, "\n".join(report["violations"])
    return report


@pytest.mark.parametrize("version", [2, 3], ids=["fmi2", "fmi3"])
def test_fuzz_layer_test_model(qfgain_fmus, version, tmp_path):
    report = fuzz(qfgain_fmus[version], SEED + version, tmp_path)
    assert report["statuses"][3] > 0 and report["statuses"][0] > 0  # errors were provoked, steps were made


@pytest.mark.parametrize("flavour", ["native", "fmi3"])
@pytest.mark.parametrize("name", MODELS)
def test_fuzz_built_native_fmu(fmu_dir, name, flavour, tmp_path):
    """Every native FMU of the session's build (tests/conftest.py fmu_dir): one per native/models/*.c."""
    fmu = fmu_dir / flavour / f"{name}.fmu"
    assert fmu.is_file(), f"native/models/{name}.c exists but the build made no {flavour}/{name}.fmu"
    report = fuzz(fmu, SEED + sum(map(ord, fmu.stem)), tmp_path)
    # the plants are Model Exchange FMUs too: every other sequence drives an ME instance
    assert report["model_exchange"] == (fmu.stem in ("QuadrotorTestbed", "Quadrotor6DOF")), report
