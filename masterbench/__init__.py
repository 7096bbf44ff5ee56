"""masterbench: score co-simulation masters on FMUs with exactly known answers.

``python -m masterbench [--masters ...] [--cases ...] --out DIR`` runs every
case (``masterbench/cases/``: native C FMUs, an SSP system file, a closed-form
reference and a pass criterion) on every master (``masterbench/masters/``:
one adapter file each) and writes ``DIR/summary.json``, ``DIR/summary.md``
and ``DIR/index.html``.  See :mod:`masterbench.suite`.
"""
from .case import Case, Run, Score

__all__ = ["Case", "Run", "Score"]
