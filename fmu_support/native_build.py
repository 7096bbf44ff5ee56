"""Build native (C, Python-free) FMUs: FMI 2.0 and FMI 3.0 Co-Simulation, and Model Exchange
in the same FMU for models that offer it (``model_exchange=True``, DESIGN section 11).

A native FMU is one model file ``native/models/<Model>.c`` (+ ``<Model>.h`` with its
``ModelData`` struct, see ``native/include/qfmu.h``) compiled together with

* ``<Model>_vars.c``, generated from the variable list (`NativeVar`): the table
  ``QF_VARS`` (``offsetof(ModelData, <name>)`` per variable, sorted by value reference),
  ``QF_NVARS``, ``QF_MODEL_IDENTIFIER``, ``QF_TOKEN``, plus compile-time checks that
  every field has the size of its FMI type;
* ``qf_config.h``, generated: ``QF_MODEL_EXCHANGE`` 1 or 0 (read by the layers; with 1
  the model provides the Model Exchange symbols of ``qfmu.h`` and ``<Model>_vars.c`` also
  holds the declared state and indicator names);
* ``<Model>_params.h``, generated for a model whose parameters are a Python dataclass with
  declared rules (QuadrotorTestbed: ``plant_model.params.TestbedParams``, ``RULES``): the
  parameter struct, defaults, the field table of the JSON reading and the checks with their
  messages (`native_codegen.generate_params_h`; a header, so the SourceFiles stay the same);
* every ``native/common/*.c`` (prng, qjson, ... shared helpers);
* the layer core ``native/layer/qf_layer.c`` and one FMI layer
  (``native/fmi2/fmi2_layer.c`` or ``native/fmi3/fmi3_layer.c``);

against the FMI headers fmpy ships (``fmpy/c-code``). The generated file includes
``"<stem>.h"`` where ``<stem>`` is the stem of the first entry of ``c_sources``: the
model's header is named after its C file (``Setpoints.c`` -> ``Setpoints.h``), which
need not equal the model identifier. Every ``#include`` in the sources is by base name
(``"qfmu.h"``, ``"prng.h"``): the include path holds ``native/include``,
``native/common``, ``native/layer``, the folder of every model source and ``include_dirs``;
``sources/`` in the FMU is flat, so ``fmpy.build.build_platform_binary`` (cmake, with
``sources/`` as include directory) rebuilds it on any platform.

Typical use (what ``build_fmus.py`` does)::

    variables = variables_from_model_description("fmus/Setpoints.fmu")
    build_native_fmu("Setpoints", variables, [ROOT / "native/models/Setpoints.c"], ROOT / "fmus/native",
                     step_size=0.1)

The build is cut by job: `fmu_support.native_codegen` (the declarations and the generated C:
``<Model>_vars.c``, ``qf_config.h``, ``<Model>_params.h``), `fmu_support.native_md` (reading a
twin's modelDescription, writing the FMI 2.0 / 3.0 ones), `fmu_support.native_compile`
(compiler, FMI headers, compile cache, binary checks) and this module, which puts an FMU
together (`build_native_fmu`) and re-exports the names other code imports from here.

Build-time only (needs gcc or cc, fmpy); never imported inside an FMU.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping, Sequence

from fmu_support import cross  # the platforms and their compilers and flags
from fmu_support.native_codegen import (NativeBuildError, NativeBuildWarning, NativeVar, check_variables, field_of,
                                        generate_config_h, generate_vars_c, me_indicators, me_states,
                                        model_generated_sources)
from fmu_support.native_compile import (NATIVE_DIR, check_binary, common_sources, compile_cached,
                                        compile_native_library, find_c_compiler, fmi_headers_dir, headers_in,
                                        model_sources)
from fmu_support.native_md import (GENERATION_TOOL, build_description, model_description_fmi2,
                                   model_description_fmi3, variables_from_model_description)

# the names importers use (``from fmu_support.native_build import ...``); they live in
# native_codegen (declarations, generated C), native_md (modelDescription) and native_compile
__all__ = [
    "NativeVar",
    "NativeBuildError",
    "NativeBuildWarning",
    "variables_from_model_description",
    "build_native_fmu",
    "compile_native_library",
    "find_c_compiler",
    "fmi_headers_dir",
    "model_sources",
    "NATIVE_DIR",
    "GENERATION_TOOL",
    "field_of",
    "me_states",
    "me_indicators",
    "generate_vars_c",
    "generate_config_h",
]


def _token(model_identifier: str, variables: Sequence[NativeVar], sources: Sequence[Path],
           generated: Mapping[str, str] = None) -> str:
    """Deterministic GUID from the interface, the C sources and the generated headers
    (``{name: text}``, e.g. ``qf_config.h``); both FMI versions share it."""
    h = hashlib.sha256(model_identifier.encode())
    for v in variables:
        h.update(repr(v).encode())
    for s in sources:
        h.update(s.name.encode())
        h.update(Path(s).read_bytes())
    for name, text in sorted((generated or {}).items()):
        h.update(name.encode())
        h.update(text.encode())
    d = h.hexdigest()
    return "{" + f"{d[:8]}-{d[8:12]}-5{d[13:16]}-a{d[17:20]}-{d[20:32]}" + "}"


@dataclass(frozen=True)
class _Sources:
    """What goes into ``sources/`` and the compile of one native FMU."""

    c_sources: list[Path]  # the model's C files
    common: list[Path]  # native/common/*.c
    layer: Path  # native/fmi2/fmi2_layer.c or native/fmi3/fmi3_layer.c
    include_dirs: list[Path]  # the project's and the model's include folders (not fmpy's)
    fmi_headers: list[Path]  # fmpy's fmi2*.h or fmi3*.h
    generated: dict[str, str]  # generated files {name: text}: qf_config.h, <Model>_vars.c, ...

    @property
    def c_files(self) -> list[Path]:
        """The C files copied from the tree, in compile order (the FMI layer last)."""
        return [*self.c_sources, *self.common, NATIVE_DIR / "layer" / "qf_layer.c", self.layer]

    def c_names(self, vars_name: str) -> list[str]:
        """The files of ``sources/`` that are compiled, in compile order."""
        return [*[f.name for f in self.c_sources], vars_name, *[f.name for f in self.common], "qf_layer.c",
                self.layer.name]


def _collect_sources(model_identifier: str, c_sources: Sequence[Path], include_dirs: Sequence[Path],
                     fmi_version: int, model_exchange: bool) -> _Sources:
    """Check and resolve the model's files; the layer, the common code and the generated headers."""
    c_sources = [Path(s).resolve() for s in c_sources]
    if not c_sources:
        raise NativeBuildError(f"{model_identifier}: no C sources given")
    for s in c_sources:
        if not s.is_file():
            raise NativeBuildError(f"{model_identifier}: C source {s} not found")
    header = c_sources[0].with_suffix(".h")
    if not header.is_file():
        raise NativeBuildError(f"{model_identifier}: {header} (the ModelData header named after "
                               f"{c_sources[0].name}) not found")
    layer = NATIVE_DIR / ("fmi2" if fmi_version == 2 else "fmi3") / f"fmi{fmi_version}_layer.c"
    fmi_dir = fmi_headers_dir()
    inc = [NATIVE_DIR / "include", NATIVE_DIR / "common", NATIVE_DIR / "layer",
           *sorted({s.parent for s in c_sources}), *[Path(d).resolve() for d in include_dirs]]
    generated = {"qf_config.h": generate_config_h(model_identifier, model_exchange),
                 **model_generated_sources(c_sources[0].stem)}
    return _Sources(c_sources, common_sources(), layer, inc, sorted(fmi_dir.glob(f"fmi{fmi_version}*.h")),
                    generated)


