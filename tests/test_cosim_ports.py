"""Instance I/O as one small per-type port, and the one hot loop (cosim.ports,
cosim.schemes): every connected variable of every type, Real included, is
carried by exactly one port; values round-trip through the ports; the hot
loop's plan encodes the scheme in its order; a chain equals the scheme
written out by hand with fmpy.

Fixture FMUs: tests/fmu_fixtures/cosim (pythonfmu, FMI 2.0) and
tests/fmu_fixtures/fmi3 (CFx3Types, a C FMI 3.0 FMU with every scalar type).
"""
from __future__ import annotations

import ctypes
import warnings
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

import cosim.ports as ports
import cosim.schemes as schemes
from cosim import Component, Connection, Simulation, System, simulate
from cosim.ports import _Instance

from helpers.fmi import FMI3_NUMERIC

HERE = Path(__file__).parent / "fmu_fixtures"
H = 0.1
INPUTS3 = {"u_Float32": 1.5, "u_Float64": -2.25, "u_Int8": -7, "u_UInt8": 200, "u_Int16": -300, "u_UInt16": 60000,
           "u_Int32": -70000, "u_UInt32": 4_000_000_000, "u_Int64": -2**40, "u_UInt64": 2**50,
           "u_Boolean": True, "u_String": "héllo, \"world\""}


@pytest.fixture(scope="module")
def fmus(cosim_fixture_fmus) -> Path:
    return cosim_fixture_fmus


def real_chain(fmus) -> tuple[list[Component], list[Connection]]:
    """src -> lag -> gain (Real); in file order = Gauss-Seidel order."""
    comps = [Component("src", fmus / "CosimFxSource.fmu", {"v0": 1.0, "v1": 3.0, "t_step": 0.3}),
             Component("lag", fmus / "CosimFxLag.fmu", {"T": 0.5, "y0": 0.25}),
             Component("gain", fmus / "CosimFxGain.fmu", {"k": -1.5})]
    return comps, [Connection("src", "y", "lag", "u"), Connection("lag", "y", "gain", "u")]


def fmi2_system(fmus, stop=1.0) -> System:
    """Every FMI 2.0 type: the Real chain, Integer + Boolean (counters), String (text)."""
    comps, conns = real_chain(fmus)
    comps += [Component("c1", fmus / "CosimFxCounter.fmu"), Component("c2", fmus / "CosimFxCounter.fmu"),
              Component("a", fmus / "CosimFxText.fmu", {"prefix": 'say "hi", n='}),
              Component("b", fmus / "CosimFxText.fmu")]
    conns += [Connection("c1", "count", "c2", "inc"), Connection("c1", "odd", "c2", "hold"),
              Connection("a", "text", "b", "text_in")]
    return System("types", comps, conns, stop_time=stop, step_size=H)


def all_types_system(fmus, stop=0.5) -> System:
    """The FMI 2.0 system plus an FMI 3.0 chain x -> z of every FMI 3.0 scalar type."""
    s = fmi2_system(fmus, stop)
    comps = s.components + [Component("x", fmus / "CFx3Types.fmu", dict(INPUTS3)),
                            Component("z", fmus / "CFx3Types.fmu")]
    conns = s.connections + [Connection("x", f"y_{t}", "z", f"u_{t}") for t in [*FMI3_NUMERIC, "Boolean", "String"]]
    return System("all", comps, conns, stop_time=stop, step_size=H)


def sim_of(system: System, **kw) -> Simulation:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unconnected inputs of the fixtures
        return Simulation(system, **kw)


# (a) every connected variable of every type is carried by exactly one port

def test_instance_has_no_per_type_fields():
    assert not [n for n in _Instance.__slots__ if "real" in n.lower()], _Instance.__slots__


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_every_connected_variable_is_carried_by_exactly_one_port(fmus, algorithm):
    system = all_types_system(fmus)
    with sim_of(system, algorithm=algorithm) as sim:
        sim.initialize()
        for inst in sim._instances:
            info = inst.info
            # inputs: exactly the connected ones, each in one port of its type
            wanted = {c.end_connector for c in system.connections if c.end_element == inst.name}
            carried = [(name, p) for p in inst.in_ports for vr in p.vr
                       for name in [n for n in wanted if info.variables[n].value_reference == vr]]
            assert sorted(n for n, _ in carried) == sorted(wanted), inst.name
            assert sum(p.n for p in inst.in_ports) == len(wanted), inst.name
            # outputs: every one, in one port, at its own slot of the buffer
            outs = [(p, i) for p in inst.out_ports for i in range(p.n)]
            assert len(outs) == len(info.outputs), inst.name
            for p, i in outs:
                name = sim.names[p.where.start + i].split(".", 1)[1]
                assert info.variables[name].value_reference == p.vr[i], (inst.name, name)
            for side in (inst.in_ports, inst.out_ports):
                types = [p.type for p in side]
                assert len(types) == len(set(types)), (inst.name, types)  # one port per type and direction
                real = [p for p in side if p.kind == ports.REAL]
                assert all(p is side[0] for p in real), (inst.name, types)  # the Real port first
                assert all(p.type == ("Float64" if inst.fmi == "fmi3" else "Real") for p in real)
            for p in inst.out_ports:
                if p.kind == ports.REAL:  # zero-copy: the FMU writes straight into the shared buffer
                    assert ctypes.addressof(p.vals) == sim._buf.ctypes.data + 8 * p.where.start
        kinds = {(i.name, p.type) for i in sim._instances for p in i.in_ports}
        assert {("lag", "Real"), ("gain", "Real"), ("c2", "Integer"), ("c2", "Boolean"), ("b", "String"),
                *(("z", t) for t in [*FMI3_NUMERIC, "Boolean", "String"])} == kinds


