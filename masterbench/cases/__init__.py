"""The benchmark cases, one folder each (see :mod:`masterbench.case`)."""
from __future__ import annotations

import importlib

from ..case import Case

#: case names in the order of the matrix; folder = name with "-" -> "_"
NAMES = (
    "two-mass",
    "two-mass-stiff",
    "multi-rate",
    "algebraic-loop",
    "discard",
    "terminate",
    "types",
    "feedthrough-chain",
    "timeout",
    "quadrotor-physical-lqr",
    "state-event",
)


def load(name: str) -> Case:
    """The case called ``name``."""
    if name not in NAMES:
        raise KeyError(f"unknown case {name!r}; known: {', '.join(NAMES)}")
    return importlib.import_module(f"{__name__}.{name.replace('-', '_')}").CASE


def all_cases() -> list[Case]:
    return [load(n) for n in NAMES]
