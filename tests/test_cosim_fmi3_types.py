"""FMI 3.0 FMUs with every kind of variable: arrays and Binary connect, clocks
are left alone unless connected.

The test FMU (``fmi3_types_fmus``, tests/fmu_fixtures/fmi3_types: C against
fmpy's FMI 3.0 headers) has Float64 arrays 1-D, 2-D and sized by a structural
parameter, a Float32, an Int32 and a Boolean array, a Binary input and output,
two clocks and a clocked variable; what it computes is in its C file (repeated
in :func:`fmu_outputs` below).  Its get/set functions fail unless nValues
counts every element of the arrays asked for, so a wrong count never passes.

Tolerances: the FMU's time is ``t_k + h`` computed in C, the master's
``t0 + (k + 1) h``: Float64 values that contain the time are compared to
1e-12; every other value (Int32, Boolean, Binary, Float32 without time) exactly.
"""
from __future__ import annotations

import csv
import warnings

import numpy as np
import pytest

from cosim import Component, Connection, Simulation, System, SystemValidationError, UnconnectedInputWarning, read_csv, simulate
from cosim.fmuinfo import element_names, fmu_info

H = 0.1
N = 4  # rows: t = 0 .. 0.3
#: every array/Binary/scalar output of the FMU -> the input of the same kind
PAIRS = [("x_out", "x_in"), ("y_vec", "u_vec"), ("y_mat", "u_mat"), ("y_sp", "u_sp"), ("y_f32", "u_f32"),
         ("y_i32", "u_i32"), ("y_bool", "u_bool"), ("y_bin", "u_bin")]
START = {"x_in": 0.0, "u_vec": [1.0, 2.0, 3.0], "u_mat": [0.0] * 6, "u_sp": [0.0] * 4, "u_f32": [0.5, 1.5],
         "u_i32": [0] * 4, "u_bool": [False, True], "u_bin": b"\x01\x02\xff"}


def fmu_outputs(u: dict, t: float, k: int) -> dict:
    """What fmi3_types.c computes from the inputs ``u`` at time ``t`` after ``k`` steps."""
    return {
        "x_out": 3 * u["x_in"] + t,
        "y_vec": [2 * v + i + 1 + t for i, v in enumerate(u["u_vec"])],
        "y_mat": [u["u_mat"][3 * r + c] + 10 * (r + 1) + c + 1 + t for r in range(2) for c in range(3)],
        "y_sp": [v + 0.5 for v in u["u_sp"]],
        "y_f32": [float(np.float32(v) + np.float32(0.25)) for v in u["u_f32"]],
        "y_i32": [v + i + 1 + k for i, v in enumerate(u["u_i32"])],
        "y_bool": [not v for v in u["u_bool"]],
        "y_bin": bytes(b ^ 0x5A for b in u["u_bin"]) + bytes([k & 0xFF]),
    }


def row_values(r, var, comp: str, k: int):
    """The recorded value(s) of output ``var`` of ``comp`` at row k, as :func:`fmu_outputs` gives them."""
    values = [r[f"{comp}.{n}"][k] for n in var.element_names]
    if var.type == "Binary":
        return values[0]
    if var.type == "Boolean":
        return [bool(v) for v in values]
    if var.type == "Int32":
        return [int(v) for v in values]
    return values if var.shape else values[0]


@pytest.fixture(scope="module")
def fmu(fmi3_types_fmus):
    return fmi3_types_fmus["all"]


def chain(fmu, **kw) -> System:
    comps = [Component("a", fmu), Component("b", fmu)]
    return System("chain", comps, [Connection("a", o, "b", i) for o, i in PAIRS], stop_time=(N - 1) * H,
                  step_size=H, **kw)


