"""What the master needs to know about an FMU file, read once and cached.

``read_model_description`` and ``extract`` of fmpy are comparatively slow
(XML parsing, unzipping); a system often uses one FMU file for several
components, and validation, ordering and loading all need the same
facts.  Both are cached per file (keyed by resolved path, size and
modification time, so a rebuilt FMU is re-read).
"""
from __future__ import annotations

import atexit
import shutil
import tempfile
import threading
import zipfile
from dataclasses import dataclass
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.model_description import ModelDescription

__all__ = ["VariableInfo", "FmuInfo", "fmu_info", "extracted_dir", "BASE_TYPES"]

#: FMI 2.0 and 3.0 type -> the kind of value it carries ("Real", "Integer",
#: "Boolean", "String"; SSP 1.0 connector types).  Connections join the same kind.
BASE_TYPES = {
    "Real": "Real", "Float64": "Real", "Float32": "Real",
    "Integer": "Integer", "Enumeration": "Integer",
    **{f"{u}Int{n}": "Integer" for u in ("", "U") for n in (8, 16, 32, 64)},
    "Boolean": "Boolean", "String": "String",
}


@dataclass(frozen=True)
class VariableInfo:
    """One variable: name, value reference, FMI type and causality.

    ``type`` is the FMI type as written in the model description ("Real",
    "Integer", "Enumeration", ... in FMI 2.0; "Float64", "Int8", ... in FMI
    3.0); ``base`` its kind (:data:`BASE_TYPES`; the type itself for
    Binary and Clock).  ``unsupported`` says why the master cannot connect
    or record it (an FMI 3.0 array, clock, clocked or Binary variable), else
    None.  ``items`` are the (name, value) pairs of an Enumeration type.
    """

    name: str
    value_reference: int
    type: str
    causality: str
    variability: str
    unit: str | None
    start: str | None
    base: str = ""
    unsupported: str | None = None
    declared_type: str | None = None
    items: tuple[tuple[str, int], ...] = ()


@dataclass(frozen=True)
class FmuInfo:
    """Summary of one FMU's model description.

    Attributes
    ----------
    path : Path
        Resolved FMU file.
    model_description : fmpy.model_description.ModelDescription
    variables : dict of str to VariableInfo
        By name.
    inputs, outputs, parameters : tuple of str
        Names in model description order.
    output_dependencies : dict of str to frozenset of str or None
        For each output, the inputs it depends on directly (from
        ``ModelStructure/Outputs``); None when the FMU does not say, which
        by the standard means it may depend on all inputs.
    """

    path: Path
    model_description: ModelDescription
    variables: dict[str, VariableInfo]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    parameters: tuple[str, ...]
    output_dependencies: dict[str, frozenset[str] | None]

    @property
    def model_identifier(self) -> str:
        """The Co-Simulation model identifier (the Model Exchange one for an ME-only FMU)."""
        md = self.model_description
        return (md.coSimulation or md.modelExchange).modelIdentifier

    @property
    def has_me(self) -> bool:
        """The FMU has a <ModelExchange> element."""
        return self.model_description.modelExchange is not None

    @property
    def has_cs(self) -> bool:
        """The FMU has a <CoSimulation> element."""
        return self.model_description.coSimulation is not None

    def interface_element(self, interface: str):
        """The fmpy ``CoSimulation`` (interface "cs") or ``ModelExchange`` ("me") element, or None."""
        md = self.model_description
        return md.modelExchange if interface == "me" else md.coSimulation

    @property
    def fmi_major(self) -> int:
        """2 or 3."""
        return 3 if self.model_description.fmiVersion.startswith("3") else 2

    def feedthrough_inputs(self, *, declared_only: bool = False) -> frozenset[str]:
        """Inputs on which at least one output depends directly.

        An output without a ``dependencies`` attribute depends on every input
        (FMI 2.0, 3.0); with ``declared_only`` such outputs count for nothing
        (only declared dependencies).
        """
        deps: set[str] = set()
        for d in self.output_dependencies.values():
            if d is None:
                if not declared_only:
                    deps |= set(self.inputs)
            else:
                deps |= d
        return frozenset(deps)