def _write_sources(model_identifier: str, srcs: _Sources, src: Path, c_names: Sequence[str]) -> None:
    """Fill the flat ``sources/`` folder (build_platform_binary gives cmake sources/ as the include
    path): the tree's C files and headers, fmpy's FMI headers, the generated files and
    ``buildDescription.xml``."""
    files: dict[str, Path] = {}
    for f in [*srcs.c_files, *headers_in(srcs.include_dirs), *srcs.fmi_headers]:
        if f.name in files and files[f.name].read_bytes() != f.read_bytes():
            raise NativeBuildError(f"{model_identifier}: two different source files are both named "
                                   f"{f.name} ({files[f.name]} and {f}); sources/ is flat")
        files[f.name] = f
    for name, f in files.items():
        shutil.copyfile(f, src / name)
    for gen in srcs.generated:
        if gen in files:
            raise NativeBuildError(f"{model_identifier}: a source file is named {gen}, a generated file")
    for gen, text in srcs.generated.items():
        (src / gen).write_text(text)
    (src / "buildDescription.xml").write_bytes(build_description(model_identifier, c_names))


def _compile_binaries(model_identifier: str, src: Path, c_names: Sequence[str], bin_root: Path,
                      fmi_version: int) -> list[tuple[str, Path]]:
    """``(platform folder, library)`` for x86-64 Linux and each cross compiler this machine has,
    each checked (`native_compile.check_binary`)."""
    binaries = []
    for target in cross.targets(fmi_version):
        plat = target.folder(fmi_version)
        bindir = bin_root / plat
        bindir.mkdir(parents=True)
        lib = bindir / f"{model_identifier}{target.suffix}"
        compile_cached([src / n for n in c_names], lib, src, target)
        check_binary(lib, target, fmi_version, model_identifier)
        binaries.append((plat, lib))
    return binaries


