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

import numpy as np
from fmpy import extract, read_model_description
from fmpy.model_description import ModelDescription

from .paths import resolved as _resolve

__all__ = ["VariableInfo", "FmuInfo", "fmu_info", "extracted_dir", "BASE_TYPES", "element_names"]

#: FMI 2.0 and 3.0 type -> the kind of value it carries ("Real", "Integer",
#: "Boolean", "String", "Binary"; SSP 1.0 connector types).  Connections join the same kind.
BASE_TYPES = {
    "Real": "Real", "Float64": "Real", "Float32": "Real",
    "Integer": "Integer", "Enumeration": "Integer",
    **{f"{u}Int{n}": "Integer" for u in ("", "U") for n in (8, 16, 32, 64)},
    "Boolean": "Boolean", "String": "String", "Binary": "Binary",
}


def element_names(name: str, shape: tuple[int, ...]) -> list[str]:
    """The recorded names of the elements of an array variable, row-major (FMI 3.0
    serializes arrays so), 1-based as FMI 2.0 flattened arrays and Modelica name them:
    ``x[1]``, ``x[2]``, ...; 2-D ``m[1,1]``, ``m[1,2]``, ...; a scalar (shape ``()``) is ``name``.

    FMPy records an FMI 3.0 array as one field of that shape (its CSV writes the
    elements space-separated in one column), which a one-float-per-column table cannot hold.
    """
    if not shape:
        return [name]
    return [f"{name}[{','.join(str(i + 1) for i in index)}]" for index in np.ndindex(*shape)]


@dataclass(frozen=True)
class VariableInfo:
    """One variable: name, value reference, FMI type and causality.

    ``type`` is the FMI type as written in the model description ("Real",
    "Integer", "Enumeration", ... in FMI 2.0; "Float64", "Int8", "Binary",
    ... in FMI 3.0); ``base`` its kind (:data:`BASE_TYPES`; the type itself
    for Clock).  ``unsupported`` says why the master cannot connect or
    record it (an FMI 3.0 clock or clocked variable, an unknown type), else
    None.  ``items`` are the (name, value) pairs of an Enumeration type.

    FMI 3.0 arrays: ``shape`` holds the size of every dimension (``()``: a
    scalar), each from the ``<Dimension start=...>`` or, for a dimension
    given by a (structural) parameter, from that variable's start value;
    ``dimension_variables`` names that variable per dimension (None: a
    fixed size).  The values travel row-major, ``size`` of them.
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
    shape: tuple[int, ...] = ()
    dimension_variables: tuple[str | None, ...] = ()

    @property
    def size(self) -> int:
        """Number of values (1 for a scalar)."""
        return int(np.prod(self.shape)) if self.shape else 1

    @property
    def element_names(self) -> list[str]:
        """The names of its values as recorded (:func:`element_names`)."""
        return element_names(self.name, self.shape)

    @property
    def shape_text(self) -> str:
        """The shape for messages: ``"scalar"``, ``"array [3]"``, ``"array [2, 3]"``, and
        the parameters that give sizes: ``"array [4] (n = 4)"``."""
        if not self.shape:
            return "scalar"
        params = [f"{v} = {n}" for v, n in zip(self.dimension_variables, self.shape) if v is not None]
        return f"array [{', '.join(map(str, self.shape))}]" + (f" ({', '.join(params)})" if params else "")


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
    if v.type == "Clock":
        return "a Clock (clocks need event mode, which the master does not use)"
    if v.clocks:
        return "clocked (clocked variables need event mode, which the master does not use)"
    if v.type not in BASE_TYPES:
        return f"of type {v.type}"
    if v.dimensions and any(n < 0 for n in _shape(v)[0]):
        return "an array with a dimension of unknown size"
    return None


def _shape(v) -> tuple[tuple[int, ...], tuple[str | None, ...]]:
    """Sizes of the dimensions of an FMI 3.0 variable and the variables they come from.

    fmpy has resolved ``v.shape`` (a dimension given by a variable: its start value);
    without it (an older fmpy) the ``Dimension`` elements are read here; a size that
    cannot be found is -1.
    """
    if not v.dimensions:
        return (), ()
    names = tuple(d.variable.name if getattr(d, "variable", None) is not None else None for d in v.dimensions)
    shape = getattr(v, "shape", None)
    if shape is None or len(shape) != len(v.dimensions):
        shape = tuple(int(d.start) if d.start is not None else -1 for d in v.dimensions)
    return tuple(int(n) for n in shape), names


def _items(v) -> tuple[tuple[str, int], ...]:
    dt = v.declaredType
    if v.type != "Enumeration" or dt is None or not getattr(dt, "items", None):
        return ()
    return tuple((it.name, int(it.value)) for it in dt.items)


def _variable(v) -> VariableInfo:
    shape, dimension_variables = _shape(v)
    return VariableInfo(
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
        shape=shape,
        dimension_variables=dimension_variables,
    )


def _summarise(path: Path, md: ModelDescription) -> FmuInfo:
    variables = {v.name: _variable(v) for v in md.modelVariables}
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
    path = _resolve(Path(path))  # (Path.resolve, remembered while it names the same file)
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
    path = _resolve(Path(path))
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
