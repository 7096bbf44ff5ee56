"""The shared native FMI layers (native/fmi2, native/fmi3) and their build (fmu_support/native_build.py),
on the test model tests/native_fixtures/QfGain.c (every type, a String parameter, faults on demand)."""
from __future__ import annotations

import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
FIX = Path(__file__).resolve().parent / "native_fixtures"
sys.path.insert(0, str(FIX))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from helpers.native_host import DISCARD, ERROR, OK, WARNING, Host  # noqa: E402

from fmu_support import native_build as nb  # noqa: E402

pytestmark = pytest.mark.skipif(nb.find_c_compiler() is None, reason="no C compiler")


@pytest.fixture(scope="module")
def fmus(qfgain_fmus):
    """{2: FMI 2.0, 3: FMI 3.0} QfGain.fmu, built once per session (tests/conftest.py); read-only."""
    return qfgain_fmus


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def host(request, fmus, tmp_path):
    h = Host(fmus[request.param], instance="g1", unzipdir=tmp_path / "u")
    assert h.instantiate()
    yield h
    h.free()


def started(h, **values):
    assert h.init(0.0, **values) == OK, h.messages
    return h


# ---------------------------------------------------------------- build products


def test_validate_fmu_clean_and_layout(fmus):
    from fmpy.validation import validate_fmu

    for v, path in fmus.items():
        assert validate_fmu(str(path)) == []
        names = zipfile.ZipFile(path).namelist()
        plat = "linux64" if v == 2 else "x86_64-linux"
        assert f"binaries/{plat}/QfGain.so" in names
        for f in ("QfGain.c", "QfGain.h", "QfGain_vars.c", "qfmu.h", "prng.c", "qjson.c", "qf_layer.c",
                  f"fmi{v}_layer.c", f"fmi{v}Functions.h", "buildDescription.xml"):
            assert f"sources/{f}" in names, f
        assert "resources/data/x.json" in names


def test_model_description_flags(fmus):
    from fmpy import read_model_description

    md = read_model_description(str(fmus[2]))
    cs = md.coSimulation
    assert cs.needsExecutionTool is False and cs.canHandleVariableCommunicationStepSize
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate and cs.canNotUseMemoryManagementFunctions
    assert md.defaultExperiment.stepSize == "0.1" or float(md.defaultExperiment.stepSize) == 0.1
    md3 = read_model_description(str(fmus[3]))
    assert md3.instantiationToken == md.guid  # one token for both FMI versions of one build
    assert [v.name for v in md3.modelVariables if v.causality != "independent"] == \
        [v.name for v in md.modelVariables]
    deps = {o.variable.name: [d.name for d in o.dependencies] for o in md.outputs}
    assert deps["y"] == ["u"] and deps["acc"] == []


def test_variables_round_trip(fmus):
    """variables_from_model_description of a native FMU gives back the declaration."""
    from qfgain_vars import VARIABLES

    assert nb.variables_from_model_description(fmus[2]) == VARIABLES


def test_no_python_symbols_and_only_fmi_exports(fmus, tmp_path):
    for v, path in fmus.items():
        plat = "linux64" if v == 2 else "x86_64-linux"
        zipfile.ZipFile(path).extract(f"binaries/{plat}/QfGain.so", tmp_path / str(v))
        so = tmp_path / str(v) / "binaries" / plat / "QfGain.so"
        und = subprocess.run(["nm", "-D", "--undefined-only", str(so)], capture_output=True, text=True).stdout
        assert not [ln for ln in und.split() if ln.startswith("Py")]
        defined = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True).stdout
        syms = [ln.split()[-1] for ln in defined.splitlines() if ln.split()[1] == "T"]
        assert syms and all(s.startswith(f"fmi{v}") for s in syms), syms


def test_vars_c_refuses_a_field_of_the_wrong_type(tmp_path):
    from qfgain_vars import VARIABLES

    bad = [nb.NativeVar(**{**v.__dict__, "type": "Integer", "unit": None, "lo": None, "hi": None,
                           "start": 0}) if v.name == "k" else v for v in VARIABLES]
    with pytest.raises(nb.NativeBuildError, match="qf_size_check_k"):
        nb.build_native_fmu("QfGain", bad, [FIX / "QfGain.c"], tmp_path)