def assert_outputs(r, fmu, comp: str, k: int, expected: dict) -> None:
    """Row k of component ``comp`` (an instance of ``fmu``) holds ``expected`` (see the tolerances above)."""
    variables = fmu_info(fmu).variables
    for name, want in expected.items():
        got = row_values(r, variables[name], comp, k)
        if name in ("x_out", "y_vec", "y_mat"):  # contain the time
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12, err_msg=f"{comp}.{name} row {k}")
        else:
            assert got == want, (f"{comp}.{name} row {k}", got, want)


def test_model_description_every_kind_of_variable(fmu):
    v = fmu_info(fmu).variables
    assert v["y_vec"].shape == (3,) and v["y_vec"].size == 3
    assert v["y_mat"].shape == (2, 3) and v["y_mat"].element_names[:4] == ["y_mat[1,1]", "y_mat[1,2]",
                                                                            "y_mat[1,3]", "y_mat[2,1]"]
    # a dimension given by the structural parameter n_s: its start value
    assert v["u_sp"].shape == (4,) and v["u_sp"].dimension_variables == ("n_s",)
    assert v["u_sp"].shape_text == "array [4] (n_s = 4)"
    assert v["y_bin"].base == "Binary" and v["y_bin"].unsupported is None
    for name in ("y_vec", "y_f32", "y_i32", "y_bool", "x_out"):
        assert v[name].unsupported is None, name
    assert v["clk_in"].unsupported.startswith("a Clock") and v["clk_out"].unsupported.startswith("a Clock")
    assert v["ticks"].unsupported.startswith("clocked")
    assert element_names("x", ()) == ["x"] and element_names("m", (1, 2)) == ["m[1,1]", "m[1,2]"]


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_chain_passes_arrays_and_binaries(fmu, algorithm):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = simulate(chain(fmu), algorithm=algorithm)
    assert len(r) == N and r.order == ["a", "b"]
    # a runs on its start values; b on a's outputs: Gauss-Seidel those after a's step
    # (row k), Jacobi those of the point before (row k - 1; row 0 the initial values)
    a_out = [fmu_outputs(START, k * H, k) for k in range(N)]
    for k in range(N):
        assert_outputs(r, fmu, "a", k, a_out[k])
        j = k if algorithm == "gauss-seidel" or k == 0 else k - 1
        u_b = {i: a_out[j][o] for o, i in PAIRS}
        assert_outputs(r, fmu, "b", k, fmu_outputs(u_b, k * H, k))
    assert isinstance(r["b.y_bin"][0], bytes)
    j = 1 if algorithm == "jacobi" else 2  # b's input at row 2 is a's y_bin of row j: 01 02 ff XOR 5a, j
    assert r["b.y_bin"][2] == bytes([0x01, 0x02, 0xFF, j ^ 0x5A, 2])
    # clocks and the clocked variable: not recorded, one warning naming them (of both components)
    assert not [n for n in r.names if "clk" in n or "ticks" in n]
    unhandled = [str(w.message) for w in caught if "cannot pass" in str(w.message)]
    assert len(unhandled) == 1, unhandled
    for name in ("a.clk_in", "a.clk_out", "a.ticks", "b.clk_in", "b.clk_out", "b.ticks"):
        assert name in unhandled[0]


