"""The one C float repr (native/common/qf_repr.c) equals Python's repr() on tricky and random values.

Every message of every native FMU formats its numbers with it, so the flavours' messages are
the same text (the five earlier copies differed: 1e15 printed as ``1e+15``)."""
from __future__ import annotations

import math
import random
import struct
import subprocess
from pathlib import Path

import pytest

from fmu_support.native_build import NATIVE_DIR, find_c_compiler

FIX = Path(__file__).resolve().parent / "native_fixtures"
CC = find_c_compiler()
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")

TRICKY = [1e15, 1e16, 1e17, 123456789012345678.0, 9999999999999998.0, 5e-324, -5e-324, 2.2250738585072014e-308,
          1.7976931348623157e308, -0.0, 0.0, 0.1 + 0.2, 0.1, 1 / 3, 1e-4, 1e-5, 0.0001234, 1e22, 1e23, 100.0, -1.5,
          2.5, 0.015 / 0.01, math.pi, 1e300, -1e-300, 4.35, 123.456, math.nan, math.inf, -math.inf]


@pytest.fixture(scope="module")
def driver(tmp_path_factory) -> Path:
    exe = tmp_path_factory.mktemp("repr") / "repr_driver"
    subprocess.run([CC, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{NATIVE_DIR / 'common'}", "-o", str(exe),
                    str(FIX / "repr_driver.c"), str(NATIVE_DIR / "common" / "qf_repr.c"), "-lm"], check=True)
    return exe


def _c_repr(driver: Path, xs: list[float]) -> list[str]:
    text = "".join(("nan" if math.isnan(x) else float.hex(x)) + "\n" for x in xs)
    return subprocess.run([str(driver)], input=text, capture_output=True, text=True, check=True).stdout.splitlines()


def test_tricky_values_equal_python(driver):
    assert _c_repr(driver, TRICKY) == [repr(x) for x in TRICKY]


def test_random_doubles_equal_python(driver):
    rng = random.Random(20261220)
    xs = [struct.unpack("<d", struct.pack("<Q", rng.getrandbits(64)))[0] for _ in range(3000)]
    xs += [rng.uniform(-1e3, 1e3) for _ in range(1000)] + [rng.choice([1, -1]) * 10.0 ** rng.randint(-30, 30)
                                                           for _ in range(500)]
    got = _c_repr(driver, xs)
    bad = [(x, g) for x, g in zip(xs, got) if g != repr(x)]
    assert not bad, bad[:5]


def test_no_other_float_repr_in_the_c():
    """No model or helper writes its own float text: shortest-digit loops live in qf_repr.c only."""
    offenders = []
    for f in sorted(NATIVE_DIR.rglob("*.[ch]")):
        if f.name == "qf_repr.c":
            continue
        text = f.read_text()
        if "strtod(buf, NULL) == " in text or "strtod(e, NULL) == x" in text or "for (int p = 1; p <= 17" in text:
            offenders.append(f.relative_to(NATIVE_DIR).as_posix())
    assert not offenders, offenders