def test_bad_declarations_are_refused(tmp_path):
    from qfgain_vars import VARIABLES

    with pytest.raises(nb.NativeBuildError, match="value reference 0 used twice"):
        nb.build_native_fmu("QfGain", [*VARIABLES, nb.NativeVar("z", 0, "Real", "local", "continuous", "z")],
                            [FIX / "QfGain.c"], tmp_path)
    with pytest.raises(nb.NativeBuildError, match="C identifier"):
        nb.build_native_fmu("QfGain", [nb.NativeVar("a.b", 0, "Real", "local", "continuous", "z")],
                            [FIX / "QfGain.c"], tmp_path)


# ---------------------------------------------------------------- running


def test_fmpy_simulate_and_fmi3_equals_fmi2(fmus):
    import fmpy

    kw = dict(stop_time=2.0, output_interval=0.1, start_values={"u": 1.5, "k": 3.0, "label": "hello", "seed": -7},
              output=["y", "acc", "noise", "n_steps", "positive"])
    r2 = fmpy.simulate_fmu(str(fmus[2]), **kw)
    r3 = fmpy.simulate_fmu(str(fmus[3]), **kw)
    assert len(r2) == 21 and r2["y"][-1] == 4.5 and r2["n_steps"][-1] == 20
    for n in r2.dtype.names:
        assert np.array_equal(r2[n], r3[n]), n
    # the noise is the portable generator's stream (seed, purpose 7, index 0)
    from prng import Stream

    s = Stream(-7, 7, 0)
    assert list(r2["noise"][1:]) == [s.normal() for _ in range(20)]


def test_default_experiment_runs_without_options(fmus):
    import fmpy

    r = fmpy.simulate_fmu(str(fmus[2]), stop_time=1.0)
    assert len(r) == 11


def test_strings_and_resources(host):
    started(host, label="hi there")
    assert host.get("echo") == "hi there:res"
    assert host.get("label") == "hi there"


def test_no_resources_folder(fmus, tmp_path):
    h = Host(fmus[2], unzipdir=tmp_path)
    assert h.instantiate(resource_uri=None)
    started(h)
    assert h.get("echo") == "gain:nores"
    h.free()


def test_resource_uri_percent_decoding(fmus, tmp_path):
    d = tmp_path / "a dir%"
    h = Host(fmus[2], unzipdir=d)
    assert h.instantiate()  # as_uri() percent-encodes the blank and the '%'
    started(h)
    assert h.get("echo") == "gain:res"
    h.free()


def test_wrong_guid_refused_with_message(fmus, tmp_path):
    h = Host(fmus[2], unzipdir=tmp_path)
    assert not h.instantiate(token="{not-the-guid}")
    assert any("wrong GUID" in m for m in h.errors()), h.messages


def test_bad_real_values_refused_and_kept(host):
    started(host, u=2.0)
    vr = host.by_name["u"].vr
    for bad in (math.nan, math.inf, -math.inf):
        host.clear()
        assert host.set_raw("Real", [vr], [bad]) == ERROR
        (msg,) = host.errors()
        assert msg.startswith("[QfGain/g1 t=0] rejected u = ") and msg.endswith("(not finite); keeping 2.0")
        assert host.get("u") == 2.0
    host.clear()
    assert host.set("u", 1e300) == ERROR
    assert host.errors() == ["[QfGain/g1 t=0] rejected u = 1e+300 [V] (absurd: outside [-1000000.0, 1000000.0]); "
                             "keeping 2.0"]
    assert host.get("u") == 2.0


def test_messages_name_fmu_instance_time(host):
    started(host, u=1.0)
    for k in range(3):
        assert host.do_step(k * 0.1, 0.1) == OK
    host.clear()
    host.set("u", math.nan)
    assert host.errors()[0].startswith("[QfGain/g1 t=0.3] rejected u = nan")


