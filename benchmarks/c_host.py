"""Minimal Python-free FMI hosts (``benchmarks/fmi2_host.c``, ``benchmarks/fmi3_host.c``) and their plan.

A host is what a user's own C importer does: load each FMU's binary (dlopen or
LoadLibrary), call the FMI 2.0 or 3.0 Co-Simulation functions, step the
components one after another (Gauss-Seidel). :func:`write_plan` turns a system
into the host's plan with cosim's reader and stepping order, so the host runs
exactly what our master runs; the tests check that both give the same
trajectories and the flight benchmark times it.

The hosts build for this machine (``target="native"``) and cross-compiled for
x86-64 Windows (``"win64"``, mingw-w64, run under Wine) and ARM Linux
(``"aarch64"``, run under QEMU user mode): :func:`build_host`, :func:`run_host`.
:func:`missing_tools` says which Debian package a target lacks.
"""
from __future__ import annotations

import atexit
import os
import shutil
import subprocess
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path, PureWindowsPath

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "fmi2_host.c"  # kept for callers of the FMI 2.0 host
SOURCES = {2: HERE / "fmi2_host.c", 3: HERE / "fmi3_host.c"}
_TYPE_KIND = {"Real": "r", "Integer": "i", "Enumeration": "i", "Boolean": "b", "String": "s",
              "Float64": "r", "Int32": "i"}
_FMI3_KINDS = {"Float64", "Int32", "Boolean", "String"}  # what fmi3_host.c sets


@dataclass(frozen=True)
class Target:
    """How to compile a host for one platform and run it here."""

    name: str
    cc: tuple[str, ...]            # compiler names, first found is used
    cc_package: str                # Debian package of the compiler
    flags: tuple[str, ...]         # link flags after the source
    runner: tuple[str, ...] = ()   # emulator names ("" = run directly)
    runner_package: str = ""
    exe_suffix: str = ""
    #: the FMUs' binaries folder the host loads, by FMI version
    platform: tuple[tuple[int, str], ...] = ()


TARGETS = {
    "native": Target("native", ("cc", "gcc"), "gcc", ("-ldl",),
                     platform=((2, "linux64"), (3, "x86_64-linux"))),
    # static: the .exe imports only Windows system DLLs (KERNEL32, msvcrt), no libgcc/libwinpthread
    "win64": Target("win64", ("x86_64-w64-mingw32-gcc",), "gcc-mingw-w64-x86-64", ("-static", "-static-libgcc"),
                    runner=("wine64", "/usr/lib/wine/wine64", "wine"), runner_package="wine64",
                    exe_suffix=".exe", platform=((2, "win64"), (3, "x86_64-windows"))),
    # static: qemu needs no ARM loader for the host; the FMU's .so is dlopened with the ARM glibc of -L
    "aarch64": Target("aarch64", ("aarch64-linux-gnu-gcc",), "gcc-aarch64-linux-gnu", ("-static", "-ldl"),
                      runner=("qemu-aarch64", "qemu-aarch64-static"), runner_package="qemu-user",
                      platform=((3, "aarch64-linux"),)),
}
#: the ARM sysroot qemu-aarch64 reads shared libraries from (Debian's libc6-arm64-cross)
AARCH64_SYSROOT = Path("/usr/aarch64-linux-gnu")


def _which(names) -> str | None:
    for n in names:
        p = shutil.which(n) if "/" not in n else (n if os.access(n, os.X_OK) else None)
        if p:
            return p
    return None


def find_cc(target: str = "native") -> str | None:
    """The C compiler for ``target`` ("native": the system's cc), or None."""
    return _which(TARGETS[target].cc)


def find_runner(target: str) -> list[str] | None:
    """The command prefix that runs a ``target`` executable here ([] = directly), or None."""
    t = TARGETS[target]
    if not t.runner:
        return []
    exe = _which(t.runner)
    if exe is None:
        return None
    if target == "aarch64":
        return [exe, "-L", str(AARCH64_SYSROOT)]
    return [exe]


def platform_folder(target: str, fmi_version: int) -> str:
    """The ``binaries/`` folder the ``target`` host of ``fmi_version`` loads."""
    folders = dict(TARGETS[target].platform)
    if fmi_version not in folders:
        raise ValueError(f"no FMI {fmi_version} platform for target {target!r} "
                         f"(FMI 2.0 names no ARM platform)")
    return folders[fmi_version]


