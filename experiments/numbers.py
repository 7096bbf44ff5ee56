"""How the written files carry their numbers: 10 significant digits, one function for all.

``results.json`` (main job), ``flights.csv`` and ``summary.json`` (campaign)
and the master benchmark's ``summary.json`` write every float through
:func:`round_sig` (or :func:`rounded` for a whole structure). The numbers
behind them are sums of many terms; another BLAS kernel, thread count or
CPU adds them in another order and moves the last bits (about 1e-13
relative). At 10 significant digits such a change shows only when a value
lies within about 1e-13 of a rounding boundary of its 10th digit (about one
number in a thousand), and a comparison across machines uses
:func:`numbers_close` (1e-9 relative), not bytes. The printed tables round far
coarser (3 to 4 digits). See docs/reproducibility.md.
"""
from __future__ import annotations

import math
from typing import Any

#: significant digits of every float in the written files
SIG_DIGITS = 10
#: relative tolerance of a comparison of written numbers across machines
RTOL = 1e-9


def round_sig(x: float, digits: int = SIG_DIGITS) -> float:
    """``x`` rounded to ``digits`` significant decimal digits (correctly rounded; inf and nan unchanged).

    >>> round_sig(2.0 / 3.0)
    0.6666666667
    >>> round_sig(-1234567.891234)
    -1234567.891
    """
    x = float(x)
    if x == 0.0 or not math.isfinite(x):
        return x
    return float(f"{x:.{digits - 1}e}")


def rounded(obj: Any, digits: int = SIG_DIGITS) -> Any:
    """A copy of a JSON-like structure (dict, list, tuple, numpy scalars and arrays) with every
    float through :func:`round_sig`; ints, bools, strings and None unchanged."""
    if isinstance(obj, bool) or obj is None or isinstance(obj, (str, int)):
        return obj
    if isinstance(obj, float):
        return round_sig(obj, digits)
    if isinstance(obj, dict):
        return {k: rounded(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [rounded(v, digits) for v in obj]
    try:  # numpy scalars and arrays, without importing numpy here
        import numpy as np
    except ImportError:  # pragma: no cover
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return round_sig(float(obj), digits)
    if isinstance(obj, np.ndarray):
        return rounded(obj.tolist(), digits)
    return obj


def numbers_close(a: Any, b: Any, rtol: float = RTOL, path: str = "") -> list[str]:
    """Where two JSON-like structures differ: same keys, lengths and non-float values, floats
    within ``rtol`` relative (``abs(a - b) <= rtol * max(|a|, |b|)``; equal infinities and two
    nans agree). Returns the differences as ``"path: a != b"`` lines (empty: they agree)."""
    out: list[str] = []
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'the second' if k not in a else 'the first'}")
            else:
                out += numbers_close(a[k], b[k], rtol, f"{path}/{k}")
        return out
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return [f"{path}: lengths {len(a)} != {len(b)}"]
        for i, (x, y) in enumerate(zip(a, b)):
            out += numbers_close(x, y, rtol, f"{path}[{i}]")
        return out
    num = (int, float)
    if isinstance(a, num) and isinstance(b, num) and not isinstance(a, bool) and not isinstance(b, bool) \
            and (isinstance(a, float) or isinstance(b, float)):
        x, y = float(a), float(b)
        if x == y or (math.isnan(x) and math.isnan(y)):
            return []
        if math.isfinite(x) and math.isfinite(y) and abs(x - y) <= rtol * max(abs(x), abs(y)):
            return []
        return [f"{path}: {a!r} != {b!r}"]
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


def less(a: float, b: float, digits: int = SIG_DIGITS) -> bool:
    """``a < b`` decided on the numbers as written (:func:`round_sig`): two quantities that are
    equal but summed in another order (a tie) compare the same on every machine."""
    return round_sig(a, digits) < round_sig(b, digits)
