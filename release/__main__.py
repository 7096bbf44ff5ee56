"""``python -m release [--out dist]``: write the release bundle (see :mod:`release`)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import ROOT, build_bundle


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m release", description=__doc__)
    ap.add_argument("--out", type=Path, default=ROOT / "dist", help="folder of the zip (default dist/)")
    ap.add_argument("--fmus", type=Path, default=ROOT / "fmus", help="what build_fmus.py wrote (default fmus/)")
    args = ap.parse_args(argv)
    try:
        path = build_bundle(args.out, args.fmus)
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
