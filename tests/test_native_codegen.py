"""The testbed plant's parameter code generated from its Python declaration.

``fmu_support/native_codegen.py`` writes ``QuadrotorTestbed_params.h`` (the ``tb_params``
struct, its defaults, the field table of ``from_dict`` and the checks of ``__post_init__``)
from ``plant_model/params.py`` (``TestbedParams``, ``JSON_TYPES``, ``RULES``). Checked here:

* 400 seeded random parameter sets, mostly bad (``params_json`` overrides of every JSON type
  and value class, bad FMU parameters, unknown fields), given to the C model (its
  ``tb_params_build``, compiled with the generated header) and to the pythonfmu shell of the
  same FMU in-process: both accept or both refuse, with the same message, character for
  character;
* the C defaults (``tb_params_default``) equal ``TestbedParams()`` field by field, exactly;
* every rule kind and field type of the declaration has its C twin, and the generator refuses
  (naming what) a declaration it cannot write in C.
"""
from __future__ import annotations

import ctypes
import json
import math
import random
from dataclasses import dataclass, fields

import pytest

from fmu_support import native_codegen as cg
from fmu_support.native_build import NATIVE_DIR, compile_native_library, find_c_compiler
from helpers.native_model import python_shell, shell_log
from plant_model import params

pytestmark = pytest.mark.skipif(find_c_compiler() is None, reason="no C compiler")

PREFIX = "parameters (params_json, noise_std, quantization, turbulence_rms, Vmax): "
FMU_PARAMS = ("noise_std", "quantization", "turbulence_rms", "Vmax")  # FMU parameters behind TestbedParams
FIELDS = [f.name for f in fields(params.TestbedParams)]

_ACCESSOR = r"""
#include <stddef.h>
#include <stdio.h>
#include <string.h>
#include "QuadrotorTestbed.h"
#define E __attribute__((visibility("default")))
static ModelData M;
/* tb_params_build of the FMU parameters given (what qf_initialize logs when it fails) */
E int t_build(const char *params_json, double noise_std, double quantization, double turbulence_rms,
              double Vmax, char *err, size_t errlen) {
    memset(&M, 0, sizeof M);
    snprintf(M.params_json, sizeof M.params_json, "%%s", params_json);
    M.noise_std = noise_std; M.quantization = quantization; M.turbulence_rms = turbulence_rms; M.Vmax = Vmax;
    err[0] = '\0';
    return tb_params_build(&M, &M.p, err, errlen);
}
E void t_defaults(tb_params *p) { tb_params_default(p); }
E size_t t_size(void) { return sizeof(tb_params); }
static const size_t OFFSETS[] = {%(offsets)s};
E size_t t_offset(int i) { return OFFSETS[i]; }
"""


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    d = tmp_path_factory.mktemp("codegen")
    cg.write_model_generated_sources("QuadrotorTestbed", d)
    acc = d / "accessor.c"
    acc.write_text(_ACCESSOR % {"offsets": ", ".join(f"offsetof(tb_params, {n})" for n in FIELDS)})
    so = compile_native_library([NATIVE_DIR / "models" / "QuadrotorTestbed.c", acc,
                                 *sorted((NATIVE_DIR / "common").glob("*.c"))], d / "tb_params.so",
                                [NATIVE_DIR / "include", NATIVE_DIR / "common", NATIVE_DIR / "models", d])
    lib = ctypes.CDLL(str(so))
    lib.t_build.argtypes = [ctypes.c_char_p, *[ctypes.c_double] * 4, ctypes.c_char_p, ctypes.c_size_t]
    lib.t_size.restype = ctypes.c_size_t
    lib.t_offset.restype = ctypes.c_size_t
    return lib


def c_message(lib, text: str, fmu: dict) -> str | None:
    """The C model's message for these parameters (None: accepted)."""
    err = ctypes.create_string_buffer(1 << 16)
    rc = lib.t_build(text.encode(), *[float(fmu[k]) for k in FMU_PARAMS], err, len(err))
    return None if rc == 0 else err.value.decode()