def test_csv_one_column_per_element_and_binary_as_hex(fmu, tmp_path):
    r = simulate(chain(fmu))
    path = r.to_csv(tmp_path / "chain.csv")
    lines = path.read_text().splitlines()
    assert '"a.y_mat[1,1]","a.y_mat[1,2]"' in lines[0] and ",a.y_vec[1],a.y_vec[2]," in lines[0]
    header = next(csv.reader([lines[0]]))
    i = header.index("a.y_mat[1,1]")
    assert header[i:i + 6] == [f"a.y_mat[{r_},{c}]" for r_ in (1, 2) for c in (1, 2, 3)]
    assert header[header.index("a.y_vec[1]"):header.index("a.y_vec[1]") + 3] == ["a.y_vec[1]", "a.y_vec[2]",
                                                                                  "a.y_vec[3]"]
    first = next(csv.reader([lines[1]]))
    assert first[header.index("a.y_bin")] == "5b58a500"  # 01 02 ff XOR 5a, then k = 0
    assert ',"5b58a500",' in lines[1]  # quoted: read back as text, never as a number
    back = read_csv(path)
    assert list(back["b.y_bin"]) == [v.hex() for v in r["b.y_bin"]]
    for name in r.names:
        if name.endswith("y_bin"):
            continue
        np.testing.assert_array_equal(back[name], r[name], err_msg=name)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_mixed_fmi2_to_a_scalar_of_the_fmi3_fmu(fmu, cosim_fixture_fmus, algorithm):
    """FMI 2.0 source -> x_in of the FMI 3.0 FMU (arrays, Binary, clocks unconnected) -> FMI 2.0 lag."""
    comps = [Component("src", cosim_fixture_fmus / "CosimFxSource.fmu", {"v0": 0.0, "v1": 1.0, "t_step": 0.15}),
             Component("c3", fmu), Component("lag", cosim_fixture_fmus / "CosimFxLag.fmu", {"T": 0.5})]
    conns = [Connection("src", "y", "c3", "x_in"), Connection("c3", "x_out", "lag", "u")]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = simulate(System("mixed", comps, conns, stop_time=0.5, step_size=H), algorithm=algorithm)
    t = r.time
    src = np.where(t >= 0.15 - 1e-12, 1.0, 0.0)
    np.testing.assert_array_equal(r["src.y"], src)
    seen = src if algorithm == "gauss-seidel" else np.concatenate([src[:1], src[:-1]])
    np.testing.assert_allclose(r["c3.x_out"], 3 * seen + t, rtol=0, atol=1e-12)
    # the unconnected arrays and the Binary are recorded from their start values
    for k in range(len(r)):
        assert_outputs(r, fmu, "c3", k, {n: v for n, v in fmu_outputs(START, t[k], k).items() if n != "x_out"})
    y, T = 0.0, 0.5
    for k in range(1, len(r)):
        u = r["c3.x_out"][k if algorithm == "gauss-seidel" else k - 1]
        y = u + (y - u) * np.exp(-H / T)
        assert r["lag.y"][k] == pytest.approx(y, abs=1e-12)
    unhandled = [str(w.message) for w in caught if "cannot pass" in str(w.message)]
    assert len(unhandled) == 1 and "c3.clk_in" in unhandled[0] and "c3.ticks" in unhandled[0], unhandled
    assert all(issubclass(w.category, UnconnectedInputWarning) for w in caught if "cannot pass" in str(w.message))


def test_connected_clocks_are_refused_by_name(fmu):
    system = System("clocks", [Component("a", fmu), Component("b", fmu)],
                    [Connection("a", "clk_out", "b", "clk_in"), Connection("a", "ticks", "b", "x_in")],
                    stop_time=0.3, step_size=H)
    with pytest.raises(SystemValidationError) as exc:
        simulate(system)
    text = str(exc.value)
    assert ("connection a.clk_out -> b.clk_in: startElement a.clk_out (FMU Fmi3Types.fmu) is a Clock "
            "(clocks need event mode") in text
    assert "endElement b.clk_in (FMU Fmi3Types.fmu) is a Clock" in text
    assert "connection a.ticks -> b.x_in: startElement a.ticks (FMU Fmi3Types.fmu) is clocked" in text
    # unconnected, the same FMU runs (test_chain_passes_arrays_and_binaries)


