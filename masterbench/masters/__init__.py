"""Master adapters: one file per master (family), each registering :class:`Master` objects.

An adapter says what its master can express (``features``, see
:data:`masterbench.case.FEATURES`) and runs one case at one step:
``run(case, h, workdir) -> Run``.  The suite calls ``run`` in a worker
subprocess (``python -m masterbench.worker``), one per case and master, so
a crash (even a segfault) or a hang of the master is caught: the worker is
killed after the case's timeout.  A master that lives in another Python
environment (cofmupy) starts its own subprocess from ``run``.

To add a master: write ``masterbench/masters/<name>.py`` with a subclass of
:class:`Master` (or an instance) appended to ``MASTERS`` there, and add the
module name to ``MODULES`` below.
"""
from __future__ import annotations

import importlib
from pathlib import Path

from ..case import FEATURES, Case, Run

__all__ = ["Master", "MODULES", "all_masters", "load"]

#: adapter modules, in the order of the matrix columns
MODULES = ("cosim_jacobi", "cosim_gauss_seidel", "libcosim", "ecos", "cofmupy", "container")


class Master:
    """One column of the matrix.

    Attributes
    ----------
    name : str
        Column name (``cosim-jacobi``).
    description : str
        What the master is and how it is configured.
    features : frozenset of str
        What it can express (keys of :data:`FEATURES`).
    tags : frozenset of str or None
        A variant (``cosim-jacobi-iterate``) runs only on cases with one of
        these tags; None: on every case.
    """

    name = "?"
    description = ""
    features: frozenset[str] = frozenset()
    tags: frozenset[str] | None = None
    #: why a feature is missing (feature -> reason), for the "not supported" note
    missing_reasons: dict[str, str] = {}

    def applies(self, case: Case) -> bool:
        return self.tags is None or bool(self.tags & case.tags)

    def unsupported(self, case: Case) -> str | None:
        """The reason this master cannot express ``case``, or None."""
        missing = sorted(case.needs_all - self.features)
        if not missing:
            return None
        return "; ".join(self.missing_reasons.get(f, f"no {FEATURES[f]}") for f in missing)

    def prepare(self, log=print) -> str | None:
        """Called once before the master's first case, outside the case timeouts
        (cofmupy makes its venv here); None when ready, else why the master is
        unavailable (its cells become "not supported" with that reason)."""
        return None

    def env(self, case: Case) -> dict[str, str]:
        """Extra environment variables for the worker process."""
        return {}

    def run(self, case: Case, h: float, workdir: Path) -> Run:
        raise NotImplementedError


def all_masters() -> list[Master]:
    out: list[Master] = []
    for mod in MODULES:
        out.extend(importlib.import_module(f"{__name__}.{mod}").MASTERS)
    return out


def load(name: str) -> Master:
    for m in all_masters():
        if m.name == name:
            return m
    raise KeyError(f"unknown master {name!r}; known: {', '.join(m.name for m in all_masters())}")