_lock = threading.Lock()
_info_cache: dict[tuple[str, int, int], FmuInfo] = {}
_extract_cache: dict[tuple[str, int, int], Path] = {}


def _key(path: Path) -> tuple[str, int, int]:
    st = path.stat()
    return (str(path), st.st_size, st.st_mtime_ns)


def _unsupported(v) -> str | None:
    if v.dimensions:
        return f"an array ({len(v.dimensions)} dimension{'s' if len(v.dimensions) > 1 else ''})"
    if v.type == "Clock":
        return "a Clock (clocks need event mode, which the master does not use)"
    if v.clocks:
        return "clocked (clocked variables need event mode, which the master does not use)"
    if v.type not in BASE_TYPES:
        return f"of type {v.type}"
    return None


def _items(v) -> tuple[tuple[str, int], ...]:
    dt = v.declaredType
    if v.type != "Enumeration" or dt is None or not getattr(dt, "items", None):
        return ()
    return tuple((it.name, int(it.value)) for it in dt.items)


def _summarise(path: Path, md: ModelDescription) -> FmuInfo:
    variables = {
        v.name: VariableInfo(
            name=v.name,
            value_reference=v.valueReference,
            type=v.type,
            causality=v.causality,
            variability=v.variability,
            unit=v.unit if v.unit is not None else (v.declaredType.unit if v.declaredType is not None else None),
            start=v.start,
            base=BASE_TYPES.get(v.type, v.type),
            unsupported=_unsupported(v),
            declared_type=v.declaredType.name if v.declaredType is not None else None,
            items=_items(v),
        )
        for v in md.modelVariables
    }
    inputs = tuple(v.name for v in md.modelVariables if v.causality == "input")
    outputs = tuple(v.name for v in md.modelVariables if v.causality == "output")
    parameters = tuple(v.name for v in md.modelVariables if v.causality == "parameter")
    deps: dict[str, frozenset[str] | None] = {name: None for name in outputs}
    for unknown in md.outputs:
        if unknown.dependencies is None:
            deps[unknown.variable.name] = None
        else:
            deps[unknown.variable.name] = frozenset(
                d.name for d in unknown.dependencies if d.causality == "input"
            )
    return FmuInfo(path, md, variables, inputs, outputs, parameters, deps)


def fmu_info(path: str | Path) -> FmuInfo:
    """Read (once) and summarise the model description of an FMU file.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If the file is not a readable FMU.
    """
    path = Path(path).resolve()
    key = _key(path)
    with _lock:
        info = _info_cache.get(key)
    if info is not None:
        return info
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path} is not an FMU (not a zip file)")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain Exception for bad XML
        raise ValueError(f"cannot read the model description of {path}: {exc}") from exc
    info = _summarise(path, md)
    with _lock:
        _info_cache[key] = info
    return info


_tmp_root: Path | None = None


def _cleanup() -> None:
    if _tmp_root is not None:
        shutil.rmtree(_tmp_root, ignore_errors=True)


def extracted_dir(path: str | Path) -> Path:
    """Directory where the FMU file is extracted; one extraction per file and process."""
    global _tmp_root
    path = Path(path).resolve()
    key = _key(path)
    with _lock:
        d = _extract_cache.get(key)
        if d is not None and d.is_dir():
            return d
        if _tmp_root is None:
            _tmp_root = Path(tempfile.mkdtemp(prefix="cosim_fmus_"))
            atexit.register(_cleanup)
        target = Path(tempfile.mkdtemp(prefix=path.stem + "_", dir=_tmp_root))
        extract(str(path), unzipdir=str(target))
        _extract_cache[key] = target
        return target
