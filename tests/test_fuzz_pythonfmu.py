"""Seeded fuzzing of every pythonfmu FMU of the project, each in its own
process (tests/fmu_fixtures/fuzz_pythonfmu.py), and the serialized-state
header of the status shim (fmu_support/status_shim.c).

Invariants: no fmi2Fatal, every fmi2Error with a message, no non-finite
output after an fmi2OK step, no crash (the process exits 0).
"""
from __future__ import annotations

import ctypes
import json
import subprocess
import sys
import time
import zipfile
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

DRIVER = Path(__file__).parent / "fmu_fixtures" / "fuzz_pythonfmu.py"
SEQUENCES = 40  # per FMU; about 2-3 s per FMU on the reference machine


def pythonfmu_fmus(fmu_dir: Path) -> list[Path]:
    out = []
    for fmu in sorted(fmu_dir.glob("*.fmu")):
        with zipfile.ZipFile(fmu) as z:
            if any(n.endswith("_pythonfmu.so") or "pythonfmu" in n for n in z.namelist() if n.startswith("binaries/")):
                out.append(fmu)
    return out


def fuzz(fmu: Path) -> dict:
    seed = zlib.crc32(fmu.name.encode())  # fixed per FMU
    p = subprocess.run([sys.executable, str(DRIVER), str(fmu), str(seed), str(SEQUENCES)],
                       capture_output=True, text=True, timeout=300)
    report = {"fmu": fmu.name, "seed": seed, "returncode": p.returncode, "stderr": p.stderr[-2000:]}
    if p.stdout.strip():
        report.update(json.loads(p.stdout.strip().splitlines()[-1]))
    return report


def test_fuzz_every_pythonfmu_fmu(fmu_dir, capsys):
    fmus = pythonfmu_fmus(fmu_dir)
    assert len(fmus) >= 11, [f.name for f in fmus]
    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=2) as pool:
        reports = list(pool.map(fuzz, fmus))
    wall = time.perf_counter() - t0
    bad = [r for r in reports if r["returncode"] != 0 or r.get("problems") or "calls" not in r]
    sequences = sum(r.get("sequences", 0) for r in reports)
    calls = sum(r.get("calls", 0) for r in reports)
    errors = sum(r.get("statuses", {}).get("error", 0) for r in reports)
    with capsys.disabled():
        print(f"\nfuzz: {len(fmus)} pythonfmu FMUs, {sequences} sequences, {calls} FMI calls "
              f"({errors} fmi2Error, all with a message), 0 fmi2Fatal allowed, {wall:.1f} s")
    assert not bad, json.dumps(bad, indent=1)


# ----------------------------------------------------------------------------- serialized states


def _instance(fmu: Path, messages: list):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from helpers.fmi import fmi_callbacks, LOG_SINKS

    md = read_model_description(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=f"deser_{fmu.stem}")
    slave.instantiate(callbacks=fmi_callbacks(f"deser_{fmu.stem}"), loggingOn=True)
    messages.append(LOG_SINKS[f"deser_{fmu.stem}"])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    return slave


def _deserialize(slave, data: bytes) -> int:
    from fmpy.fmi2 import fmi2Byte, fmi2FMUstate

    buf = ctypes.create_string_buffer(data, max(len(data), 1))
    state = fmi2FMUstate()
    st = slave._functions["fmi2DeSerializeFMUstate"](slave.component, ctypes.cast(buf, ctypes.POINTER(fmi2Byte)),
                                                     len(data), ctypes.byref(state))
    if st == 0:
        slave.setFMUstate(state)
        slave.freeFMUstate(state)
    return st


def test_garbage_states_are_refused_with_fmi2error_and_a_message(fmu_dir):
    logs: list = []
    a = _instance(fmu_dir / "Setpoints.fmu", logs)
    b = _instance(fmu_dir / "Disturbance.fmu", logs)
    good = a.serializeFMUstate(a.getFMUstate())
    assert good[:8] == b"QFMUST01"
    assert _deserialize(a, good) == 0  # the round trip still works
    cases = {
        b"\xff\xfe not UTF-8, not JSON": "too short|no QFMUST01 header",
        b"": "too short",
        good[:-1]: "length differs",
        good[:40] + bytes([good[40] ^ 1]) + good[41:]: "checksum differs",
        b.serializeFMUstate(b.getFMUstate()): "another FMU",
    }
    for data, why in cases.items():
        # each refusal is fmi2Error; FMI 2.0 then allows only fmi2FreeInstance, so use a fresh instance
        inst = _instance(fmu_dir / "Setpoints.fmu", logs)
        assert _deserialize(inst, data) == 3, why
        import re

        assert any(re.search(f"fmi2DeSerializeFMUstate: refused {len(data)} bytes: .*({why})", m)
                   for s, m in logs[-1] if s == 3), logs[-1]
        inst.fmi2FreeInstance(inst.component)
    for s in (a, b):
        s.terminate()
        s.fmi2FreeInstance(s.component)


def test_invalid_utf8_string_is_refused_with_fmi2error(fmu_dir):
    from fmpy.fmi2 import fmi2String, fmi2ValueReference
    from fmpy import read_model_description

    logs: list = []
    md = read_model_description(str(fmu_dir / "Setpoints.fmu"))
    var = next(v for v in md.modelVariables if v.type == "String" and v.causality == "parameter")
    inst = _instance(fmu_dir / "Setpoints.fmu", logs)
    st = inst._functions["fmi2SetString"](inst.component, (fmi2ValueReference * 1)(var.valueReference), 1,
                                          (fmi2String * 1)(b"\xff\xfe"))
    assert st == 3  # pythonfmu alone: fmi2Fatal (it decodes in C++)
    assert any("fmi2SetString: value 0 (value reference" in m and "not valid UTF-8" in m for _, m in logs[-1])
    inst.fmi2FreeInstance(inst.component)


# ----------------------------------------------------------------------------- exit of a C host


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="linux64 shim")
def test_c_host_exit_is_clean_with_the_status_shim(capsys):
    """pythonfmu 0.7 corrupts the heap at the exit of a C host (libpython preloaded)
    when the FMU imported numpy; the status shim works around it (see
    tests/fmu_fixtures/heap_exit/run_exit_stress.py for the cause)."""
    script = Path(__file__).parent / "fmu_fixtures" / "heap_exit" / "run_exit_stress.py"
    p = subprocess.run([sys.executable, str(script), "3"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    with capsys.disabled():
        print("\n" + p.stdout.strip())
    lines = {line.split(":")[0].strip(): line for line in p.stdout.splitlines()}
    assert "0/3 runs aborted" in lines["with the status shim   exit"], p.stdout
    assert "0/3 runs aborted" in lines["with the status shim   dlclose"], p.stdout
