"""The component layer (cosim.component): a pool of FMU instances and re-runnable
simulations.  A run on reused instances (fmi2Reset / fmi3Reset) must give the rows
of a fresh run, bit for bit, on every flavour and interface, also after a run
that failed or was ended by a component; the pool follows the FMI 2.0 rules
(an instance a run failed on is replaced, after fmi2Fatal its library copy is
never called again)."""
from __future__ import annotations

import ctypes
import re
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import Component, Connection, FmuCallError, Pool, Simulation, System, SystemValidationError

ROOT = Path(__file__).resolve().parent.parent
TESTBED = ROOT / "systems" / "testbed_physicallqr_simultaneous.ssd"
H = 0.1


def _testbed(fmu_dir: Path, flavour: str, stop: float = 5.0) -> System:
    folder = {"pythonfmu": fmu_dir, "native": fmu_dir / "native", "fmi3": fmu_dir / "fmi3"}[flavour]
    system = cosim.load_system(TESTBED, fmu_dir=folder)
    system.stop_time = stop
    return system


def same_rows(a: cosim.Result, b: cosim.Result) -> bool:
    """Bit for bit: every column equal, NaN positions included."""
    def equal(x, y) -> bool:
        if x.dtype == object:  # String columns
            return list(x) == list(y)
        return np.array_equal(x, y, equal_nan=True)

    return a.data.dtype == b.data.dtype and all(equal(a.data[n], b.data[n]) for n in a.data.dtype.names)


def kept(pool: Pool) -> dict:
    """The pool's idle instances: name -> (object id, instance handle)."""
    return {c.name: (id(c), c.handle) for c in pool.idle}


@pytest.mark.parametrize("flavour, interface", [("native", None), ("pythonfmu", None), ("fmi3", None),
                                                ("native", {"plant": "me"}), ("fmi3", {"plant": "me"})])
def test_a_rerun_reuses_every_instance_and_gives_the_rows_of_a_fresh_run(fmu_dir, flavour, interface):
    system = _testbed(fmu_dir, flavour)
    fresh = cosim.simulate(system, interface=interface)
    with Pool() as pool:
        sim = Simulation(system, pool=pool, interface=interface)
        first = sim.run()
        before = kept(pool)
        assert sorted(before) == ["controller", "disturbance", "plant", "setpoints"]
        second = sim.rerun()
        assert kept(pool) == before  # the same objects and instance handles: reset, not made anew
        assert pool.instantiations == 4 and pool.reuses == 4
        assert same_rows(first, fresh) and same_rows(second, fresh)
        # new parameter values: the rows of a fresh simulation with them
        other = sim.rerun(parameters={"plant": {"seed": 11}, "controller": {}})
        assert pool.instantiations == 4 and kept(pool) == before
    system.component("plant").parameters["seed"] = 11
    ref = cosim.simulate(system, interface=interface)
    assert same_rows(other, ref)
    assert not np.array_equal(other["plant.pitch"], fresh["plant.pitch"])  # the seed moved the noise


def test_simulations_share_a_pool(fmu_dir):
    """Two simulations of one system on one pool: the second takes the first's instances."""
    system = _testbed(fmu_dir, "native", stop=2.0)
    with Pool() as pool:
        a = cosim.simulate(system, pool=pool)
        before = kept(pool)
        b = cosim.simulate(system, pool=pool)
        assert kept(pool) == before and pool.instantiations == 4
        assert same_rows(a, b)