def missing_tools(target: str, *, run: bool = True) -> str | None:
    """Why a ``target`` host cannot be built (and, with ``run``, run) here, naming the Debian
    package to install; None when everything is there."""
    t = TARGETS[target]
    missing = []
    if find_cc(target) is None:
        missing.append(f"{'/'.join(t.cc)} (Debian package {t.cc_package})")
    if run and find_runner(target) is None:
        missing.append(f"{t.runner[0]} (Debian package {t.runner_package})")
    if run and target == "aarch64" and not (AARCH64_SYSROOT / "lib" / "libc.so.6").exists():
        missing.append(f"{AARCH64_SYSROOT}/lib/libc.so.6 (Debian package libc6-arm64-cross)")
    if not missing:
        return None
    return f"{target} host: missing " + ", ".join(missing)


def fmpy_headers() -> Path:
    """fmpy's copy of the FMI 2.0 and 3.0 headers."""
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def build_host(exe: Path, fmi_version: int = 2, target: str = "native") -> Path:
    """Compile the FMI ``fmi_version`` host for ``target`` against fmpy's headers into ``exe``.

    ``target`` is "native" (this machine), "win64" (x86-64 Windows, mingw-w64, static)
    or "aarch64" (ARM Linux, static). Returns the executable: ``exe``, with ".exe"
    appended for Windows when it lacks it (Wine runs only .exe files). Raises
    RuntimeError naming the Debian package when the compiler is missing.
    """
    if fmi_version not in SOURCES:
        raise ValueError(f"fmi_version must be 2 or 3, not {fmi_version!r}")
    t = TARGETS[target]
    exe = Path(exe)
    if t.exe_suffix and exe.suffix.lower() != t.exe_suffix:
        exe = exe.with_name(exe.name + t.exe_suffix)
    cc = find_cc(target)
    if cc is None:
        raise RuntimeError(f"no C compiler for target {target!r} ({'/'.join(t.cc)}, Debian package "
                           f"{t.cc_package}): the C host cannot be built")
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{fmpy_headers()}",
                    str(SOURCES[fmi_version]), *t.flags, "-o", str(exe)], check=True,
                   capture_output=target == "aarch64")  # static dlopen warns at link time; not an error
    return exe


_wine_prefixes: list[Path] = []
_wine_servers: set[str] = set()


def _wineserver() -> str | None:
    return _which(("wineserver", "/usr/lib/wine/wineserver64", "/usr/lib/wine/wineserver"))


