"""The platforms a native FMU carries binaries for, and how each is compiled.

Every native FMU carries x86-64 Linux binaries (built with the system C compiler);
where Debian's cross compilers are installed it also carries

* x86-64 Windows (``gcc-mingw-w64-x86-64``): FMI 2.0 ``binaries/win64``, FMI 3.0
  ``binaries/x86_64-windows``; ``-static-libgcc``, and the DLL must import only Windows
  system DLLs (checked with objdump: KERNEL32, msvcrt, the Universal CRT), so it loads
  on a bare Windows;
* ARM64 Linux (``gcc-aarch64-linux-gnu``), FMI 3.0 only: ``binaries/aarch64-linux``.
  FMI 2.0 names no ARM platform (fmpy maps ``linux64`` to whatever machine it runs on),
  so no ARM code goes into an FMI 2.0 FMU.

``targets(fmi_version)`` lists the platforms this machine can build, ``skipped`` the ones
it cannot with the Debian package that would make them; ``sources/`` in every FMU
rebuilds it anywhere else (macOS, 32-bit, ...). ``QF_PLATFORMS=host`` (or a comma list of
``host``, ``win64``, ``aarch64``) limits a build to those platforms (the test suite's own
small FMUs are built for the host only).
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Target", "targets", "skipped", "check_windows_imports", "HOST", "WIN64", "AARCH64",
           "WINDOWS_SYSTEM_DLLS", "LINUX_FLAGS"]

#: DLLs every Windows has (lower case); a win64 binary may import only these
WINDOWS_SYSTEM_DLLS = {"kernel32.dll", "msvcrt.dll", "user32.dll", "advapi32.dll", "ntdll.dll"}
_UCRT = re.compile(r"^api-ms-win-[a-z0-9-]+\.dll$")


@dataclass(frozen=True)
class Target:
    """One platform: its folder names, compiler and file suffix."""

    key: str  # "host", "win64", "aarch64"
    fmi2_dir: str | None  # binaries/<this> in FMI 2.0, or None when FMI 2.0 has no such platform
    fmi3_dir: str
    compilers: tuple[str, ...]  # candidates, first found wins ($CC for the host)
    suffix: str
    flags: tuple[str, ...]
    package: str  # the Debian package with the compiler

    def folder(self, fmi_version: int) -> str | None:
        return self.fmi2_dir if fmi_version == 2 else self.fmi3_dir

    def compiler(self) -> str | None:
        cands = ((os.environ.get("CC"),) if self.key == "host" else ()) + self.compilers
        for c in cands:
            if c and shutil.which(c):
                return shutil.which(c)
        return None


#: the flags of every Linux build (the project's: -O2, no -ffast-math, only fmi* exported)
LINUX_FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-fvisibility=hidden")
HOST = Target("host", "linux64", "x86_64-linux", ("gcc", "cc", "clang"), ".so", LINUX_FLAGS, "gcc")
#: Windows: libgcc linked in (no libgcc DLL beside the FMU); mingw's own C99 printf, so messages
#: print numbers and %zu like Linux (msvcrt's printf does neither); dllexport picks the exports
WIN64 = Target("win64", "win64", "x86_64-windows", ("x86_64-w64-mingw32-gcc",), ".dll",
               ("-std=c99", "-O2", "-shared", "-Wall", "-Wextra", "-static-libgcc", "-D__USE_MINGW_ANSI_STDIO=1"),
               "gcc-mingw-w64-x86-64")
AARCH64 = Target("aarch64", None, "aarch64-linux", ("aarch64-linux-gnu-gcc",), ".so", LINUX_FLAGS,
                 "gcc-aarch64-linux-gnu")
ALL = (HOST, WIN64, AARCH64)


def _wanted(t: Target, fmi_version: int) -> bool:
    if t.folder(fmi_version) is None:
        return False
    only = os.environ.get("QF_PLATFORMS")  # e.g. "host" to build x86-64 Linux only (faster local builds)
    return only is None or t.key in {p.strip() for p in only.split(",")}


def targets(fmi_version: int) -> list[Target]:
    """The platforms this machine builds for an FMI ``fmi_version`` FMU (the host first)."""
    return [t for t in ALL if _wanted(t, fmi_version) and (t is HOST or t.compiler())]


def skipped(fmi_version: int) -> list[Target]:
    """The platforms an FMI ``fmi_version`` FMU could carry but this machine cannot build."""
    return [t for t in ALL if _wanted(t, fmi_version) and t is not HOST and not t.compiler()]


def check_windows_imports(dll: Path) -> list[str]:
    """The DLLs ``dll`` imports that are not Windows system DLLs (empty = fine).

    Raises RuntimeError when objdump cannot read it."""
    objdump = shutil.which("x86_64-w64-mingw32-objdump") or shutil.which("objdump")
    if not objdump:
        raise RuntimeError("no objdump to read the DLL's imports (Debian binutils-mingw-w64-x86-64)")
    res = subprocess.run([objdump, "-p", str(dll)], capture_output=True, text=True, timeout=60)
    if res.returncode != 0:
        raise RuntimeError(f"objdump -p {dll.name} failed: {res.stderr.strip()}")
    names = re.findall(r"DLL Name:\s*(\S+)", res.stdout)
    return [n for n in names if n.lower() not in WINDOWS_SYSTEM_DLLS and not _UCRT.match(n.lower())]
