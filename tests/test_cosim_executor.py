"""The compiled hot loop (:mod:`cosim.executor`) against the Python plan, its reference.

Equality is exact: the rows of ``executor="c"`` and ``executor="python"`` compared as
raw float64 bits (NaN and -0.0 included), the termination, the completeness and the
error text of a failed run the same, on every shipped system (``systems/*.ssd``) in
every FMU flavour (native FMI 2.0, native FMI 3.0, pythonfmu) under Gauss-Seidel and
Jacobi, on every master-benchmark case that runs the plain loop, and on FMUs that fail,
discard, ask to end or return NaN at a known step.  Where C cannot run the plan it
says why (``executor="c"``) and ``"auto"`` stays on Python.

Horizons are short (the 60 s testbed flight, 600 steps, once per flavour; 0.3-2 s
elsewhere); the instances come from one pool per test (reset between runs).
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import Component, Connection, FmuCallError, Simulation, System
from cosim import executor as ex

ROOT = Path(__file__).resolve().parent.parent
SYSTEMS = sorted((ROOT / "systems").glob("*.ssd"))
FLIGHT = "testbed_physical_lqr.ssd"  # the testbed flight of the benchmarks: 4 FMUs, 60 s = 600 macro steps

pytestmark = pytest.mark.skipif(not ex.available(), reason=f"no compiled executor: {ex.why_unavailable()}")


def _bits(result) -> np.ndarray:
    data = np.ascontiguousarray(result.data)
    return data.view(np.float64).reshape(len(data), -1).view(np.uint64)


def _run(system: System, executor: str, **options):
    """(result, error text or None, simulation) of one run."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = Simulation(system, executor=executor, **options)
    try:
        return sim.run(), None, sim
    except FmuCallError as err:
        return err.result, str(err), sim


def same_rows(system: System, **options):
    """Run ``system`` with both executors; assert the same rows, termination and error; the C run's
    (result, error text)."""
    a, err_a, _ = _run(system, "python", **options)
    b, err_b, sim = _run(system, "c", **options)
    assert sim._compiled_cache is not None and sim._compiled_cache[1] is not None, "C did not run the plan"
    assert err_a == err_b
    assert a.names == b.names
    assert np.array_equal(_bits(a), _bits(b)), f"{system.name}: rows differ"
    assert (a.complete, a.termination) == (b.complete, b.termination)
    return b, err_b


def _flavour(fmu_dir: Path, flavour: str) -> Path:
    return {"native": fmu_dir / "native", "fmi3": fmu_dir / "fmi3", "pythonfmu": fmu_dir}[flavour]


@pytest.mark.parametrize("flavour, stop", [("native", 2.0), ("fmi3", 2.0), ("pythonfmu", 0.1)])
def test_every_shipped_system_gives_the_same_rows(fmu_dir, flavour, stop):
    folder = _flavour(fmu_dir, flavour)
    with cosim.Pool() as pool:
        for ssd in SYSTEMS:
            system = cosim.load_system(ssd, fmu_dir=folder)
            h = system.step_size
            # Jacobi at the system's own step (a libcosim base step and step hints make it multi-rate:
            # the generic path)
            for algorithm in ("gauss-seidel", "jacobi"):
                result, err = same_rows(system, stop_time=stop, step=h, algorithm=algorithm, pool=pool)
                # the MATLAB sign-convention cases (qxu_neg) of the 6-DOF study crash on purpose
                crashed = err is not None and "_qxu_neg" in ssd.name and "quadrotor crash" in err
                assert crashed or (err is None and len(result) == round(stop / h) + 1), (ssd.name, algorithm)


@pytest.mark.parametrize("flavour", ["native", "fmi3", "pythonfmu"])
def test_the_60_s_flight_gives_the_same_rows(fmu_dir, flavour):
    system = cosim.load_system(ROOT / "systems" / FLIGHT, fmu_dir=_flavour(fmu_dir, flavour))
    result, err = same_rows(system, stop_time=60.0)
    assert err is None and len(result) == 601 and result.time[-1] == 60.0


def test_rows_array_growth_and_manual_steps_give_the_same_rows(fmu_dir):
    """No stop time: the rows array starts at 16 rows and grows while C runs; steps of 1, 7, 50."""
    system = cosim.load_system(ROOT / "systems" / FLIGHT, fmu_dir=fmu_dir / "native")
    out = {}
    for executor in ("python", "c"):
        with Simulation(system, executor=executor) as sim:
            sim._rows = sim._rows[:16]
            sim.initialize()
            for n in (1, 7, 50, 50, 1):
                sim.step(n)
            assert sim.steps_taken == 109 and sim.time == 0.0 + 109 * sim.step_size
            out[executor] = _bits(sim.result)
    assert np.array_equal(out["python"], out["c"])