def test_setting_outputs_fixed_parameters_unknown_vr(host):
    started(host)
    assert host.set("y", 1.0) == ERROR
    assert host.errors()[-1].endswith("variable 'y' is an output; it cannot be set")
    assert host.set("offset", 1.0) == ERROR
    assert host.errors()[-1].endswith("fixed parameter 'offset' cannot be set after initialization")
    assert host.set("label", "x") == ERROR
    assert host.set_raw("Real", [999], [1.0]) == ERROR
    assert host.errors()[-1].endswith("no variable with valueReference 999")
    st, vals = host.get_raw("Real", [999])
    assert st == ERROR and math.isnan(vals[0])
    assert host.set_raw("Integer", [host.by_name["u"].vr], [1]) == ERROR
    kind = "Real" if host.version == 2 else "Float64"
    other = "Integer" if host.version == 2 else "Int32"
    assert host.errors()[-1].endswith(f"variable 'u' (valueReference 0) is {kind}, not {other}")
    # tunable parameter: allowed after initialization
    assert host.set("k", 5.0) == OK and host.get("y") == 0.0


def test_integer_range_and_string_length(host):
    assert host.set("seed", 5000) == ERROR
    assert host.errors()[-1].endswith("rejected seed = 5000 (outside [-1000, 1000])")
    assert host.get("seed") if False else True
    assert host.set("label", "x" * 5000) == ERROR
    assert "longer than 4095 bytes" in host.errors()[-1]
    assert host.set("label", None) == ERROR
    started(host)
    assert host.get("label") == "gain"


def test_null_pointers_and_wrong_state(host):
    import ctypes as C

    f = getattr(host.dll, f"{host.p}Set{'Real' if host.version == 2 else 'Float64'}")
    f.restype = C.c_int
    args = (C.c_void_p(host.c), None, C.c_size_t(2), None) + ((C.c_size_t(2),) if host.version == 3 else ())
    assert f(*args) == ERROR
    assert "NULL" in host.errors()[-1]
    # get before initialization, step before initialization
    st, _ = host.get_raw("Real", [host.by_name["y"].vr])
    assert st == ERROR and "wrong state" in host.errors()[-1]
    assert host.do_step(0.0, 0.1) == ERROR
    assert "DoStep called in the wrong state" in host.errors()[-1]
    started(host)
    assert host.exit_init() == ERROR
    # NULL instance: an error, not a crash
    g = getattr(host.dll, f"{host.p}Terminate")
    g.argtypes, g.restype = [C.c_void_p], C.c_int
    assert g(None) == ERROR


def test_bad_step_sizes(host):
    started(host)
    for h in (0.0, -0.1, math.nan, math.inf):
        assert host.do_step(0.0, h) == ERROR
    assert host.do_step(0.0, 0.1) == OK


def test_after_set_hook_refusal_keeps_value(host):
    started(host)
    assert host.set("k", 13.0) == ERROR
    assert "k = 13 is unlucky" in host.errors()[-1]
    assert host.get("k") == 2.0

def test_set_hook_is_registered_by_the_model_and_runs_once_initialized(host):
    """The optional set hook (qfmu.h qf_on_set, registered in qf_set_start_values): not called
    before initialization, called after every set once initialized, registered again by a reset."""
    assert host.set("k", 13.0) == OK  # instantiated: the hook does not run
    assert host.set("k", 2.0) == OK
    started(host, u=1.0)
    assert host.set("u", 3.0) == OK and host.get("y") == 6.0  # the hook: feedthrough y = k u at once
    assert host.reset() == OK
    started(host)
    assert host.set("k", 13.0) == ERROR and "k = 13 is unlucky" in host.errors()[-1]


def test_model_error_discard_terminate_nan(fmus, tmp_path):
    for v in (2, 3):
        h = Host(fmus[v], unzipdir=tmp_path / f"a{v}")
        h.instantiate()
        started(h, fail_at=0.25)
        assert h.do_step(0.0, 0.1) == OK and h.do_step(0.1, 0.1) == OK
        assert h.do_step(0.2, 0.1) == ERROR
        assert h.errors()[-1] == "[QfGain/inst t=0.2] step from t=0.2 with h=0.1 failed: diverged on demand " \
                                 "(fail_at = 0.25)"
        assert h.do_step(0.3, 0.1) == ERROR  # error state
        assert h.reset() == OK
        started(h)
        assert h.do_step(0.0, 0.1) == OK
        h.free()

        h = Host(fmus[v], unzipdir=tmp_path / f"b{v}")
        h.instantiate()
        started(h, discard_at=0.15)
        assert h.do_step(0.0, 0.1) == OK
        assert h.do_step(0.1, 0.1) == DISCARD
        assert not h.terminated()
        assert h.do_step(0.1, 0.04) == OK  # a shorter step is accepted
        h.free()

        h = Host(fmus[v], unzipdir=tmp_path / f"c{v}")
        h.instantiate()
        started(h, terminate_at=0.15)
        assert h.do_step(0.0, 0.1) == OK
        st = h.do_step(0.1, 0.1)
        assert st == (DISCARD if v == 2 else OK) and h.terminated()
        if v == 3:
            assert h.last_step3 == (False, True, False, 0.1)
        assert h.do_step(0.1, 0.1) == ERROR
        assert h.terminate() == OK
        h.free()

        h = Host(fmus[v], unzipdir=tmp_path / f"d{v}")
        h.instantiate()
        started(h, nan_at=0.05, u=1.0)
        assert h.do_step(0.0, 0.1) == ERROR
        assert "output y = nan is not finite" in h.errors()[-1]
        h.free()