def _pack(fmu: Path, model_identifier: str, md: bytes, binaries: Sequence[tuple[str, Path]], src: Path,
          resources: Mapping[str, bytes] | None) -> None:
    """Zip the FMU: modelDescription.xml, binaries/, sources/, resources/."""
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", md)
        for plat, lib in binaries:
            z.write(lib, f"binaries/{plat}/{lib.name}")
        for f in sorted(src.iterdir()):
            z.write(f, f"sources/{f.name}")
        for name, data in (resources or {}).items():
            rel = name.replace("\\", "/").lstrip("/")
            if not rel or ".." in rel.split("/"):
                raise NativeBuildError(f"{model_identifier}: resource name {name!r} is not a relative path")
            z.writestr("resources/" + rel, data if isinstance(data, bytes) else Path(data).read_bytes())


def _validate_and_install(fmu: Path, dest_dir: Path, model_identifier: str, fmi_version: int) -> Path:
    """fmpy's validation (all problems listed), then an atomic move to ``dest_dir``."""
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(fmu))
    if problems:
        listing = "\n  - ".join(problems)
        raise NativeBuildError(f"{model_identifier}.fmu (FMI {fmi_version}.0, native) fails fmpy "
                               f"validation:\n  - {listing}")
    out = dest_dir / f"{model_identifier}.fmu"
    tmp_out = dest_dir / f".{model_identifier}.fmu.{os.getpid()}"
    shutil.copyfile(fmu, tmp_out)
    os.replace(tmp_out, out)
    return out


def build_native_fmu(model_identifier: str, variables: list[NativeVar], c_sources: list[Path], dest_dir: Path, *,
                     fmi_version: int = 2, resources: dict[str, bytes] | None = None,
                     step_size: float | None = None, description: str = "", include_dirs: list[Path] = (),
                     unit_definitions=None, model_exchange: bool = False) -> Path:
    """Build ``dest_dir/<model_identifier>.fmu`` (FMI 2.0 or 3.0 Co-Simulation, and with
    ``model_exchange`` also Model Exchange in the same FMU) from C sources.

    Parameters
    ----------
    variables
        The FMU's variables in modelDescription order (usually
        `variables_from_model_description` of the pythonfmu twin).
    c_sources
        The model's C files; the first one's stem names the header with ``ModelData``.
    resources
        ``{"relative/name": bytes}`` put under ``resources/`` (the model reads them from
        ``env->resource_dir`` in ``qf_initialize``).
    step_size
        ``DefaultExperiment stepSize`` (the model's natural communication step).
    include_dirs
        Extra include folders (their ``*.h`` also go to ``sources/``).
    unit_definitions
        ``{unit: {base unit exponents, "factor": f}}``; default the shell's
        ``UNIT_DEFINITIONS`` (the same UnitDefinitions as the pythonfmu flavour).
    model_exchange
        Also declare ``<ModelExchange>`` (same modelIdentifier as ``<CoSimulation>``, one
        binary): the model provides the Model Exchange symbols of ``qfmu.h``; the continuous
        states are the variables named by ``derivative_of`` (state vector in the order of the
        derivatives' declarations), the event indicators those with ``event_indicator``
        (in declaration order). ``sources/qf_config.h`` gets ``QF_MODEL_EXCHANGE 1``.

    Raises
    ------
    NativeBuildError
        Bad declarations, compiler errors or warnings, Python symbols in the binary,
        or any problem reported by ``fmpy.validation.validate_fmu`` (all listed).
    """
    if fmi_version not in (2, 3):
        raise NativeBuildError(f"{model_identifier}: fmi_version must be 2 or 3, not {fmi_version!r}")
    variables = list(variables)
    model_exchange = bool(model_exchange)
    check_variables(model_identifier, variables, model_exchange)
    srcs = _collect_sources(model_identifier, c_sources, include_dirs, fmi_version, model_exchange)
    # the token does not depend on the FMI version: both flavours of one build share it (and a
    # serialized state); a change of the model, the common code, the layer core or a generated
    # header changes it
    token = _token(model_identifier, variables, [*srcs.c_files[:-1], *headers_in(srcs.include_dirs)],
                   srcs.generated)
    vars_name = f"{model_identifier}_vars.c"
    generated = {**srcs.generated,
                 vars_name: generate_vars_c(model_identifier, variables, srcs.c_sources[0].with_suffix(".h").name,
                                            token, model_exchange)}
    srcs = replace(srcs, generated=generated)
    c_names = srcs.c_names(vars_name)
    dest_dir = Path(dest_dir).resolve()
    dest_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"native_{model_identifier}_") as tmp:
        tmp = Path(tmp)
        src = tmp / "sources"
        src.mkdir()
        _write_sources(model_identifier, srcs, src, c_names)
        binaries = _compile_binaries(model_identifier, src, c_names, tmp / "binaries", fmi_version)
        if fmi_version == 2:
            md = model_description_fmi2(model_identifier, variables, token, description, step_size, c_names,
                                        unit_definitions, model_exchange)
        else:
            md = model_description_fmi3(model_identifier, variables, token, description, step_size,
                                        unit_definitions, model_exchange)
        fmu_tmp = tmp / f"{model_identifier}.fmu"
        _pack(fmu_tmp, model_identifier, md, binaries, src, resources)
        return _validate_and_install(fmu_tmp, dest_dir, model_identifier, fmi_version)