def python_message(text: str, fmu: dict) -> str | None:
    """The pythonfmu shell's message about the same parameters (None: it accepted them; a later
    refusal of the plant itself, such as a first measurement that is not finite, is not about
    the parameters: tests/test_native_testbed.py compares those)."""
    py = python_shell("QuadrotorTestbed")
    py.setup_experiment(0.0)
    py.params_json = text
    for k in FMU_PARAMS:
        setattr(py, k, fmu[k])
    py.enter_initialization_mode()
    py.exit_initialization_mode()
    log = shell_log(py)
    if not any(m.status >= 3 for m in py.log_queue):
        return None
    # the shell's prefix ('initialization failed: ', with the exception name in older shells)
    msg = log.split("ModelError: ", 1)[1] if "ModelError: " in log else log.split("initialization failed: ", 1)[1]
    msg = msg.split("\nTraceback", 1)[0].strip()
    return msg if msg.startswith((PREFIX, "parameter params_json")) else None


# ---------------------------------------------------------------------- seeded random parameter sets
def _bad_number(rng: random.Random, default: float):
    return rng.choice([-default, 0.0, -0.0, 1e-300, 5e-324, 1e300, 1.7976931348623157e308, math.inf, -math.inf,
                       rng.uniform(-10.0, 10.0) * (default or 1.0), 10 ** 400, -(10 ** 400), 3, "1.0", None,
                       True, [1.0], {"x": 1}, rng.choice([0.1, 0.07, 0.5, 1e10, 1e-10]) * rng.choice([1, -1])])


def _bad_value(rng: random.Random, default):
    """A JSON value for a field of this default's type: wrong types, boundary and absurd values."""
    if isinstance(default, bool):
        return rng.choice([True, False, 1, 0.0, "yes", None, [True]])
    if isinstance(default, str):
        return rng.choice(["quadratic", "linear", "cubic", "", "Linear", "caf\u00e9 \u20ac\U0001f600", "it's \"q\"",
                           "tab\tnew\nline", 3, None, ["linear"], {"a": 1}, True])
    if isinstance(default, tuple):
        lo, hi = default
        return rng.choice([[hi, lo], [lo, lo], [lo], [lo, hi, 1.0], [lo, True], [lo, "x"], None, "0,44",
                           [rng.uniform(-100, 100), rng.uniform(-100, 100)], [-1e308, 1e308], [math.inf, 0.0],
                           [0, 10 ** 400], {"lo": 0}])
    return _bad_number(rng, default)


def _to_json(o: dict) -> str:
    """JSON text; an infinite float as 1e999 (what a JSON text can say; both readers make it inf)."""
    return json.dumps(o).replace("-Infinity", "-1e999").replace("Infinity", "1e999")


def random_parameter_set(rng: random.Random) -> tuple[str, dict]:
    """``(params_json, FMU parameters)``: 1 to 6 overrides, 80 % of them bad; sometimes an unknown
    field, the linear law (which switches the quadratic-only rules off), bad FMU parameters."""
    defaults = params.TestbedParams()
    o = {}
    for name in rng.sample(FIELDS, rng.randint(1, 6)):
        d = getattr(defaults, name)
        o[name] = _bad_value(rng, d) if rng.random() < 0.8 else (list(d) if isinstance(d, tuple) else d)
    if rng.random() < 0.08:
        o[rng.choice(["bogus", "Jq", "stop_stiffness", "zz"])] = 1.0
    if rng.random() < 0.3:
        o["thrust_law"] = "linear"
    fmu = {"noise_std": defaults.noise_std_deg, "quantization": defaults.quantization_deg,
           "turbulence_rms": defaults.turbulence_rms, "Vmax": defaults.Vmax}
    if rng.random() < 0.2:
        fmu[rng.choice(FMU_PARAMS)] = rng.choice([-1.0, 0.0, math.nan, math.inf, 1e-320])
    return _to_json(o), fmu