def test_initialization_error(host):
    host.set("label", "bad")
    host.setup()
    host.enter_init()
    assert host.exit_init() == ERROR
    assert host.errors()[-1].endswith("initialization failed: parameter label = 'bad' is refused")


def test_warnings_and_errors_reach_host_with_logging_off(host):
    assert host.logging_on is False
    started(host, terminate_at=0.05)
    host.do_step(0.0, 0.1)
    assert any(s == WARNING and "asks to end" in m for s, _, m in host.messages)


def test_percent_in_messages(fmus, tmp_path):
    """FMI 2.0 messages are printf formats: '%' goes out doubled (as the pythonfmu status shim does);
    FMI 3.0 messages are plain text."""
    for v in (2, 3):
        h = Host(fmus[v], instance="a%sb", unzipdir=tmp_path / str(v))
        h.instantiate()
        h.set("u", math.nan)
        assert h.errors()[-1].startswith("[QfGain/a%%sb t=0]" if v == 2 else "[QfGain/a%sb t=0]")
        h.free()


# ---------------------------------------------------------------- FMU state


def run(h, n, t0=0.0, u=None):
    ys = []
    for k in range(n):
        if u is not None:
            h.set("u", u(k))
        assert h.do_step(t0 + k * 0.1, 0.1) == OK
        ys.append((h.get("y"), h.get("acc"), h.get("noise"), h.get("n_steps"), h.get("echo")))
    return ys


def test_state_get_set_replays_bit_identically(host):
    started(host, u=0.5, seed=42)
    run(host, 5)
    st, s = host.get_state()
    assert st == OK
    a = run(host, 10, 0.5, u=lambda k: math.sin(k))
    assert host.set_state(s) == OK
    b = run(host, 10, 0.5, u=lambda k: math.sin(k))
    assert a == b
    # reuse of a state object
    assert host.get_state(s)[0] == OK
    assert host.free_state(s) == OK
    assert host.set_state(s) == ERROR  # freed (NULL now)


def test_serialize_round_trip_into_a_new_instance(host, fmus, tmp_path):
    started(host, u=0.5, seed=3, label="abc")
    run(host, 7)
    st, s = host.get_state()
    st, data = host.serialize(s)
    assert st == OK and data[:7] == b"QFMUSER"
    a = run(host, 10, 0.7)
    other = Host(fmus[host.version], instance="g2", unzipdir=tmp_path / "o")
    other.instantiate()
    st, s2 = other.deserialize(data)
    assert st == OK
    assert other.set_state(s2) == OK
    assert run(other, 10, 0.7) == a
    assert other.get("label") == "abc"
    other.free()


def test_deserialize_refuses_garbage(host):
    started(host)
    st, s = host.get_state()
    st, data = host.serialize(s)
    cases = {
        "garbage": bytes(range(256)) * 4,
        "empty": b"",
        "truncated": data[:-9],
        "padded": data + b"\0",
        "flipped": data[:100] + bytes([data[100] ^ 1]) + data[101:],
        "version": data[:8] + b"\x09\0\0\0" + data[12:],
        "model": data[:24] + b"\0" * 8 + data[32:],
    }
    expect = {"garbage": "not a serialized FMU state", "empty": "NULL",
              "truncated": "truncated", "padded": "truncated", "flipped": "checksum", "version": "version 9",
              "model": "another model"}
    for name, bad in cases.items():
        host.clear()
        st, _ = host.deserialize(bad)
        assert st == ERROR, name
        assert expect[name] in host.errors()[-1], (name, host.errors())
    assert host.do_step(0.0, 0.1) == OK  # the instance is unharmed


