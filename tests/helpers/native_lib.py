"""C sources compiled with the native FMUs' flags into a shared library, for ctypes tests."""
from __future__ import annotations

import ctypes
import subprocess
from pathlib import Path

from helpers import ROOT

NATIVE = ROOT / "native"
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Werror"]


def build_native_lib(out: Path, sources: list[Path], extra: str = "", name: str = "libtest.so") -> ctypes.CDLL:
    """Compile ``sources`` (+ C text ``extra``) with the native flags into a shared library."""
    out.mkdir(parents=True, exist_ok=True)
    srcs = [str(s) for s in sources]
    if extra:
        (out / "extra.c").write_text(extra)
        srcs.append(str(out / "extra.c"))
    lib = out / name
    cmd = ["gcc", *CFLAGS, "-shared", "-I", str(NATIVE / "common"), "-I", str(NATIVE / "include"),
           "-I", str(NATIVE / "models"),
           "-o", str(lib), *srcs, "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, f"{' '.join(cmd)}\n{r.stdout}\n{r.stderr}"
    return ctypes.CDLL(str(lib))