def wine_env(prefix: Path | None = None, base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for Wine: no debug output, no Mono/Gecko installer, a private WINEPREFIX
    (a temporary folder made once per process and removed at exit unless ``prefix`` is given)."""
    if prefix is None:
        if not _wine_prefixes:
            _wine_prefixes.append(Path(tempfile.mkdtemp(prefix="cosim-wine-")))
            atexit.register(stop_wine)
        prefix = _wine_prefixes[0]
    env = dict(os.environ if base is None else base)
    env.update(WINEDEBUG="-all", WINEPREFIX=str(prefix), WINEDLLOVERRIDES="mscoree,mshtml=")
    return env


def _keep_wineserver(env: dict[str, str]) -> None:
    """Start a persistent wineserver for our temporary prefix once (stopped at exit): without
    it, each run starts Wine's server and services again (about 1 s). A caller's own
    WINEPREFIX is left alone."""
    prefix, server = env["WINEPREFIX"], _wineserver()
    if prefix in _wine_servers or server is None or prefix not in map(str, _wine_prefixes):
        return
    _wine_servers.add(prefix)
    quiet = dict(env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                 timeout=300, check=False)
    # wineserver -p forks into the background and returns; it holds none of our pipes
    subprocess.run([server, "-p"], **quiet)
    # make the prefix now (about 5 to 10 s, once), not inside the first host run and its stderr
    subprocess.run([*find_runner("win64"), "wineboot", "--init"], **quiet)


def stop_wine() -> None:
    """Stop the wineservers :func:`run_host` kept and remove our temporary prefixes (also at exit)."""
    server = _wineserver()
    for prefix in {*_wine_servers, *map(str, _wine_prefixes)}:
        if server:  # stops the wineserver (and Wine's services) of this prefix only
            subprocess.run([server, "-k"], env={**os.environ, "WINEPREFIX": prefix}, capture_output=True,
                           timeout=30, check=False)
    for p in _wine_prefixes:
        shutil.rmtree(p, ignore_errors=True)
    _wine_prefixes.clear()
    _wine_servers.clear()


def host_path(path: Path | str, target: str = "native") -> str:
    """``path`` as the ``target`` host reads it: for Windows the Wine drive Z: (which maps
    to /), e.g. ``Z:\\tmp\\x``; unchanged elsewhere."""
    path = Path(path).resolve()
    if target == "win64":
        return str(PureWindowsPath("Z:\\", *path.parts[1:]))
    return str(path)


def run_host(exe: Path, plan: Path, target: str = "native", args: tuple[str, ...] = (),
             env: dict[str, str] | None = None, timeout: float = 600, cwd: Path | None = None,
             check: bool = False) -> subprocess.CompletedProcess:
    """Run a host built for ``target`` on ``plan``: directly, under Wine (:func:`wine_env`)
    or under qemu-aarch64 (``-L`` the ARM sysroot).

    Returns the CompletedProcess (text output). Raises RuntimeError naming the Debian
    package when the emulator is missing.
    """
    runner = find_runner(target)
    if runner is None:
        raise RuntimeError(missing_tools(target) or f"cannot run {target} executables")
    cmd = [*runner, str(exe), host_path(plan, target), *args]
    if target != "win64":
        return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout, cwd=cwd,
                              check=check)
    env = wine_env(base=env) if env is None or "WINEPREFIX" not in env else env
    _keep_wineserver(env)
    # Output to files, not pipes: Wine's services inherit the host's handles and outlive it,
    # so a pipe would not reach end-of-file until the wineserver exits.
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        proc = subprocess.run(cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=err, env=env,
                              timeout=timeout, cwd=cwd)
        out.seek(0)
        err.seek(0)
        result = subprocess.CompletedProcess(cmd, proc.returncode, out.read().decode(errors="replace"),
                                             err.read().decode(errors="replace"))
    if check:
        result.check_returncode()
    return result


def parse_rows(stdout: str):
    """The host's CSV output as a (rows, 1 + slots) float array."""
    import numpy as np

    return np.array([[float(x) for x in line.split(",")] for line in stdout.splitlines() if line])


def write_plan(system, fmu_dir: Path, work: Path, n_steps: int, fmi_version: int | None = None,
               target: str = "native") -> tuple[Path, list[str]]:
    """The host's plan for ``system`` on the FMUs of ``fmu_dir`` (unzipped under ``work``).

    ``fmi_version`` (2 or 3; None: the FMUs') must be that of every FMU: FMI 3.0
    parameters are Float64, Int32, Boolean or String. ``target`` writes the
    folders as that host reads them (:func:`host_path`). Returns the plan file
    and the names (``component.output``) of the host's CSV columns after ``time``.
    """
    from cosim.fmuinfo import fmu_info
    from cosim.graph import stepping_order

    infos = {c.name: fmu_info(Path(fmu_dir) / c.source.name) for c in system.components}
    versions = {name: i.fmi_major for name, i in infos.items()}
    if fmi_version is None:
        fmi_version = next(iter(versions.values()))
    wrong = {n: v for n, v in versions.items() if v != fmi_version}
    if wrong:
        raise ValueError(f"plan for the FMI {fmi_version} host: components {wrong} are of another FMI version")
    order = stepping_order([c.name for c in system.components], infos, system.connections, label=system.label)
    slots: dict[str, int] = {}
    for c in system.components:
        for out in infos[c.name].outputs:
            slots[f"{c.name}.{out}"] = len(slots)
    feeds = {(k.end_element, k.end_connector): f"{k.start_element}.{k.start_connector}" for k in system.connections}
    lines = [f"step {system.step_size!r}", f"steps {n_steps}", f"slots {len(slots)}"]
    real = "Float64" if fmi_version == 3 else "Real"
    for name in order:
        comp, info = system.component(name), infos[name]
        unzip = Path(work) / name
        with zipfile.ZipFile(Path(fmu_dir) / comp.source.name) as z:
            z.extractall(unzip)
        lines.append(f"component {name} {host_path(unzip, target)} {info.model_identifier} "
                     f"{info.model_description.guid}")
        for pname, value in comp.parameters.items():
            v = info.variables[pname]
            if fmi_version == 3 and v.type not in _FMI3_KINDS:
                raise ValueError(f"{name}.{pname}: the FMI 3.0 host sets no {v.type} parameter")
            kind = _TYPE_KIND[v.type]
            text = str(int(value)) if kind == "b" else (repr(float(value)) if kind == "r" else str(value))
            lines.append(f"param {kind} {v.value_reference} {text}")
        for port in (*info.inputs, *info.outputs):
            if info.variables[port].type != real:
                raise ValueError(f"{name}.{port} is {info.variables[port].type}: the host exchanges {real} only")
        for inp in info.inputs:
            src = feeds.get((name, inp))
            if src is not None:
                lines.append(f"in {info.variables[inp].value_reference} {slots[src]}")
        for out in info.outputs:
            lines.append(f"out {info.variables[out].value_reference} {slots[f'{name}.{out}']}")
    plan = Path(work) / "plan.txt"
    plan.write_text("\n".join(lines) + "\n")
    return plan, list(slots)


def time_host(exe: Path, plan: Path, env: dict[str, str] | None = None,
              target: str = "native") -> tuple[float, float]:
    """Run the host with ``--time``: (initialization, stepping) wall-clock seconds."""
    out = run_host(exe, plan, target, ("--time",), env=env, check=True)
    words = out.stdout.split()
    return float(words[1]), float(words[3])