def _case_runs(masterbench_fmus: Path):
    from masterbench.cases import all_cases

    for case in all_cases():
        if case.name == "timeout":  # blocks 4 s in doStep: only the watchdog (generic path) makes sense
            continue
        for h in case.steps:
            for algorithm in ("gauss-seidel", "jacobi"):
                yield case, h, algorithm


def test_every_plain_master_benchmark_case_gives_the_same_rows(masterbench_fmus):
    ran, refused = set(), {}
    for case, h, algorithm in _case_runs(masterbench_fmus):
        system = cosim.load_system(masterbench_fmus / f"{case.name}.ssp")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                probe = Simulation(system, step=h, algorithm=algorithm)
            except (cosim.SystemValidationError, cosim.AlgebraicLoopError, ValueError):
                continue  # the master refuses the case (as the benchmark's adapter reports it)
        why = probe._executor_refusal()
        probe.close()
        if why is not None:
            refused[case.name] = why
            with pytest.raises(ValueError, match="executor='c' cannot run this simulation"):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    Simulation(system, step=h, algorithm=algorithm, executor="c")
            continue
        result, err = same_rows(system, step=h, algorithm=algorithm)
        ran.add(case.name)
        if case.name == "terminate":
            assert result.termination is not None and result.time[-1] == pytest.approx(1.0)
        if case.name == "discard":
            assert err is not None and "fmi2Discard" in err
    assert {"two-mass", "two-mass-stiff", "algebraic-loop", "terminate", "discard", "feedthrough-chain",
            "quadrotor-physical-lqr"} <= ran
    assert "Model Exchange" in refused["state-event"] and "Integer" in refused["types"]
    assert "multi-rate" in ran and "multi-rate" not in refused  # step multiples run in C too


@pytest.mark.parametrize("flavour", ["native", "fmi3"])
def test_every_shipped_system_multi_rate_under_jacobi_gives_the_same_rows(fmu_dir, flavour):
    """Jacobi at the libcosim base step with the systems' step hints: multi-rate plans
    (a component with step multiple m puts and steps when k % m == 0, gets when
    (k + 1) % m == 0) run in C, the same rows as the Python plan."""
    folder = _flavour(fmu_dir, flavour)
    multi = 0
    with cosim.Pool() as pool:
        for ssd in SYSTEMS:
            system = cosim.load_system(ssd, fmu_dir=folder)
            plan = system.libcosim_plan()
            if all(c.step_multiple == 1 for c in plan.components):
                continue
            multi += 1
            result, err = same_rows(system, stop_time=2.0, algorithm="jacobi", pool=pool)
            crashed = err is not None and "_qxu_neg" in ssd.name and "quadrotor crash" in err
            assert crashed or err is None, (ssd.name, err)
    assert multi >= 1


@pytest.mark.parametrize("multiples", [(2, 1), (1, 3), (3, 2)])
def test_multi_rate_manual_steps_and_a_failure_give_the_same_rows(cosim_fixture_fmus, multiples):
    """Steps of 1, 2, 5 that stop between the communication points of a slow component
    (C resumes at any k); a NaN at a known step of a component with a step multiple."""
    from dataclasses import replace as _replace

    for mode in (None, 2):
        system = _failing(cosim_fixture_fmus, 0 if mode is None else mode, fail_time=0.5 if mode else 99.0)
        comps = [_replace(c, step_multiple=m) for c, m in zip(system.components, multiples)]
        system = _replace(system, components=comps, stop_time=1.8)  # a multiple of 0.2, 0.3 and 0.6
        if mode is not None:
            same_rows(system)
            continue
        out = {}
        for executor in ("python", "c"):
            with Simulation(system, executor=executor) as sim:
                for n in (1, 2, 5, 1, 1, 3):
                    sim.step(n)
                assert sim.steps_taken == 13
                out[executor] = _bits(sim.result)
        assert np.array_equal(out["python"], out["c"])


def _failing(fmus: Path, mode: int, fail_time: float = 0.5) -> System:
    comps = [Component("src", fmus / "CosimFxSource.fmu"),
             Component("bad", fmus / "CosimFxFail.fmu", {"fail_time": fail_time, "mode": mode})]
    return System("fail", comps, [Connection("src", "y", "bad", "u")], stop_time=1.0, step_size=0.1)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("mode, expected", [(0, "fmi2Fatal"), (1, "fmi2Discard"), (2, "output y NaN at t = 0.6"),
                                            (4, None)])
def test_a_failure_at_a_known_step_gives_the_same_error_and_rows(cosim_fixture_fmus, algorithm, mode, expected):
    """Fatal (an exception), a discard with an error message, NaN, a request to end (mode 4)."""
    result, err = same_rows(_failing(cosim_fixture_fmus, mode), algorithm=algorithm)
    np.testing.assert_array_equal(result.time, np.arange(6) * 0.1)  # every step before t = 0.5
    if expected is None:
        assert err is None and result.termination.component == "bad" and result.termination.time == 0.5
    else:
        assert f"fmi2DoStep failed for component 'bad'" in err and expected in err