def test_random_bad_parameter_sets_give_the_same_messages_in_both_flavours(lib):
    rng = random.Random(20)
    refused, kinds = 0, set()
    for k in range(400):
        text, fmu = random_parameter_set(rng)
        c, py = c_message(lib, text, fmu), python_message(text, fmu)
        assert c == py, f"set {k}: params_json = {text}, FMU parameters {fmu}\n C: {c}\n Python: {py}"
        if c is not None:
            refused += 1
            assert c.startswith(PREFIX)
            kinds.update(kind for kind, words in (("unknown", "unknown TestbedParams"), ("type", "must be a"),
                                                  ("finite", "is not finite"), ("positive", "must be positive"),
                                                  ("negative", "must not be negative"), ("choice", "or 'linear'"),
                                                  ("ordered", "low < high"), ("slope", "soft dead zone"),
                                                  ("inertia", "positive definite")) if words in c)
    # the batch reaches every kind of message, and valid sets too
    assert kinds == {"unknown", "type", "finite", "positive", "negative", "choice", "ordered", "slope", "inertia"}
    assert 0 < 400 - refused < 200, refused


def test_c_defaults_are_the_dataclass_defaults(lib):
    raw = ctypes.create_string_buffer(lib.t_size())
    lib.t_defaults(raw)
    defaults = params.TestbedParams()
    choices = {r.fields[0]: r.choices for r in params.RULES if r.kind == "choice"}
    for i, name in enumerate(FIELDS):
        off, want = lib.t_offset(i), getattr(defaults, name)
        if isinstance(want, bool):
            got = ctypes.c_int.from_buffer(raw, off).value == 1
        elif isinstance(want, str):
            got = choices[name][ctypes.c_int.from_buffer(raw, off).value]
        elif isinstance(want, tuple):
            got = tuple((ctypes.c_double * 2).from_buffer(raw, off))
        else:
            got = ctypes.c_double.from_buffer(raw, off).value
        assert got == want, name  # exact: the C literals read back as the same doubles


def test_a_plausible_set_is_accepted_by_both(lib):
    o = {"thrust_law": "linear", "V_bias": 0.0, "yaw_ref_voltage": 0.0, "pitch_stops_deg": [1, 43],
         "Jxy": 0.0, "body_gyro": False}
    fmu = {"noise_std": 0.0, "quantization": 0.0, "turbulence_rms": 0.0, "Vmax": 12.0}
    assert c_message(lib, json.dumps(o), fmu) is None and python_message(json.dumps(o), fmu) is None


# ---------------------------------------------------------------------- the declaration and the generator
def test_every_rule_kind_and_field_type_has_both_twins():
    code = cg._ParamsCode(cg.ParamsDeclaration(params.TestbedParams, params.RULES, params.RULE_MESSAGES,
                                               params.JSON_TYPES, "tb", "x.h", "params.py"))
    for kind in params.RULE_MESSAGES:
        assert kind in params._RULE_CHECKS and hasattr(code, f"_rule_{kind}"), kind
    for f in fields(params.TestbedParams):
        assert f.type in params.JSON_TYPES and f.type in params._JSON_READERS, f.name
    text = cg.model_generated_sources("QuadrotorTestbed")["QuadrotorTestbed_params.h"]
    assert text == cg.model_generated_sources("QuadrotorTestbed")["QuadrotorTestbed_params.h"]  # deterministic
    # one row per field, in declaration order
    rows = [line.split('"')[1] for line in text.splitlines() if line.startswith('    {"')]
    assert rows == FIELDS
    assert cg.model_generated_sources("Setpoints") == {}


@dataclass(frozen=True)
class _Toy:
    a: float = 1.0
    mode: str = "x"


@dataclass(frozen=True)
class _ToyRule:
    kind: str
    fields: tuple
    when: tuple | None = None
    note: str = ""
    choices: tuple = ()

    def constants(self):
        return {"note": self.note, "choices": " or ".join(repr(c) for c in self.choices)}