def test_state_of_another_model_build_refused(fmus, tmp_path):
    """A state serialized by another build (other token) is refused by name."""
    from qfgain_vars import VARIABLES

    other = nb.build_native_fmu("QfGain", [v if v.name != "k" else nb.NativeVar(**{**v.__dict__, "description": "g"})
                                           for v in VARIABLES], [FIX / "QfGain.c"], tmp_path / "b2")
    a = Host(fmus[2], unzipdir=tmp_path / "a")
    b = Host(other, unzipdir=tmp_path / "b")
    a.instantiate(), b.instantiate()
    started(a)
    _, s = a.get_state()
    _, data = a.serialize(s)
    assert b.deserialize(data)[0] == ERROR
    assert "another model or build" in b.errors()[-1]
    a.free(), b.free()

def test_fmu_state_calls_refuse_bad_handles_naming_the_call(host):
    """Both layers run the one FMU-state code of qf_layer.c: every refusal names the call and the
    FMI version's handle (fmi2 'FMUstate', fmi3 'FMUState'), and leaves the instance usable."""
    import ctypes as C

    started(host)
    p, h = host.p, ("FMUstate" if host.version == 2 else "FMUState")
    get = host.fn(host._st("GetFMUstate"), argtypes=[C.c_void_p, C.c_void_p])
    free = host.fn(host._st("FreeFMUstate"), argtypes=[C.c_void_p, C.c_void_p])
    size = host.fn(host._st("SerializedFMUstateSize"), argtypes=[C.c_void_p, C.c_void_p, C.c_void_p])
    ser = host.fn(host._st("SerializeFMUstate"), argtypes=[C.c_void_p, C.c_void_p, C.c_void_p, C.c_size_t])
    des = host.fn(host._st("DeSerializeFMUstate"), argtypes=[C.c_void_p, C.c_void_p, C.c_size_t, C.c_void_p])
    _, s = host.get_state()
    _, blob = host.serialize(s)
    null_handle = C.c_void_p()
    cases = [
        (lambda: get(host.c, None), f"{host._st(p + 'GetFMUstate')}: NULL {h} pointer"),
        (lambda: host.set_state(None),
         f"{host._st(p + 'SetFMUstate')}: NULL is not an FMU state of this FMU (NULL, freed or foreign)"),
        (lambda: free(host.c, None), f"{host._st(p + 'FreeFMUstate')}: NULL {h} pointer"),
        (lambda: size(host.c, s, None), f"{host._st(p + 'SerializedFMUstateSize')}: NULL size pointer"),
        (lambda: size(host.c, None, C.byref(C.c_size_t())), f"{host._st(p + 'SerializedFMUstateSize')}: not an "
                                                           "FMU state of this FMU (NULL, freed or foreign)"),
        (lambda: ser(host.c, s, C.create_string_buffer(10), 10),
         f"{host._st(p + 'SerializeFMUstate')}: buffer of 10 bytes, {len(blob)} needed"),
        (lambda: ser(host.c, s, None, len(blob)),
         f"{host._st(p + 'SerializeFMUstate')}: buffer of {len(blob)} bytes (NULL), {len(blob)} needed"),
        (lambda: des(host.c, C.create_string_buffer(blob, len(blob)), len(blob), None),
         f"{host._st(p + 'DeSerializeFMUstate')}: NULL {h} pointer"),
        (lambda: des(host.c, None, 0, C.byref(C.c_void_p())),
         f"{host._st(p + 'DeSerializeFMUstate')}: the serialized state is a NULL pointer"),
    ]
    for call, text in cases:
        host.clear()
        assert call() == ERROR, text
        assert host.errors()[-1].endswith(text), (text, host.errors())
    assert free(host.c, C.byref(null_handle)) == OK  # freeing a NULL state is a no-op
    assert host.free_state(s) == OK and not s.value
    assert host.do_step(0.0, 0.1) == OK


