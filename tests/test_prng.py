"""The portable generator: prng/ (Python) against a known xoshiro256** vector and against
native/common/prng.c (bit-identical), and the strict JSON reader native/common/qjson.c."""
from __future__ import annotations

import json
import math
import random
import subprocess
from pathlib import Path

import pytest

from fmu_support.native_build import NATIVE_DIR, find_c_compiler
from prng import MASK64, Stream

FIX = Path(__file__).resolve().parent / "native_fixtures"
CC = find_c_compiler()
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler")


def test_xoshiro256starstar_reference_vector():
    """State {1, 2, 3, 4}: the first outputs of the reference implementation (Blackman, Vigna)."""
    s = Stream()
    s.s = [1, 2, 3, 4]
    assert [s.next_u64() for _ in range(4)] == [11520, 0, 1509978240, 1215971899390074240]


def test_streams_differ_by_seed_purpose_index():
    firsts = {Stream(seed, p, i).next_u64() for seed in (-1, 0, 1) for p in (0, 1) for i in (0, 1)}
    assert len(firsts) == 12


def test_negative_seed_is_modulo_2_64():
    assert Stream(-1, 3, 0).next_u64() == Stream(MASK64, 3, 0).next_u64()


def test_uniform_and_normal_ranges():
    s = Stream(5, 1)
    u = [s.uniform() for _ in range(20000)]
    assert 0.0 <= min(u) and max(u) < 1.0 and abs(sum(u) / len(u) - 0.5) < 0.01
    z = Stream(5, 2).normals(20000)
    m = sum(z) / len(z)
    var = sum((x - m) ** 2 for x in z) / len(z)
    assert abs(m) < 0.03 and abs(var - 1.0) < 0.05 and all(math.isfinite(x) for x in z)


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    exe = tmp_path_factory.mktemp("prng") / "prng_driver"
    subprocess.run([CC, "-std=c99", "-O2", "-Wall", "-Wextra", f"-I{NATIVE_DIR / 'common'}", "-o", str(exe),
                    str(FIX / "prng_driver.c"), str(NATIVE_DIR / "common" / "prng.c"), "-lm"], check=True)
    return exe


@needs_cc
def test_c_reference_vector(driver):
    out = subprocess.run([str(driver)], input="state 1 2 3 4 4\n", capture_output=True, text=True, check=True)
    assert [int(x) for x in out.stdout.split()] == [11520, 0, 1509978240, 1215971899390074240]


@needs_cc
def test_c_equals_python_bit_for_bit(driver):
    rnd = random.Random(1)
    keys = [(0, 0, 0), (1, 0, 0), (-1, 0, 0), (-(2**63), 5, 7), (2**63 - 1, 2**64 - 1, 2**64 - 1), (42, 3, 1000)]
    keys += [(rnd.randint(-(2**63), 2**63 - 1), rnd.randint(0, 2**64 - 1), rnd.randint(0, 2**20))
             for _ in range(200)]
    n = 25
    text = "".join(f"{s} {p} {i} {n}\n" for s, p, i in keys)
    out = subprocess.run([str(driver)], input=text, capture_output=True, text=True, check=True).stdout.split()
    assert len(out) == 3 * n * len(keys)
    for k, (seed, purpose, index) in enumerate(keys):
        chunk = out[3 * n * k: 3 * n * (k + 1)]
        s = Stream(seed, purpose, index)
        assert [int(x) for x in chunk[:n]] == [s.next_u64() for _ in range(n)], (seed, purpose, index)
        s = Stream(seed, purpose, index)
        assert [float.fromhex(x) for x in chunk[n:2 * n]] == [s.uniform() for _ in range(n)]
        s = Stream(seed, purpose, index)
        assert [float.fromhex(x) for x in chunk[2 * n:]] == [s.normal() for _ in range(n)], (seed, purpose, index)


# ---------------------------------------------------------------- qjson


@pytest.fixture(scope="module")
def qjson(tmp_path_factory):
    exe = tmp_path_factory.mktemp("qjson") / "qjson_driver"
    subprocess.run([CC, "-std=c99", "-O2", "-Wall", "-Wextra", f"-I{NATIVE_DIR / 'common'}", "-o", str(exe),
                    str(FIX / "qjson_driver.c"), str(NATIVE_DIR / "common" / "qjson.c"), "-lm"], check=True)
    return exe


def _canon(v) -> str:
    """Python's json value in the driver's dump format."""
    if v is None:
        return "null"
    if v is True:
        return "true"
    if v is False:
        return "false"
    if isinstance(v, (int, float)):
        return _hexf(float(v))
    if isinstance(v, str):
        return '"' + v.encode("utf-8").hex() + '"'
    if isinstance(v, list):
        return "[" + ",".join(_canon(x) for x in v) + "]"
    return "{" + ",".join('"' + k.encode().hex() + '":' + _canon(x) for k, x in v.items()) + "}"


def _hexf(x: float) -> str:
    # C's %a: 0x1.8p+1; Python's float.hex: 0x1.8000000000000p+1 -> compare as floats instead
    return f"F{x!r}"


def _parse_dump(s: str) -> str:
    import re

    return re.sub(r"-?0x[0-9a-f]+(?:\.[0-9a-f]*)?p[+-]\d+", lambda m: f"F{float.fromhex(m.group(0))!r}", s)


def _run(exe, text: str) -> str:
    return subprocess.run([str(exe)], input=text.encode(), capture_output=True, check=True).stdout.decode()


GOOD = [
    '{"a": 1, "b": [1.5, -2e-3, 0, -0.0, 1e308, 5e-324], "c": {"d": null, "e": true, "f": false}}',
    '[0.1, 0.2, 0.30000000000000004, 123456789012345678901234567890, 2.2250738585072014e-308]',
    '"esc \\" \\\\ \\/ \\b \\f \\n \\r \\t \\u00e9 \\u20ac \\ud83d\\ude00"',
    ' \n\t[ ] ',
    '{}',
    '[[[[[[1]]]]]]',
    json.dumps({"K": [[random.Random(3).uniform(-1e3, 1e3) for _ in range(8)] for _ in range(6)]}),
]
BAD = ['', '[1,]', '{"a":1,}', '[NaN]', '[Infinity]', '[01]', '[1.]', '[.5]', '"abc', '"tab\tin"', "['x']",
       '{"a" 1}', '{a: 1}', '[1] x', '// c\n[1]', '[1e]', '[-]', '[tru]', '[1 2]', '"\\x"', '"\\u12"',
       '[' * 100 + ']' * 100]


@needs_cc
@pytest.mark.parametrize("doc", GOOD)
def test_qjson_reads_what_python_reads(qjson, doc):
    out = _run(qjson, doc)
    assert out.startswith("OK "), out
    assert _parse_dump(out[3:].strip()) == _canon(json.loads(doc))


@needs_cc
@pytest.mark.parametrize("doc", BAD)
def test_qjson_refuses_what_python_refuses(qjson, doc):
    with pytest.raises((ValueError, RecursionError)):
        if doc.startswith("[" * 100):
            raise ValueError("too deep for qjson by design")
        json.loads(doc, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
    out = _run(qjson, doc)
    assert out.startswith("ERR JSON: "), (doc, out)
    assert "at byte" in out