def _toy(rules, messages=None):
    decl = cg.ParamsDeclaration(_Toy, rules, messages or params.RULE_MESSAGES, params.JSON_TYPES, "ty", "Toy_params.h",
                                "tests/test_native_codegen.py")
    return cg.generate_params_h(decl)


@pytest.mark.parametrize("rules, messages, match", [
    ([_ToyRule("positive", ("a",))], None, r"str field 'mode' needs a choice rule"),
    ([_ToyRule("choice", ("mode",), choices=("y",))], None, r"choices hold its default"),
    ([_ToyRule("choice", ("mode",), choices=("x",)), _ToyRule("cubic", ("a",))],
     {**params.RULE_MESSAGES, "cubic": "{name}"}, r"rule kind 'cubic' has no C twin"),
    ([_ToyRule("choice", ("mode",), choices=("x",)), _ToyRule("positive", ("b",))], None, r"names 'b', no field"),
    ([_ToyRule("choice", ("mode",), choices=("x",)), _ToyRule("positive", ("mode",))], None,
     r"rule 'positive' on 'mode' \(str\): needs float"),
    ([_ToyRule("choice", ("mode",), choices=("x",)), _ToyRule("positive", ("a",), when=("a", "x"))], None,
     r"applies when a = 'x', not a choice field"),
    ([_ToyRule("choice", ("mode",), choices=("x",)), _ToyRule("positive", ("a",))],
     {**params.RULE_MESSAGES, "positive": "{name} is {colour}"}, r"placeholder \{colour\}"),
])
def test_the_generator_refuses_what_it_cannot_write_in_c(rules, messages, match):
    with pytest.raises(cg.NativeBuildError, match=match):
        _toy(rules, messages)


def test_the_generated_code_of_a_toy_declaration_compiles_and_checks(tmp_path):
    rules = [_ToyRule("choice", ("mode",), choices=("x", "y%")), _ToyRule("positive", ("a",), when=("mode", "x"),
                                                                             note=" (100% sure)")]
    (tmp_path / "Toy_params.h").write_text(_toy(rules))
    (tmp_path / "toy.c").write_text(r"""
#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include "schedule.h"
#include "Toy_params.h"
#define E __attribute__((visibility("default")))
static void ty_problem(char *out, size_t len, const char *fmt, int n, ...) {
    char r[40] = ""; va_list ap; va_start(ap, n);
    if (n) qf_repr_double(va_arg(ap, double), r, sizeof r);
    va_end(ap);
    if (out[0]) qf_appendf(out, len, "; ");
    qf_appendf(out, len, fmt, r);
}
static void ty_problem_text(char *out, size_t len, const char *fmt, const char *text) {
    if (out[0]) qf_appendf(out, len, "; ");
    qf_appendf(out, len, fmt, text);
}
#define TY_PARAMS_IMPLEMENTATION
#include "Toy_params.h"
E void check(double a, int mode, const char *text, char *out) {
    ty_params p; ty_texts t;
    ty_params_default(&p); ty_texts_default(&t);
    p.a = a; p.mode = mode; snprintf(t.mode, sizeof t.mode, "%s", text);
    ty_params_check(&p, &t, out, 4096);
}
""")
    so = compile_native_library([tmp_path / "toy.c", NATIVE_DIR / "common" / "schedule.c",
                                 NATIVE_DIR / "common" / "qf_repr.c"], tmp_path / "toy.so",
                                [NATIVE_DIR / "include", NATIVE_DIR / "common", tmp_path])
    toy = ctypes.CDLL(str(so))
    toy.check.argtypes = [ctypes.c_double, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p]
    out = ctypes.create_string_buffer(4096)
    toy.check(-2.0, 0, b"x", out)
    assert out.value.decode() == "a must be positive (100% sure), got -2.0"  # '%' of the texts kept
    toy.check(-2.0, 1, b"y%", out)  # the rule applies while mode = 'x' only
    assert out.value.decode() == ""
    toy.check(1.0, -1, b"z", out)
    assert out.value.decode() == "mode must be 'x' or 'y%', got z"
