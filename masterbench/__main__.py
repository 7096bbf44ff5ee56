"""``python -m masterbench [--masters ...] [--cases ...] --out DIR``: run the master benchmark.

Builds the suite's FMUs first if ``--fmus`` (default ``fmus/masterbench``)
lacks them.  Writes ``DIR/summary.json``, ``DIR/summary.md``,
``DIR/index.html`` and, per case and master, the runs under ``DIR/runs/``.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .build import DEFAULT_DEST, build
from .cases import NAMES, load as load_case
from .masters import all_masters
from .report import write
from .suite import run_suite


def main(argv: list[str] | None = None) -> int:
    masters = all_masters()
    ap = argparse.ArgumentParser(prog="python -m masterbench", description=__doc__.splitlines()[0])
    ap.add_argument("--masters", nargs="+", metavar="NAME",
                    help=f"masters (default all): {', '.join(m.name for m in masters)}; "
                         "a name ending in '*' selects a family (cosim*)")
    ap.add_argument("--cases", nargs="+", metavar="NAME", help=f"cases (default all): {', '.join(NAMES)}")
    ap.add_argument("--out", type=Path, default=Path("out/masterbench"), help="output folder")
    ap.add_argument("--fmus", type=Path, default=DEFAULT_DEST, help="the suite's FMUs and SSPs")
    ap.add_argument("--list", action="store_true", help="list cases and masters and exit")
    args = ap.parse_args(argv)
    if args.list:
        for n in NAMES:
            print(f"case   {n:26s} {load_case(n).title}")
        for m in masters:
            print(f"master {m.name:26s} {m.description}")
        return 0
    if args.masters:
        chosen = []
        for pat in args.masters:
            hit = [m for m in masters if (m.name.startswith(pat[:-1]) if pat.endswith("*") else m.name == pat)]
            if not hit:
                ap.error(f"unknown master {pat!r}; known: {', '.join(m.name for m in masters)}")
            chosen += [m for m in hit if m not in chosen]
        masters = chosen
    unknown = sorted(set(args.cases or ()) - set(NAMES))
    if unknown:
        ap.error(f"unknown case(s) {', '.join(unknown)}; known: {', '.join(NAMES)}")
    cases = [load_case(n) for n in (args.cases or NAMES)]
    missing = [c.name for c in cases if not (args.fmus / f"{c.name}.ssp").is_file()]
    if missing:
        print(f"building the suite into {args.fmus} (missing: {', '.join(missing)})")
        build(args.fmus, [c.name for c in cases], quiet=True)
    t0 = time.perf_counter()
    results = run_suite(cases, masters, args.out, args.fmus.resolve())
    write(results, masters, args.out)
    n = {s: sum(1 for r in results for sc in r.scores.values() if sc.status == s)
         for s in ("pass", "fail", "not supported")}
    print(f"masterbench: {len(cases)} cases x {len(masters)} masters in {time.perf_counter() - t0:.0f} s: "
          f"{n['pass']} pass, {n['fail']} fail, {n['not supported']} not supported; "
          f"{args.out / 'index.html'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