# (b) values round-trip through the ports: what the master read from a
# source FMU is what the destination FMU holds, every type

def _fmpy_get(inst: _Instance, name: str):
    var = inst.info.variables[name]
    call = {"Enumeration": "Integer" if inst.fmi == "fmi2" else "Int64"}.get(var.type, var.type)
    value = getattr(inst.fmu, "get" + call)([var.value_reference])[0]
    return value.decode("utf-8") if isinstance(value, bytes) else value


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_values_round_trip_through_the_ports(fmus, algorithm):
    system = all_types_system(fmus)
    n_checked = 0
    with sim_of(system, algorithm=algorithm) as sim:
        sim.initialize()
        by = sim._by_name
        for _ in range(4):
            before = {c: sim.get(f"{c.start_element}.{c.start_connector}") for c in system.connections}
            sim.step()
            for c in system.connections:
                src, dst = by[c.start_element], by[c.end_element]
                # the output as the master holds it is the FMU's own value
                assert sim.get(f"{src.name}.{c.start_connector}") == _fmpy_get(src, c.start_connector), c
                # the input: Gauss-Seidel (sources first) gave the source's value after its step,
                # Jacobi the value before the step
                sent = sim.get(f"{src.name}.{c.start_connector}") if algorithm == "gauss-seidel" else before[c]
                got = _fmpy_get(dst, c.end_connector)
                if isinstance(got, bool):
                    sent = sent != 0
                assert got == sent, (c, got, sent)
                n_checked += 1
    assert n_checked == 4 * len(system.connections)


# (c) the plan of the hot loop: its order is the scheme

def describe(plan: list[tuple]) -> list[tuple]:
    name = {schemes.DO: "do", schemes.PUT_REAL: "put", schemes.PUT: "put",
            schemes.GET_REAL: "get", schemes.GET: "get"}
    return [("loop", *op[9]) if op[0] == schemes.LOOP else
            (name[op[0]], op[1].name) + (() if op[0] == schemes.DO else (op[9].type,)) for op in plan]


def test_plan_order_is_the_scheme_for_a_three_component_chain(fmus):
    comps, conns = real_chain(fmus)
    system = System("chain", comps, conns, stop_time=1.0, step_size=H)
    plans = {}
    for algorithm in ("jacobi", "gauss-seidel"):
        with sim_of(system, algorithm=algorithm) as sim:
            assert sim.order == ["src", "lag", "gain"]
            sim.step()
            plans[algorithm] = describe(sim._plan_cache)
            assert [op[0] for op in sim._plan_cache if op[0] != schemes.DO] == [
                schemes.PUT_REAL if k == "put" else schemes.GET_REAL for k, *_ in plans[algorithm] if k != "do"]
    assert plans["jacobi"] == [
        ("put", "lag", "Real"), ("put", "gain", "Real"),
        ("do", "src"), ("do", "lag"), ("do", "gain"),
        ("get", "src", "Real"), ("get", "lag", "Real"), ("get", "gain", "Real")]
    assert plans["gauss-seidel"] == [
        ("do", "src"), ("get", "src", "Real"),
        ("put", "lag", "Real"), ("do", "lag"), ("get", "lag", "Real"),
        ("put", "gain", "Real"), ("do", "gain"), ("get", "gain", "Real")]


def test_generic_path_runs_the_same_plan(fmus):
    """A call timeout takes the generic path (watchdog marks per call): same plan,
    same numbers as the hot loop, for both schemes."""
    system = fmi2_system(fmus)
    for algorithm in ("jacobi", "gauss-seidel"):
        with sim_of(system, algorithm=algorithm) as hot, \
                sim_of(system, algorithm=algorithm, call_timeout=30.0) as generic:
            assert hot._plain and not generic._plain
            hot.step(7)
            generic.step(7)
            assert describe(hot._plan_cache) == describe(generic._plan_cache)
            np.testing.assert_array_equal(hot._rows[:hot._n_rows], generic._rows[:generic._n_rows])


