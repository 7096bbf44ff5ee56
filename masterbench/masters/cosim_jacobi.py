"""This project's master (cosim), Jacobi: ``cosim-jacobi`` and its variants
``cosim-jacobi-iterate`` (algebraic loops iterated; on algebraic-loop cases)
and ``cosim-jacobi-retry`` (discarded steps retried from saved states; on
discard cases)."""
from __future__ import annotations

from ._cosim import CosimMaster

MASTERS = [
    CosimMaster("cosim-jacobi", "jacobi"),
    CosimMaster("cosim-jacobi-iterate", "jacobi", options={"algebraic_loops": "iterate"},
                tags=frozenset({"algebraic-loop"})),
    CosimMaster("cosim-jacobi-retry", "jacobi", options={"on_discard": "retry"},
                features=frozenset({"rollback"}), tags=frozenset({"discard"})),
]
