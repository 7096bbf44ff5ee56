"""Build an FMU from a ShellSlave script: pythonfmu + resources + status shim + validation.

Build-time only (imports pythonfmu's builder and fmpy); never imported inside an FMU.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import Iterable, Mapping, Optional, Union
from xml.etree import ElementTree

from .bundle import Bundle, BundleError, bundle_script, import_closure

__all__ = ["build_fmu", "bundled_modules", "FmuBuildError", "ShimUnavailableWarning", "compile_shim", "SHIM_SOURCE"]

PACKAGE_DIR = Path(__file__).resolve().parent
SHIM_SOURCE = PACKAGE_DIR / "status_shim.c"
#: Where the project packages an FMU script imports are found (besides the script's folder).
PROJECT_ROOT = PACKAGE_DIR.parent


class FmuBuildError(RuntimeError):
    """An FMU could not be built, or the built FMU is invalid (message lists every problem)."""


class ShimUnavailableWarning(UserWarning):
    """No C compiler: the FMU is built without the fmi2Error status shim."""


def _cache_dir() -> Path:
    env = os.environ.get("FMU_SUPPORT_CACHE")
    if env:
        return Path(env)
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return base / "fmu_support"


def compile_shim(cache_dir: Optional[Path] = None, cc: Optional[str] = None) -> Optional[Path]:
    """Compile ``status_shim.c`` (once per source and compiler) and return the ``.so`` path.

    Returns None if no C compiler is found or compilation fails (with a
    `ShimUnavailableWarning` saying why).
    """
    cc = cc or os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not cc:
        warnings.warn("no C compiler (cc/gcc/clang) found: FMUs are built without the status shim; "
                      "rejected inputs and model errors then return fmi2Discard/fmi2OK plus an error log, "
                      "not fmi2Error", ShimUnavailableWarning, stacklevel=3)
        return None
    source = SHIM_SOURCE.read_bytes()
    key = hashlib.sha256(source + cc.encode()).hexdigest()[:16]
    cache_dir = Path(cache_dir) if cache_dir is not None else _cache_dir()
    out = cache_dir / f"status_shim_{key}.so"
    if out.is_file():
        return out
    cache_dir.mkdir(parents=True, exist_ok=True)
    tmp = cache_dir / f".status_shim_{key}.{os.getpid()}.so"
    cmd = [cc, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", "-o", str(tmp), str(SHIM_SOURCE), "-ldl",
           "-lpthread"]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.SubprocessError) as e:
        warnings.warn(f"cannot run the C compiler ({' '.join(cmd)}): {e}; FMUs are built without the "
                      "status shim", ShimUnavailableWarning, stacklevel=3)
        return None
    if res.returncode != 0:
        warnings.warn(f"compiling the status shim failed ({' '.join(cmd)}):\n{res.stderr}\nFMUs are built "
                      "without the status shim", ShimUnavailableWarning, stacklevel=3)
        return None
    os.replace(tmp, out)  # atomic: concurrent builds never see a half-written file
    return out


def _linux_platform() -> bool:
    return sys.platform.startswith("linux") and sys.maxsize > 2**32


def build_fmu(
    script: Path,
    dest_dir: Path,
    source_roots: Iterable[Path] = (PROJECT_ROOT,),
    resource_files: Mapping[str, Union[Path, bytes]] = {},
    *,
    shim: bool = True,
    cache_dir: Optional[Path] = None,
    step_size: Optional[float] = None,
) -> Path:
    """Build ``<modelIdentifier>.fmu`` from a ShellSlave script into ``dest_dir``.

    Parameters
    ----------
    script
        The FMU script (``from fmu_support.shell import ShellSlave as Fmi2Slave``
        then ``class MyFmu(Fmi2Slave):``). Its file name is the Python module
        name inside the FMU: make it unique across FMUs (sys.modules is shared).
    dest_dir
        Output folder (created if needed).
    source_roots
        Folders holding the project packages the script imports (the
        script's own folder is searched first).  The FMU carries exactly the
        script's import closure over these packages, vendored under a package
        name of its own (:mod:`fmu_support.bundle`): FMUs in one process share
        ``sys.modules``, and must not share each other's modules.
    resource_files
        Extra files: ``{"relative/name.json": Path or bytes}`` put under
        ``resources/``; read at run time with `fmu_support.shell.read_resource_json`
        (``self.resources`` is that folder).
    shim
        Inject the fmi2Error status shim into ``binaries/linux64`` (needs a C
        compiler; without one a `ShimUnavailableWarning` is issued).
    step_size
        Written as ``<DefaultExperiment stepSize=...>`` (the model's natural
        communication step), so ``fmpy simulate X.fmu`` with no option runs it.

    Returns
    -------
    Path of the FMU.

    Raises
    ------
    FmuBuildError
        If pythonfmu fails, the script's imports cannot be bundled, a resource
        name clashes, or ``fmpy.validation.validate_fmu`` finds problems (all listed).
    """
    from pythonfmu.builder import FmuBuilder
    from fmpy.validation import validate_fmu

    script = Path(script).resolve()
    dest_dir = Path(dest_dir).resolve()
    dest_dir.mkdir(parents=True, exist_ok=True)
    roots = _roots(script, source_roots)
    try:
        bundle = bundle_script(script, roots)
    except BundleError as e:
        raise FmuBuildError(f"{script.name}: its modules cannot be bundled: {e}") from e

    _forget_stale_module(script)
    with tempfile.TemporaryDirectory(prefix="fmu_support_") as tmp:
        tmp = Path(tmp)
        raw = _pythonfmu_build(FmuBuilder, script, tmp)
        model_identifier = raw.stem
        shim_so = compile_shim(cache_dir) if (shim and _linux_platform()) else None
        out = dest_dir / raw.name
        tmp_out = tmp / ("final_" + raw.name)
        _rewrite(raw, tmp_out, model_identifier, shim_so, resource_files, step_size, bundle)
        problems = validate_fmu(str(tmp_out))
        if problems:
            listing = "\n  - ".join(problems)
            raise FmuBuildError(f"{raw.name} (from {script}) fails fmpy validation:\n  - {listing}")
        shutil.move(str(tmp_out), out)
    return out


def _pythonfmu_build(builder, script: Path, tmp: Path) -> Path:
    """pythonfmu's FMU of ``script`` in ``tmp`` (before :func:`_rewrite`); refused without binaries.

    ``builder`` is ``pythonfmu.builder.FmuBuilder``, imported by the caller before anything
    else (see the message below).
    """
    try:
        raw = Path(builder.build_FMU(script, dest=tmp, project_files=[],
                                     canGetAndSetFMUstate=True, canSerializeFMUstate=True))
    except Exception as e:
        raise FmuBuildError(f"pythonfmu could not build {script}: {type(e).__name__}: {e}") from e
    with zipfile.ZipFile(raw) as z:
        if not any(n.startswith("binaries/") and n.endswith((".so", ".dll", ".dylib")) for n in z.namelist()):
            import pythonfmu

            raise FmuBuildError(
                f"{raw.name}: pythonfmu wrote no binaries: the pythonfmu in use "
                f"({Path(pythonfmu.__file__).parent}) is the copy bundled in an FMU's resources, loaded "
                "because an FMU ran in this process before pythonfmu was imported; import "
                "pythonfmu.builder first or build in a fresh process")
    return raw


def _roots(script: Path, source_roots: Iterable[Path]) -> list[Path]:
    """Where a script's project modules are looked up: its folder, then ``source_roots``."""
    script = Path(script).resolve()
    roots = [script.parent] + [Path(d).resolve() for d in source_roots]
    for d in roots:
        if not d.is_dir():
            raise FmuBuildError(f"building {script.name}: source root {d} is not a directory")
    return roots


def bundled_modules(script: Path, source_roots: Iterable[Path] = (PROJECT_ROOT,)) -> dict[str, Path]:
    """The project modules :func:`build_fmu` puts into the FMU of ``script``
    (``{dotted name: file}``; see :func:`fmu_support.bundle.import_closure`)."""
    return import_closure(script, _roots(script, source_roots))


def _forget_stale_module(script: Path) -> None:
    """Let pythonfmu import the script afresh.

    pythonfmu imports the script by its file stem, so a module of that name
    already in ``sys.modules`` would be used instead. The same script built
    before is forgotten (edits are picked up); any other module of that name
    is an error, because inside a process hosting several FMUs the names would
    collide too.
    """
    name = script.stem
    if name in ("fmu_support", "pythonfmu"):
        raise FmuBuildError(f"script {script}: its name {name!r} clashes with a bundled package")
    mod = sys.modules.get(name)
    if mod is None:
        return
    file = getattr(mod, "__file__", None)
    if file is None or Path(file).resolve() != script:
        raise FmuBuildError(f"script {script}: module name {name!r} is already taken by {file or mod!r}; "
                            "FMU scripts need unique module names")
    del sys.modules[name]


def _rewrite(src: Path, dst: Path, model_identifier: str, shim_so: Optional[Path],
             resource_files: Mapping[str, Union[Path, bytes]], step_size: Optional[float] = None,
             bundle: Optional[Bundle] = None) -> None:
    """Final FMU: pythonfmu's, with the vendored modules (the script's
    imports rewritten), the resource files, the shim and the fixed modelDescription."""
    linux_lib = f"binaries/linux64/{model_identifier}.so"
    modules = {"resources/" + name: data for name, data in bundle.files.items()} if bundle else {}
    extra = {}
    for name, content in resource_files.items():
        rel = name.replace("\\", "/").lstrip("/")
        if ".." in rel.split("/") or not rel:
            raise FmuBuildError(f"{model_identifier}: resource name {name!r} is not a relative path")
        extra["resources/" + rel] = content if isinstance(content, bytes) else Path(content).read_bytes()
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        names = set(zin.namelist())
        clash = sorted(set(extra) & (names | set(modules)))
        if clash:
            raise FmuBuildError(f"{model_identifier}: resource files clash with files of the FMU: {clash}")
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = _fix_model_description(data, step_size)
            if item.filename in modules:  # the script, with its imports rewritten
                continue
            if item.filename == linux_lib and shim_so is not None:
                zout.writestr(f"binaries/linux64/{model_identifier}_pythonfmu.so", data)
                zout.write(shim_so, linux_lib)
                continue
            zout.writestr(item.filename, data)
        for name, data in {**modules, **extra}.items():
            zout.writestr(name, data)


def _fix_model_description(data: bytes, step_size: Optional[float] = None) -> bytes:
    """Make sure the state capabilities are declared (also when a script's to_xml forgot);
    write ``DefaultExperiment stepSize`` when ``step_size`` is given."""
    root = ElementTree.fromstring(data)
    cs = root.find("CoSimulation")
    if cs is not None:
        cs.set("canGetAndSetFMUstate", "true")
        cs.set("canSerializeFMUstate", "true")
    if step_size is not None:
        de = root.find("DefaultExperiment")
        if de is None:
            de = ElementTree.Element("DefaultExperiment")
            # schema order: ... LogCategories, DefaultExperiment, VendorAnnotations, ModelVariables
            tags = [el.tag for el in root]
            pos = next((i for i, t in enumerate(tags) if t in ("VendorAnnotations", "ModelVariables")), len(tags))
            root.insert(pos, de)
        de.set("stepSize", repr(float(step_size)))
    return ElementTree.tostring(root, encoding="UTF-8", xml_declaration=True)
