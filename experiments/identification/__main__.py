"""``python -m experiments.identification [--force] [--plots DIR]``: the tables and the AIC orders."""

from __future__ import annotations

from pathlib import Path

from .cache import identify
from .plots import plot_global
from .tables import format_arx_order_table, format_tables


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="Identification experiments, models and Tables 2-4")
    ap.add_argument("--force", action="store_true", help="recompute even if cached")
    ap.add_argument("--runner", default="inprocess", choices=("inprocess", "cosim"))
    ap.add_argument("--plots", type=Path, default=None, help="write the global-test PNG plots here")
    args = ap.parse_args(argv)
    ident = identify(force=args.force, runner=args.runner, verbose=True)
    print(ident.summary())
    print(format_arx_order_table(ident.arx_orders, top=10))
    print(format_tables(ident.tables))
    if args.plots:
        for p in plot_global(ident, args.plots):
            print("wrote", p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
