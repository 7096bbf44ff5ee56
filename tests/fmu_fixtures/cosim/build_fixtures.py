"""Build the cosim test fixture FMUs: ``python build_fixtures.py DEST``.

Run in a subprocess by the tests, so that the fixture modules imported by
pythonfmu's builder do not sit in the test process's ``sys.modules``.
"""
import sys
from pathlib import Path

from pythonfmu.builder import FmuBuilder

HERE = Path(__file__).resolve().parent
SCRIPTS = sorted(HERE.glob("cosim_fx_*.py"))


def main(dest: str) -> None:
    sys.path.insert(0, str(HERE))
    for script in SCRIPTS:
        FmuBuilder.build_FMU(script, dest=dest)


if __name__ == "__main__":
    main(sys.argv[1])
