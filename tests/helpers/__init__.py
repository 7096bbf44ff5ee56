"""Code the tests share; no tests here (pytest collects ``tests/test_*.py`` only).

``import helpers`` works from every test module: pytest puts ``tests/`` on ``sys.path``
(rootdir conftest, no ``__init__.py`` in ``tests/``). The modules:

* this package: paths, a clean subprocess environment, a shipped system on other FMUs;
* :mod:`helpers.fmi` - FMU instances through fmpy (FMI 2.0 / 3.0, by-name get/set) whose
  messages go to per-instance lists;
* :mod:`helpers.controller_fmus` - the testbed controller FMUs' shared checks (closed loop equals
  the core, state replay, damaged resources);
* :mod:`helpers.me_tolerance` - the ME-vs-CS tolerance of the plant tests (Richardson for RK4,
  a tighter CVode run);
* :mod:`helpers.native_lib`, :mod:`helpers.native_model` - C sources compiled into a library and
  driven through ctypes without an FMI layer;
* :mod:`helpers.native_host` - a raw ctypes FMI 2.0 / 3.0 host that never raises on a status;
* ``helpers/native_fuzz_worker.py`` - a script (one fuzz process per FMU), not imported.

Data and sources the tests build from stay beside them: ``tests/fmu_fixtures/`` (pythonfmu
scripts, build scripts), ``tests/native_fixtures/`` (C drivers and the layer's test model).
"""
from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TESTS = ROOT / "tests"


def clean_env() -> dict[str, str]:
    """os.environ without PYTHONPATH, VIRTUAL_ENV and PYTHONHOME (a child that must not see this venv)."""
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}


def system_with_fmus(path: Path, fmu_dir: Path):
    """Load a shipped system file with its FMU sources pointed at ``fmu_dir``."""
    import cosim

    system = cosim.load_system(path)
    for c in system.components:
        c.source = fmu_dir / c.source.name
    return system
