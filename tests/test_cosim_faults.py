"""Repeated instantiate/run/free cycles of the real testbed loop in one
process: no growth of open file descriptors, routed loggers, sys.path or
extractions, and RSS growth bounded (the 1,000-cycle figure is in
benchmarks/bench_master.py)."""
from __future__ import annotations

import gc
import os
import sys
import warnings
from pathlib import Path

import numpy as np
import pythonfmu.builder  # noqa: F401  (pin the installed pythonfmu: see test_cosim_libcosim.py)

import cosim
from cosim import fmilog, fmuinfo

ROOT = Path(__file__).resolve().parents[1]
CYCLES = 60
#: pythonfmu 0.7 itself keeps about 7-20 kB per fmi2Instantiate/fmi2FreeInstance
#: (measured with a plain fmpy loop, no cosim): ~50 kB per cycle of 4 FMUs
RSS_BOUND_PER_CYCLE = 120 * 1024


def rss() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def test_many_cycles_leak_no_handles(fmu_dir):
    from helpers import system_with_fmus

    system = system_with_fmus(ROOT / "systems" / "testbed_physical_lqr.ssd", fmu_dir)
    warnings.simplefilter("ignore", cosim.UnconnectedInputWarning)
    first = None
    for _ in range(10):  # warm-up: imports, extraction, caches
        r = cosim.Simulation(system, stop_time=1.0).run()
        first = r if first is None else first
    gc.collect()
    rss0, fds0, path0 = rss(), open_fds(), len(sys.path)
    sinks0, extracted0 = len(fmilog._SINKS), len(fmuinfo._extract_cache)
    for _ in range(CYCLES):
        r = cosim.Simulation(system, stop_time=1.0).run()
    gc.collect()
    grown = rss() - rss0
    print(f"\n{CYCLES} cycles of the testbed loop: RSS +{grown / 2**20:.2f} MB "
          f"({grown / CYCLES / 1024:.1f} kB/cycle), fds {fds0} -> {open_fds()}")
    assert open_fds() == fds0
    assert len(sys.path) == path0
    assert len(fmilog._SINKS) == sinks0
    assert len(fmuinfo._extract_cache) == extracted0
    assert grown < RSS_BOUND_PER_CYCLE * CYCLES
    assert (r.data == first.data).all()  # every cycle the same trajectory


def test_fmu_error_names_fmu_call_time_and_frees_every_instance(fmu_dir, cosim_fixture_fmus, tmp_path):
    """A real FMU rejecting an absurd input (fmi2Error from fmi2SetReal): the
    message names the FMU, the call and the time; rows so far are written;
    every instance is freed (the failed one without fmi2Terminate)."""
    import pytest

    comps = [
        cosim.Component("src", cosim_fixture_fmus / "CosimFxSource.fmu", {"v0": 0.0, "v1": 1e9, "t_step": 0.3}),
        cosim.Component("plant", fmu_dir / "QuadrotorTestbed.fmu"),
    ]
    system = cosim.System("bad_input", comps, [cosim.Connection("src", "y", "plant", "Vf")],
                          stop_time=1.0, step_size=0.1)
    out = tmp_path / "partial.csv"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cosim.UnconnectedInputWarning)
        sim = cosim.Simulation(system)
    with pytest.raises(cosim.FmuCallError, match=r"fmi2SetReal failed for component 'plant' \(FMU .*QuadrotorTestbed\.fmu\) "
                                                 r"at t = 0\.2: returned fmi2Error") as info:
        try:
            sim.run()
        except cosim.FmuCallError as err:
            err.result.to_csv(out)
            raise
    assert "rejected Vf = 1000000000.0" in str(info.value)
    # Gauss-Seidel: src stepped 0.2 -> 0.3 first; plant's input set at t = 0.2 fails
    np.testing.assert_allclose(info.value.result.time, [0.0, 0.1, 0.2])
    assert len(out.read_text().splitlines()) == 4
    assert [i.state for i in sim._instances] == ["freed", "freed"]


def test_failure_in_initialization_mode_frees_without_fmi2terminate(fmu_dir, monkeypatch):
    """fmi2Terminate is allowed only once initialized (FMI 2.0, 4.2.4): when
    fmi2ExitInitializationMode fails for one instance (a malformed schedule),
    the instances still in Initialization Mode are freed without it."""
    import pytest
    from fmpy.fmi2 import FMU2Slave

    comps = [
        cosim.Component("setpoints", fmu_dir / "Setpoints.fmu", {"schedule": "0 22 20"}),
        cosim.Component("plant", fmu_dir / "QuadrotorTestbed.fmu"),
    ]
    system = cosim.System("bad_schedule", comps, [], stop_time=1.0, step_size=0.1)
    terminated = []
    original = FMU2Slave.terminate

    def spy(self):
        terminated.append(self.instanceName)
        return original(self)

    monkeypatch.setattr(FMU2Slave, "terminate", spy)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cosim.UnconnectedInputWarning)
        sim = cosim.Simulation(system)
        with pytest.raises(cosim.FmuCallError, match=r"fmi2ExitInitializationMode failed for component "
                                                     r"'setpoints' .* at t = 0"):
            sim.run()
        assert [i.state for i in sim._instances] == ["freed", "freed"]
        assert terminated == []  # setpoints: fmi2Error; plant: still in Initialization Mode
        system.component("setpoints").parameters["schedule"] = "0 22 20 0"
        cosim.Simulation(system).run()
    assert sorted(terminated) == ["plant", "setpoints"]  # once initialized, every instance is terminated
