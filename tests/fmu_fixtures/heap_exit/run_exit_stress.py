"""Reproduce the heap corruption at the exit of a C host running a pythonfmu FMU.

    python run_exit_stress.py [RUNS]

Builds HeapMinNumpy.fmu (a plain pythonfmu FMU whose module imports numpy)
twice, as pythonfmu writes it and with the project's status shim, compiles
c_host.c, and runs the C host RUNS times on each, with libpython preloaded
(LD_PRELOAD) and PYTHONPATH at the site-packages, as a C host needs.

Cause (pythonfmu 0.7.0, pythonfmu-export): the interpreter state is a global
``std::shared_ptr<PyState>`` released twice at exit: by its C++ static
destructor (an exit handler), then by the library's destructor function
``finalizePythonInterpreter`` (run by ``_dl_fini``), which reads the stale
pointer and decrements the use count inside the freed control block.  With
numpy imported the freed chunk sits in glibc's unsorted bin, the decrement
corrupts its links, and the next free aborts: ``free(): corrupted unsorted
chunks`` or ``corrupted double-linked list``.  valgrind shows it as an
invalid read in finalizePythonInterpreter of a 128-byte block allocated in
``pythonfmu::createInstance`` and freed in ``__run_exit_handlers``.
``dlclose`` does not help: the library has GNU unique symbols, so it is
NODELETE.  The status shim (fmu_support/status_shim.c) calls
finalizePythonInterpreter itself from an exit handler that runs before the
static destructor, so the pointer is reset while valid.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]


def c_host(dest: Path) -> Path:
    exe = dest / "c_host"
    subprocess.run([shutil.which("cc") or "gcc", "-O1", "-o", str(exe), str(HERE / "c_host.c"), "-ldl"], check=True)
    return exe


def build(dest: Path) -> tuple[Path, Path]:
    """(plain, shimmed) HeapMinNumpy.fmu, extracted; returns their directories."""
    sys.path.insert(0, str(ROOT))
    from pythonfmu.builder import FmuBuilder

    from fmu_support.build import _rewrite, compile_shim

    raw = Path(FmuBuilder.build_FMU(HERE / "heap_min_numpy.py", dest=dest))
    shimmed = dest / "shimmed.fmu"
    _rewrite(raw, shimmed, "HeapMinNumpy", compile_shim(), {})
    out = []
    for fmu, name in ((raw, "plain"), (shimmed, "shimmed")):
        d = dest / name
        with zipfile.ZipFile(fmu) as z:
            z.extractall(d)
        out.append(d)
    return out[0], out[1]


def run_host(exe: Path, fmu_dir: Path, *extra: str) -> subprocess.CompletedProcess:
    libpython = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    # a minimal environment: whether glibc notices the corruption depends on the
    # heap layout, which the environment changes (with Python's own LC_CTYPE,
    # for one, it goes unnoticed); the invalid write happens every time (valgrind)
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "LD_PRELOAD": str(libpython),
           "PYTHONPATH": sysconfig.get_paths()["purelib"]}
    md = (fmu_dir / "modelDescription.xml").read_text()
    guid = md.split('guid="', 1)[1].split('"', 1)[0]
    ident = md.split('modelIdentifier="', 1)[1].split('"', 1)[0]
    lib = fmu_dir / "binaries" / "linux64" / f"{ident}.so"
    return subprocess.run([str(exe), str(lib), guid, (fmu_dir / "resources").as_uri(), "1", "5", "0.01", *extra],
                          capture_output=True, text=True, env=env, timeout=120)


def main(runs: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        exe = c_host(tmp)
        plain, shimmed = build(tmp)
        for label, d in (("pythonfmu as built", plain), ("with the status shim", shimmed)):
            for extra in ((), ("dlclose",)):
                codes = [run_host(exe, d, *extra).returncode for _ in range(runs)]
                bad = sum(c != 0 for c in codes)
                print(f"{label:22s} {'dlclose' if extra else 'exit   '}: {bad}/{runs} runs aborted (codes {sorted(set(codes))})")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 5)