def test_size_and_shape_mismatches_are_refused_naming_both_ends(fmu):
    conns = [Connection("a", "y_vec", "b", "u_sp"),  # 3 values -> 4 (n_s)
             Connection("a", "y_vec", "b", "x_in"),  # array -> scalar
             Connection("a", "y_bin", "b", "u_i32")]  # Binary -> Int32
    system = System("sizes", [Component("a", fmu), Component("b", fmu)], conns, stop_time=0.3, step_size=H)
    with pytest.raises(SystemValidationError) as exc:
        Simulation(system)
    text = str(exc.value)
    assert ("connection a.y_vec -> b.u_sp: size mismatch, output a.y_vec is array [3] (3 values) but input "
            "b.u_sp is array [4] (n_s = 4) (4 values); arrays connect element by element") in text
    assert ("connection a.y_vec -> b.x_in: size mismatch, output a.y_vec is array [3] (3 values) but input "
            "b.x_in is scalar (1 values)") in text
    assert "connection a.y_bin -> b.u_i32: type mismatch, Binary output to Int32 input" in text


def test_array_and_binary_start_values_and_their_checks(fmu):
    values = {"u_vec": [10.0, 20.0, 30.0], "u_i32": [5, 6, 7, 8], "u_bool": [True, True], "u_bin": b"\x00\x10"}
    system = System("one", [Component("a", fmu, dict(values))], [], stop_time=0.1, step_size=H)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnconnectedInputWarning)
        r = simulate(system)
    for k in range(2):
        assert_outputs(r, fmu, "a", k, fmu_outputs({**START, **values}, k * H, k))
    bad = System("bad", [Component("a", fmu, {"u_vec": [1.0, 2.0], "u_bin": "00"})], [], stop_time=0.1,
                 step_size=H)
    with pytest.raises(SystemValidationError) as exc:
        simulate(bad)
    text = str(exc.value)
    assert "parameter 'u_vec': value [1.0, 2.0] (list) does not fit Float64 array [3] (3 values, row-major)" in text
    assert "parameter 'u_bin': value '00' (str) does not fit type Binary" in text


def test_float64_arrays_same_rows_on_every_executor(fmi3_types_fmus):
    """Float64 arrays travel in the zero-copy Real port (n values, fewer value references):
    the compiled hot loop must pass both counts as the Python plan does."""
    fmu = fmi3_types_fmus["float64"]
    system = System("f64", [Component("a", fmu), Component("b", fmu)],
                    [Connection("a", o, "b", i) for o, i in PAIRS[:3]], stop_time=0.5, step_size=H)
    rows = {}
    for executor in ("python", "auto"):
        for algorithm in ("gauss-seidel", "jacobi"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UnconnectedInputWarning)
                rows[executor, algorithm] = simulate(system, algorithm=algorithm, executor=executor)
    for algorithm in ("gauss-seidel", "jacobi"):
        ref, other = rows["python", algorithm], rows["auto", algorithm]
        assert ref.names == other.names and "b.y_mat[2,3]" in ref.names
        for name in ref.names:
            np.testing.assert_array_equal(ref[name], other[name], err_msg=f"{algorithm} {name}")
    r = rows["python", "gauss-seidel"]
    np.testing.assert_allclose(r["b.y_mat[2,3]"], 46 + 2 * r.time, rtol=0, atol=1e-12)  # (23 + t) + 23 + t


def test_rerun_from_the_pool_gives_the_same_rows_and_bytes(fmu):
    """fmi3Reset of kept instances, the string table (Binary values) started again: the same rows."""
    from cosim import Pool

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnconnectedInputWarning)
        fresh = simulate(chain(fmu))
        with Pool() as pool:
            sim = Simulation(chain(fmu), pool=pool)
            first = sim.run()
            again = sim.rerun(start_values={"a": {"u_bin": b"\x07", "u_vec": [0.0, 0.0, 0.0]}})
            back = sim.rerun()
    for name in fresh.names:
        assert list(first[name]) == list(fresh[name]) == list(back[name]), name
    assert again["a.y_bin"][0] == bytes([0x07 ^ 0x5A, 0]) and again["b.y_bin"][3] == bytes([0x07, 3 ^ 0x5A, 3])
    np.testing.assert_allclose(again["a.y_vec[2]"], 2 + again.time, rtol=0, atol=1e-12)