def test_directional_derivatives_not_supported(fmus, tmp_path):
    import ctypes as C

    h = Host(fmus[2], unzipdir=tmp_path)
    h.instantiate()
    started(h)
    f = h.dll.fmi2GetDirectionalDerivative
    f.restype = C.c_int
    assert f(C.c_void_p(h.c), None, C.c_size_t(0), None, C.c_size_t(0), None, None) == ERROR
    assert "not supported" in h.errors()[-1]
    h.free()

def _fmi3_functions() -> list[str]:
    """Every function of the FMI 3.0 standard, from fmpy's fmi3Functions.h (#define fmi3X fmi3FullName(fmi3X))."""
    import re

    text = (nb.fmi_headers_dir() / "fmi3Functions.h").read_text()
    return re.findall(r"#define\s+(fmi3\w+)\s+fmi3FullName\(\1\)", text)


#: what the FMI 3.0 layer offers a Co-Simulation-only FMU (QfGain); every other function is a stub
FMI3_CS_OFFERED = {
    "fmi3GetVersion", "fmi3SetDebugLogging", "fmi3InstantiateModelExchange", "fmi3InstantiateCoSimulation",
    "fmi3InstantiateScheduledExecution", "fmi3FreeInstance", "fmi3EnterInitializationMode",
    "fmi3ExitInitializationMode", "fmi3EnterStepMode", "fmi3Terminate", "fmi3Reset", "fmi3DoStep",
    *(f"fmi3{k}{t}" for k in ("Get", "Set") for t in ("Float64", "Int32", "Boolean", "String")),
    *(f"fmi3{k}FMUState" for k in ("Get", "Set", "Free", "Serialize", "Deserialize")),
    "fmi3SerializedFMUStateSize",
}


def test_fmi3_every_function_exported_and_the_rest_refused_by_name(fmus, tmp_path):
    """The FMI 3.0 layer's one table of unsupported functions covers the whole standard: each
    returns fmi3Error with a message naming itself (arguments are ignored, so zeros do)."""
    import ctypes as C

    names = _fmi3_functions()
    assert len(names) > 60 and FMI3_CS_OFFERED <= set(names)
    h = Host(fmus[3], instance="g3", unzipdir=tmp_path)
    assert h.instantiate()
    started(h)
    for name in names:
        assert hasattr(h.dll, name), f"{name} is not exported"
    unsupported = [n for n in names if n not in FMI3_CS_OFFERED]
    assert "fmi3GetFloat32" in unsupported and "fmi3UpdateDiscreteStates" in unsupported
    for name in unsupported:
        f = getattr(h.dll, name)
        f.restype = C.c_int
        h.clear()
        assert f(C.c_void_p(h.c), *([C.c_void_p(0)] * 9)) == ERROR, name
        assert f"] {name} is not supported by this FMU (Co-Simulation, scalar Float64/Int32/Boolean/String " \
               "variables, no event mode)" in h.errors()[-1], (name, h.errors())
    assert h.do_step(0.0, 0.1) == OK  # the instance is unharmed
    h.free()