def test_start_values_of_an_unconnected_input_hold_for_one_run(cosim_fixture_fmus):
    """T y' = u - y from y0 = 0 with u held at its start value: y = u (1 - exp(-t/T)) at the points."""
    lag = System("lag", [Component("lag", cosim_fixture_fmus / "CosimFxLag.fmu", {"T": 0.5, "y0": 0.0})], [],
                 stop_time=1.0, step_size=H)
    t = np.arange(11) * H
    with pytest.warns(cosim.UnconnectedInputWarning), Pool() as pool:
        sim = Simulation(lag, pool=pool)
        zero = sim.run()
        two = sim.rerun(start_values={"lag": {"u": 2.0}})
        back = sim.rerun()
        assert pool.instantiations == 1 and pool.reuses == 2
    np.testing.assert_array_equal(zero["lag.y"], np.zeros(11))
    np.testing.assert_allclose(two["lag.y"], 2.0 * (1.0 - np.exp(-t / 0.5)), rtol=0, atol=1e-12)
    assert same_rows(back, zero)


def failing(fmus: Path, mode: int, fail_time: float = 0.5) -> System:
    comps = [Component("src", fmus / "CosimFxSource.fmu"),
             Component("bad", fmus / "CosimFxFail.fmu", {"fail_time": fail_time, "mode": mode})]
    return System("fail", comps, [Connection("src", "y", "bad", "u")], stop_time=1.0, step_size=H)


@pytest.mark.parametrize("mode, outcome", [(1, "discard"), (2, "nan"), (0, "fatal"), (4, "terminate")])
def test_after_a_failed_or_ended_run_the_next_run_equals_a_fresh_one(cosim_fixture_fmus, mode, outcome):
    """fmi2Discard (with an error message), a NaN output, fmi2Fatal and a request to end
    (fmi2Discard + fmi2Terminated): the next run on the pool gives the fresh rows.  The
    instance the run failed on is replaced (after fmi2Fatal with a new copy of the
    library); after a request to end it is reused, like the healthy ones."""
    fmus = cosim_fixture_fmus
    with Pool() as pool:
        sim = Simulation(failing(fmus, mode), pool=pool)
        if outcome == "terminate":
            r = sim.run()
            assert r.termination is not None and r.termination.component == "bad"
            np.testing.assert_allclose(r.time, np.arange(6) * H)  # rows up to t = 0.5, where it asked
        else:
            with pytest.raises(FmuCallError) as info:
                sim.run()
            assert info.value.component == "bad" and info.value.time == pytest.approx(0.5)
        old_src, old_bad = sim.component("src"), sim.component("bad")
        again = sim.rerun(parameters={"bad": {"fail_time": 5.0}})
        assert again.complete and again.termination is None
        src, bad = sim.component("src"), sim.component("bad")
        assert src is old_src and src.runs == 2  # the healthy instance was reset and reused
        if outcome == "terminate":
            assert bad is old_bad and pool.instantiations == 2
        else:
            assert bad is not old_bad and pool.instantiations == 3
            assert old_bad.state == ("abandoned" if outcome == "fatal" else "freed")
            # after fmi2Fatal the FMU is extracted again: a new copy of its library
            assert (bad.library != old_bad.library) == (outcome == "fatal")
    ref = cosim.simulate(failing(fmus, mode, fail_time=5.0))
    assert same_rows(again, ref)
    np.testing.assert_allclose(ref["bad.y"], np.arange(11) * H, atol=1e-12)


@pytest.mark.filterwarnings("ignore::cosim.UnconnectedInputWarning")
def test_fmi3_request_to_end_and_a_reset_the_fmu_refuses(cosim_fixture_fmus):
    """CFx3Types asks to end at end_time (terminateSimulation) and its fmi3Reset returns
    fmi3Error: the pool frees it and makes a new instance; the rows stay those of a fresh run."""
    path = cosim_fixture_fmus / "CFx3Types.fmu"
    system = System("one", [Component("a", path, {"end_time": 0.3})], [], stop_time=1.0, step_size=H)
    fresh = cosim.simulate(system)
    assert fresh.termination is not None and len(fresh) == 4
    with Pool() as pool:
        sim = Simulation(system, pool=pool)
        assert same_rows(sim.run(), fresh)
        assert same_rows(sim.rerun(), fresh)
        assert pool.instantiations == 2 and pool.reuses == 0  # the reset failed: a new instance
        assert any("fmi3Reset returned fmi3Error" in line for line in sim._instances[0].log)
        longer = sim.rerun(parameters={"a": {"end_time": 0.6}})
    assert len(longer) == 7 and longer.termination.time == pytest.approx(0.6)


