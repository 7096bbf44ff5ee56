"""This project's master (cosim), Gauss-Seidel: ``cosim-gauss-seidel`` and its
variants ``cosim-gauss-seidel-iterate`` (algebraic-loop cases),
``cosim-gauss-seidel-retry`` (discard cases) and
``cosim-gauss-seidel-watchdog`` (``call_timeout=1``; blocking cases)."""
from __future__ import annotations

from ._cosim import CosimMaster

MASTERS = [
    CosimMaster("cosim-gauss-seidel", "gauss-seidel"),
    CosimMaster("cosim-gauss-seidel-iterate", "gauss-seidel", options={"algebraic_loops": "iterate"},
                tags=frozenset({"algebraic-loop"})),
    CosimMaster("cosim-gauss-seidel-retry", "gauss-seidel", options={"on_discard": "retry"},
                features=frozenset({"rollback"}), tags=frozenset({"discard"})),
    CosimMaster("cosim-gauss-seidel-watchdog", "gauss-seidel", options={"call_timeout": 1.0},
                tags=frozenset({"blocking"})),
]