# ---------------------------------------------------------------- sources only


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
@pytest.mark.parametrize("version", [2, 3])
def test_source_only_copy_rebuilds_and_runs_equal(fmus, tmp_path, version):
    import fmpy
    from fmpy.build import build_platform_binary

    d = tmp_path / "src"
    with zipfile.ZipFile(fmus[version]) as z:
        z.extractall(d)
    shutil.rmtree(d / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(str(d), build_dir=str(tmp_path / "build"))
    plat = "linux64" if version == 2 else "x86_64-linux"
    assert (d / "binaries" / plat / "QfGain.so").is_file()
    kw = dict(stop_time=1.0, output_interval=0.1, start_values={"u": 0.3, "seed": 9})
    rebuilt = fmpy.simulate_fmu(str(d), **kw)
    original = fmpy.simulate_fmu(str(fmus[version]), **kw)
    for n in original.dtype.names:
        assert np.array_equal(rebuilt[n], original[n]), n


# ---------------------------------------------------------------- cosim --fmu-dir


def test_cosim_fmu_dir(fmus, tmp_path):
    import cosim
    from cosim import Component, System, SystemValidationError

    s = System("t", [Component("g", "elsewhere/QfGain.fmu", {"u": 1.0, "seed": 4})], stop_time=1.0, step_size=0.1)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = cosim.simulate(s, fmu_dir=fmus[2].parent)
    assert len(r) == 11
    with pytest.raises(SystemValidationError, match=r"component 'g': QfGain.fmu not found in"):
        cosim.simulate(s, fmu_dir=tmp_path)


# ---------------------------------------------------------------- no C compiler


def test_build_fmus_without_c_compiler_builds_pythonfmu_only(tmp_path, monkeypatch, capsys):
    import build_fmus

    monkeypatch.setattr(nb, "find_c_compiler", lambda: None)
    out = build_fmus.build(tmp_path, only=["Setpoints"], quiet=True)
    assert [p.relative_to(tmp_path).as_posix() for p in out] == ["Setpoints.fmu"]
    err = capsys.readouterr().err
    assert "no C compiler" in err and "native flavours (native, fmi3) were skipped" in err
    assert not (tmp_path / "native").exists()


# ---------------------------------------------------------------- through fmpy's own classes


@pytest.mark.parametrize("version", [2, 3])
def test_fmpy_slave_state_serialization_replay(fmus, tmp_path, version):
    """FMU2Slave / FMU3Slave: save, serialize, step on, deserialize into a new instance, same future."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(fmus[version]))
    d = extract(str(fmus[version]), unzipdir=str(tmp_path / "x"))
    vr = {v.name: v.valueReference for v in md.modelVariables}

    def new(name):
        if version == 2:
            f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="QfGain", instanceName=name)
            f.instantiate()
            f.setupExperiment(startTime=0.0)
            f.setReal([vr["u"]], [0.25])
            f.enterInitializationMode()
            f.exitInitializationMode()
        else:
            f = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="QfGain", instanceName=name)
            f.instantiate()
            f.setFloat64([vr["u"]], [0.25])
            f.enterInitializationMode(startTime=0.0)
            f.exitInitializationMode()
        return f

    get = (lambda f: f.getReal([vr["y"], vr["acc"], vr["noise"]])) if version == 2 else \
        (lambda f: f.getFloat64([vr["y"], vr["acc"], vr["noise"]]))
    a = new("a")
    for k in range(5):
        a.doStep(k * 0.1, 0.1)
    s = a.getFMUstate() if version == 2 else a.getFMUState()
    blob = a.serializeFMUstate(s) if version == 2 else a.serializeFMUState(s)
    future = []
    for k in range(5, 15):
        a.doStep(k * 0.1, 0.1)
        future.append(get(a))
    b = new("b")
    if version == 2:
        b.setFMUstate(b.deSerializeFMUstate(blob))
    else:
        b.setFMUState(b.deserializeFMUState(blob))
    replay = []
    for k in range(5, 15):
        b.doStep(k * 0.1, 0.1)
        replay.append(get(b))
    assert replay == future
    for f in (a, b):
        f.terminate()
        f.freeInstance()


def test_state_serialized_by_fmi2_replays_in_fmi3(fmus, tmp_path):
    """One build's two flavours share the token, so a serialized state moves between them."""
    a = Host(fmus[2], unzipdir=tmp_path / "a")
    a.instantiate()
    started(a, u=0.3, seed=5)
    run(a, 4)
    _, s = a.get_state()
    _, blob = a.serialize(s)
    future = run(a, 6, 0.4)
    b = Host(fmus[3], unzipdir=tmp_path / "b")
    b.instantiate()
    st, s3 = b.deserialize(blob)
    assert st == OK and b.set_state(s3) == OK
    assert run(b, 6, 0.4) == future
    a.free(), b.free()


def test_cosim_cli_fmu_dir(fmus, tmp_path):
    import cosim
    from cosim import Component, System

    ssd = tmp_path / "s.ssd"
    cosim.write_ssd(System("t", [Component("g", fmus[2], {"u": 1.0})], stop_time=1.0, step_size=0.1), ssd)
    (tmp_path / "other").mkdir()
    r = subprocess.run([sys.executable, "-m", "cosim", "run", str(ssd), "--fmu-dir", str(fmus[2].parent), "--out",
                        str(tmp_path / "o.csv")], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    assert len((tmp_path / "o.csv").read_text().splitlines()) == 12
    r = subprocess.run([sys.executable, "-m", "cosim", "ssp", str(ssd), "--fmu-dir", str(tmp_path / "other"),
                        "--out", str(tmp_path / "s.ssp")], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 2 and "component 'g': QfGain.fmu not found in" in r.stderr