def test_bad_rerun_values_are_refused_before_anything_runs(fmu_dir):
    system = _testbed(fmu_dir, "native", stop=1.0)
    with Pool() as pool:
        sim = Simulation(system, pool=pool)
        with pytest.raises(SystemValidationError) as info:
            sim.rerun(parameters={"nosuch": {"x": 1.0}, "plant": {"no_param": 1.0, "pitch": 3.0}},
                      start_values={"plant": {"seed": "text"}})
        text = str(info.value)
        assert "4 problems" in text
        assert "no component 'nosuch'" in text
        assert "has no variable 'no_param'" in text
        assert "'pitch' has causality 'output', not parameter" in text
        assert "value 'text' (str) does not fit type Integer" in text
        assert pool.instantiations == 0
        assert len(sim.rerun()) == 11  # the simulation is still usable
    with pytest.raises(RuntimeError, match="the pool is closed"):
        Simulation(system, pool=pool).run()
    with pytest.raises(ValueError, match="pool must be a cosim.Pool"):
        Simulation(system, pool=object())


def test_without_a_pool_every_instance_is_freed_and_a_rerun_loads_again(fmu_dir):
    system = _testbed(fmu_dir, "native", stop=1.0)
    sim = Simulation(system)
    first = sim.run()
    assert sim.pool.idle == []  # its own pool: freed at close, as before
    assert same_rows(sim.rerun(), first) and sim.pool.instantiations == 4


def test_the_executor_plan_names_the_library_functions_and_handles(fmu_dir):
    """The raw C side of the plan: every address is the library's own symbol, every
    handle the instance's; the plan's order is the scheme's."""
    from fmpy import platform, sharedLibraryExtension

    system = _testbed(fmu_dir, "native", stop=1.0)
    for algorithm in ("gauss-seidel", "jacobi"):
        with Simulation(system, algorithm=algorithm, step=H) as sim:
            sim.initialize()
            ops = sim.executor_plan()
            steps = [op.component for op in ops if op.call == "fmi2DoStep"]
            assert steps == sim.order
            if algorithm == "gauss-seidel":  # per component: its inputs, its step, its outputs
                for name in steps:
                    mine = [op.call for op in ops if op.component == name]
                    first = next(i for i, op in enumerate(ops) if op.component == name)
                    assert [op.call for op in ops[first:first + len(mine)]] == mine
                    assert mine == sorted(mine, key=lambda c: ("Set" not in c, "DoStep" not in c))
            else:  # every input, then every step, then every output
                calls = [op.call for op in ops]
                assert calls == sorted(calls, key=lambda c: ("Set" not in c, "DoStep" not in c))
            for op in ops:
                comp = sim.component(op.component)
                ident = comp.info.model_identifier
                lib = ctypes.CDLL(str(comp.library / "binaries" / platform / (ident + sharedLibraryExtension)))
                assert op.function == ctypes.cast(getattr(lib, op.call), ctypes.c_void_p).value
                assert op.handle == comp.handle and op.handle
            sim.step(3)
    with Simulation(system, call_timeout=10.0) as sim:
        sim.initialize()
        with pytest.raises(RuntimeError, match="generic path"):
            sim.executor_plan()


def test_fmpy_internals_are_read_in_one_module():
    """fmpy's private parts (``_functions``, ``dll``) are read in cosim/component.py only."""
    private = re.compile(r"\._functions\b|\w\.dll\.\w")
    users = []
    for folder in ("cosim", "experiments", "masterbench"):
        for path in (ROOT / folder).rglob("*.py"):
            if path.name != "component.py" and private.search(path.read_text()):
                users.append(str(path.relative_to(ROOT)))
    assert users == []