def test_fmi3_terminate_simulation_ends_after_the_step(masterbench_fmus, tmp_path):
    """An FMI 3.0 MbRamp sets terminateSimulation with fmi3OK at t = 1: C hands back, the rest of
    the step runs, the row is kept and the run ends there, as on the Python plan."""
    from fmu_support.native_build import build_native_fmu
    from masterbench.cases.algebraic_loop import GAIN
    from masterbench.cases.terminate import RAMP

    for m in (RAMP, GAIN):
        build_native_fmu(m.identifier, list(m.variables), [m.c_source], tmp_path, fmi_version=3,
                         include_dirs=(m.folder,), step_size=m.step_size)
    system = cosim.load_system(masterbench_fmus / "terminate.ssp", fmu_dir=tmp_path)
    for algorithm in ("gauss-seidel", "jacobi"):
        result, err = same_rows(system, step=0.1, algorithm=algorithm)
        assert err is None and result.termination.component == "ramp"
        assert "terminateSimulation" in result.termination.reason and result.time[-1] == pytest.approx(1.1)


def test_choice_of_executor(fmu_dir, monkeypatch):
    system = cosim.load_system(ROOT / "systems" / FLIGHT, fmu_dir=fmu_dir / "native")
    with pytest.raises(ValueError, match="executor must be one of"):
        Simulation(system, executor="fortran")
    monkeypatch.setenv("COSIM_EXECUTOR", "python")
    assert Simulation(system).executor == "python"
    monkeypatch.setenv("COSIM_EXECUTOR", "jit")
    with pytest.raises(ValueError, match=r"\$COSIM_EXECUTOR must be one of"):
        Simulation(system)
    monkeypatch.delenv("COSIM_EXECUTOR")
    assert Simulation(system).executor == "auto"
    with pytest.raises(ValueError, match="needs the generic path"):
        Simulation(system, executor="c", call_timeout=10.0)  # the watchdog: the generic path
    sim = Simulation(system, call_timeout=10.0, stop_time=1.0)  # auto: the Python plan, no error
    sim.run()
    assert sim._compiled_cache is None  # the generic path never packs a plan for C


def test_no_compiler_falls_back_with_the_reason(fmu_dir, monkeypatch, tmp_path):
    """Without a compiler (and nothing cached) "auto" runs Python, "c" names why."""
    monkeypatch.setattr(ex, "_loaded", {})
    monkeypatch.setattr(ex, "_compiler", lambda: None)
    assert not ex.available() and "no C compiler" in ex.why_unavailable()
    system = cosim.load_system(ROOT / "systems" / FLIGHT, fmu_dir=fmu_dir / "native")
    with pytest.raises(ex.ExecutorUnavailable, match="not available here: no C compiler"):
        Simulation(system, executor="c")
    sim = Simulation(system, stop_time=0.5)
    assert len(sim.run()) == 6 and sim._compiled_cache[1] is None


def test_build_is_cached_and_atomic(monkeypatch, tmp_path):
    """A fresh cache folder gets one library, named by the hash; no temporary file is left."""
    monkeypatch.setenv("COSIM_EXECUTOR_CACHE", str(tmp_path / "cache"))
    first = ex._build()
    assert first.parent == tmp_path / "cache" and first.name.startswith("cosim_executor_")
    assert ex._build() == first and os.listdir(tmp_path / "cache") == [first.name]


def test_unwritable_user_cache_falls_back_to_the_temporary_folder(monkeypatch, tmp_path):
    """A home without a writable cache (read-only install, read-only home) builds into the
    temporary folder of the process; the package folder is never written."""
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("")
    monkeypatch.delenv("COSIM_EXECUTOR_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))  # mkdir under a file fails, even as root
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    before = sorted(os.listdir(ex.SOURCE.parent))
    lib = ex._build()
    assert lib.parent == tmp_path / "tmp" / f"quadrotor-fmi-{os.getuid()}" / "executor"
    assert sorted(os.listdir(ex.SOURCE.parent)) == before


def test_processes_building_at_once_share_one_library(tmp_path):
    """Three processes build into one fresh cache at the same time: each loads a whole library."""
    code = ("import cosim.executor as ex, ctypes; p = ex._build(); ctypes.CDLL(str(p)).cosim_execute; "
            "print(p.name)")
    env = {**os.environ, "COSIM_EXECUTOR_CACHE": str(tmp_path / "cache")}
    procs = [subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
             for _ in range(3)]
    names = {p.communicate(timeout=120)[0].strip() for p in procs}
    assert all(p.returncode == 0 for p in procs) and len(names) == 1
    assert os.listdir(tmp_path / "cache") == [names.pop()]  # no temporary file left