def test_plan_iterates_an_algebraic_loop_where_the_scheme_has_stepped_it(fmus):
    comps = [Component("src", fmus / "CosimFxSource.fmu", {"v0": 1.0, "v1": 3.0, "t_step": 0.3}),
             Component("sum", fmus / "CosimFxSum.fmu", {"a": 1.0, "b": 1.0}),
             Component("gain", fmus / "CosimFxGain.fmu", {"k": -0.5})]
    conns = [Connection("src", "y", "sum", "u1"), Connection("gain", "y", "sum", "u2"),
             Connection("sum", "y", "gain", "u")]
    system = System("alg", comps, conns, stop_time=1.0, step_size=H)
    for algorithm in ("jacobi", "gauss-seidel"):
        with sim_of(system, algorithm=algorithm, algebraic_loops="iterate") as sim:
            sim.step()
            plan = describe(sim._plan_cache)
            loops = [i for i, op in enumerate(plan) if op[0] == "loop"]
            assert len(loops) == 1 and set(plan[loops[0]][1:]) == {"sum", "gain"}, plan
            last = max(i for i, op in enumerate(plan) if op[0] != "loop" and op[1] in ("sum", "gain"))
            assert loops[0] == last + 1  # right after the loop's last member shows its outputs
            if algorithm == "jacobi":
                assert loops[0] == len(plan) - 1


def test_plan_runs_the_real_port_first_then_the_others(fmus):
    system = fmi2_system(fmus)
    with sim_of(system, algorithm="gauss-seidel") as sim:
        sim.step()
        plan = sim._plan_cache
        c2 = [(op[0], d) for op, d in zip(plan, describe(plan)) if d[1] == "c2"]
        assert c2 == [(schemes.PUT, ("put", "c2", "Integer")), (schemes.PUT, ("put", "c2", "Boolean")),
                      (schemes.DO, ("do", "c2")),
                      (schemes.GET, ("get", "c2", "Integer")), (schemes.GET, ("get", "c2", "Boolean"))]
        # every instance: its puts, its doStep, its gets, once each
        for inst in sim._instances:
            mine = [d[0] for d in describe(plan) if d[1] == inst.name]
            assert mine == ["put"] * len(inst.in_ports) + ["do"] + ["get"] * len(inst.out_ports), inst.name


# (d) a chain of every FMI 2.0 type equals the scheme written out by hand with fmpy

def hand_loop(system: System, algorithm: str, order: list[str]) -> dict[str, list]:
    """The scheme written out with fmpy's FMU2Slave: initialization with the
    connections set in chain order in and after initialization mode, then
    per step Gauss-Seidel (per component in ``order``: set its inputs from
    the sources' current outputs, doStep) or Jacobi (read every output, set
    every input, step every FMU); every output recorded after each step."""
    f, var = {}, {}
    for c in system.components:
        path = str(system.resolve(c))
        md = read_model_description(path, validate=False)  # pythonfmu: Integer declared continuous
        f[c.name] = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                              modelIdentifier=md.coSimulation.modelIdentifier, instanceName=c.name)
        var[c.name] = {v.name: v for v in md.modelVariables}

    def get(comp, name):
        v = var[comp][name]
        value = getattr(f[comp], "get" + v.type)([v.valueReference])[0]
        return value.decode("utf-8") if isinstance(value, bytes) else value

    def put(comp, name, value):
        v = var[comp][name]
        getattr(f[comp], "set" + v.type)([v.valueReference], [value])

    def connect(conns, values=None):
        for cn in conns:
            value = values[cn] if values is not None else get(cn.start_element, cn.start_connector)
            put(cn.end_element, cn.end_connector, value)

    outputs = [(c.name, n) for c in system.components for n, v in var[c.name].items() if v.causality == "output"]
    rows = {f"{c}.{n}": [] for c, n in outputs}

    def record():
        for c, n in outputs:
            rows[f"{c}.{n}"].append(get(c, n))

    for c in system.components:
        s = f[c.name]
        s.instantiate()
        for name, value in c.parameters.items():
            put(c.name, name, value)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
    connect(system.connections)
    for s in f.values():
        s.exitInitializationMode()
    connect(system.connections)
    record()
    for k in range(int(round(system.stop_time / H))):
        t = k * H
        if algorithm == "gauss-seidel":
            for name in order:
                connect([cn for cn in system.connections if cn.end_element == name])
                f[name].doStep(t, H)
        else:
            values = {cn: get(cn.start_element, cn.start_connector) for cn in system.connections}
            connect(system.connections, values)
            for name in order:
                f[name].doStep(t, H)
        record()
    for s in f.values():
        s.terminate()
        s.freeInstance()
    return rows


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_chain_of_every_fmi2_type_equals_the_hand_written_fmpy_loop(fmus, algorithm):
    system = fmi2_system(fmus)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = simulate(system, algorithm=algorithm)
    hand = hand_loop(system, algorithm, ["src", "lag", "gain", "c1", "c2", "a", "b"])
    assert set(hand) == set(r.data.dtype.names) - {"time"}
    for name, values in hand.items():
        if r.data[name].dtype == object:
            assert list(r[name]) == values, name
        else:
            np.testing.assert_array_equal(r[name], np.array(values, dtype=float), err_msg=name)
    # not a trivial comparison: every type moved
    assert len(set(hand["gain.y"])) > 3 and len(set(hand["c2.count"])) > 3 and len(set(hand["b.echo"])) > 3
