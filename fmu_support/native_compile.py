"""Compiling the native FMUs: the C compiler, the FMI headers, the project's C sources, the
compile cache and the checks of a built binary (no Python symbols, only FMI exports, Windows
system DLLs only).

Build-time only (needs gcc or cc, fmpy for its FMI headers).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import warnings
from pathlib import Path
from typing import Iterable, Optional, Sequence

from fmu_support import cross  # the platforms and their compilers and flags
from fmu_support.native_codegen import NativeBuildError, NativeBuildWarning

__all__ = ["NATIVE_DIR", "CFLAGS", "find_c_compiler", "fmi_headers_dir", "model_sources", "common_sources",
           "headers_in", "compile_native_library", "compile_cached", "check_binary"]

ROOT = Path(__file__).resolve().parent.parent
NATIVE_DIR = ROOT / "native"
CFLAGS = list(cross.LINUX_FLAGS)


def find_c_compiler() -> Optional[str]:
    """The C compiler to use ($CC, gcc, cc, clang) or None when the machine has none."""
    for cand in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


def fmi_headers_dir() -> Path:
    """fmpy's folder of FMI 2.0/3.0 headers (``fmpy/c-code``)."""
    import fmpy

    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise NativeBuildError(f"fmpy's FMI headers not found in {d}")
    return d


def model_sources(name: str) -> list[Path]:
    """``native/models/<name>.c`` as the c_sources list (empty when the model has no C file)."""
    p = NATIVE_DIR / "models" / f"{name}.c"
    return [p] if p.is_file() else []


def common_sources() -> list[Path]:
    """Every ``native/common/*.c`` (linked into every native FMU)."""
    return sorted((NATIVE_DIR / "common").glob("*.c"))


def headers_in(dirs: Iterable[Path]) -> list[Path]:
    """The ``*.h`` of each folder, folder by folder, sorted by name within one."""
    out = []
    for d in dirs:
        out.extend(sorted(Path(d).glob("*.h")))
    return out


def compile_native_library(sources: Sequence[Path], out: Path, include_dirs: Sequence[Path], *,
                           cc: Optional[str] = None, extra_flags: Sequence[str] = (),
                           flags: Optional[Sequence[str]] = None) -> Path:
    """Compile ``sources`` into the shared library ``out`` with the project's flags (and -lm).

    ``flags`` default: the Linux flags (``CFLAGS``); a cross build passes its target's
    (``fmu_support.cross``). Also usable by tests to build a model without any FMI layer
    (give the model, its test accessor and ``native/common/*.c``; include
    ``native/include`` and ``native/common``).
    """
    cc = cc or find_c_compiler()
    if not cc:
        raise NativeBuildError("no C compiler (gcc, cc, clang or $CC) found")
    cmd = [cc, *(CFLAGS if flags is None else flags), *extra_flags, *[f"-I{d}" for d in include_dirs], "-o",
           str(out), *[str(s) for s in sources], "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    if res.returncode != 0:
        raise NativeBuildError(f"compiling {out.name} failed:\n$ {' '.join(cmd)}\n{res.stderr}")
    if "warning:" in res.stderr:
        warnings.warn(f"compiling {out.name}: the compiler warned:\n{res.stderr}", NativeBuildWarning, stacklevel=2)
    return out


def compile_cached(sources: Sequence[Path], out: Path, src_dir: Path, target: "cross.Target" = cross.HOST) -> None:
    """`compile_native_library` of the flat ``sources/`` folder for ``target``, cached by content.

    The key is the compiler, the flags and every file of ``src_dir`` (names and bytes),
    so an unchanged model is not recompiled (``$FMU_SUPPORT_CACHE`` or
    ``~/.cache/fmu_support/native``; ``QF_NO_BUILD_CACHE=1`` turns the cache off).
    """
    cc = find_c_compiler() if target is cross.HOST else target.compiler()
    if not cc:
        raise NativeBuildError(f"no C compiler for {target.key} found (Debian package {target.package})")
    flags = CFLAGS if target is cross.HOST else list(target.flags)
    from fmu_support.build import _cache_dir

    h = hashlib.sha256("\0".join([cc, *flags, *map(str, [s.name for s in sources])]).encode())
    for f in sorted(src_dir.iterdir()):
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    cached = _cache_dir() / "native" / f"{out.stem}_{h.hexdigest()[:24]}{target.suffix}"
    if os.environ.get("QF_NO_BUILD_CACHE") != "1" and cached.is_file():
        shutil.copyfile(cached, out)
        return
    compile_native_library(sources, out, [src_dir], cc=cc, flags=flags)
    try:
        cached.parent.mkdir(parents=True, exist_ok=True)
        tmp = cached.with_suffix(f".{os.getpid()}.tmp")
        shutil.copyfile(out, tmp)
        os.replace(tmp, cached)  # atomic: concurrent builds never see a half-written file
    except OSError:
        pass  # a read-only cache only costs time


def _check_no_python_symbols(so: Path) -> None:
    nm = shutil.which("nm")
    if not nm:
        return
    res = subprocess.run([nm, "-D", "--undefined-only", str(so)], capture_output=True, text=True, timeout=60)
    bad = [ln.split()[-1] for ln in res.stdout.splitlines() if ln.split() and ln.split()[-1].startswith("Py")]
    if bad:
        raise NativeBuildError(f"{so.name} needs Python symbols ({', '.join(bad[:5])}): a native FMU must not "
                               "link libpython")


def _check_exports(so: Path, prefix: str) -> None:
    nm = shutil.which("nm")
    if not nm:
        return
    res = subprocess.run([nm, "-D", "--defined-only", str(so)], capture_output=True, text=True, timeout=60)
    other = [ln.split()[-1] for ln in res.stdout.splitlines()
             if len(ln.split()) >= 3 and ln.split()[1] in "TDBRV" and not ln.split()[-1].startswith(prefix)
             and not ln.split()[-1].startswith("_")]
    if other:
        raise NativeBuildError(f"{so.name} exports symbols other than {prefix}*: {', '.join(other[:8])}")


def check_binary(lib: Path, target: "cross.Target", fmi_version: int, model_identifier: str) -> None:
    """A built FMU binary links no libpython and exports only ``fmi<version>*`` (ELF), or imports
    only Windows system DLLs (PE); `NativeBuildError` otherwise."""
    if target.suffix == ".so":
        _check_no_python_symbols(lib)
        _check_exports(lib, f"fmi{fmi_version}")
    else:
        foreign = cross.check_windows_imports(lib)
        if foreign:
            raise NativeBuildError(f"{model_identifier} ({target.folder(fmi_version)}): {lib.name} imports "
                                   f"{', '.join(foreign)}, which a bare Windows lacks (only Windows system DLLs "
                                   "are allowed)")
