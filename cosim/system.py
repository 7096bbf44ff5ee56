"""Typed model of a co-simulation system: components, connections, experiment."""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Union

from .errors import SystemValidationError
from .paths import resolved as _resolve

__all__ = [
    "ParameterValue",
    "INTERFACES",
    "normalize_interface",
    "Component",
    "Connection",
    "System",
    "connect_by_name",
]

ParameterValue = Union[float, int, bool, str]

#: FMI interface a component runs through: "cs" Co-Simulation (the FMU steps
#: itself, the default), "me" Model Exchange (the master integrates it, see
#: :mod:`cosim.me`).
INTERFACES = ("cs", "me")
_INTERFACE_NAMES = {"cs": "cs", "cosimulation": "cs", "co-simulation": "cs",
                    "me": "me", "modelexchange": "me", "model-exchange": "me"}


def normalize_interface(value: object) -> str:
    """"cs" or "me" from any accepted spelling ("cs", "CoSimulation", "me",
    "ModelExchange", "model-exchange", case-insensitive); ValueError otherwise."""
    key = str(value).strip().lower().replace("_", "-")
    if key not in _INTERFACE_NAMES:
        raise ValueError(f"interface {value!r} is not one of 'cs' (CoSimulation) or 'me' (ModelExchange)")
    return _INTERFACE_NAMES[key]


@dataclass
class Component:
    """One FMU instance in a system.

    Parameters
    ----------
    name : str
        Instance name (unique in the system); used in result field names
        ``"name.variable"``.
    source : Path
        FMU file; a relative path is relative to the system's ``base_dir``.
    parameters : dict
        Start values set before initialization, by variable name.  The
        Python type selects the SSP type when written (bool -> Boolean,
        int -> Integer, float -> Real, str -> String).
    step_multiple : int
        Multi-rate: the component steps every ``step_multiple`` base steps
        with step ``step_multiple * h`` (default 1).  In SSP: the component
        annotation ``org.quadrotor-fmus.cosim`` with
        ``<cosim:StepMultiple value="m"/>`` (see :mod:`cosim.ssp`).
    interface : {"cs", "me"}
        Run the FMU through Co-Simulation (default) or Model Exchange (the
        master integrates it with CVode between communication points, see
        :mod:`cosim.me`).  In SSP: ``<cosim:Interface value="ModelExchange"/>``
        in the same annotation.
    step_hint : float or None
        libcosim's ``osp:StepSizeHint`` [s]: this component's step on the
        system's ``osp_base_step`` grid (see :meth:`System.libcosim_plan`);
        None: ``step_multiple`` times the system step.
    """

    name: str
    source: Path
    parameters: dict[str, ParameterValue] = field(default_factory=dict)
    step_multiple: int = 1
    interface: str = "cs"
    step_hint: float | None = None

    def __post_init__(self) -> None:
        self.source = Path(self.source)
        self.interface = normalize_interface(self.interface)


@dataclass(frozen=True)
class Connection:
    """A signal from output ``start_element.start_connector`` to input
    ``end_element.end_connector`` (SSP names)."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str

    def __str__(self) -> str:
        return (
            f"{self.start_element}.{self.start_connector} -> "
            f"{self.end_element}.{self.end_connector}"
        )


@dataclass
class System:
    """A system: components, connections and a default experiment.

    Parameters
    ----------
    name : str
    components : list of Component
        In file order; the order breaks Gauss-Seidel cycles (see
        :mod:`cosim.master`).
    connections : list of Connection
    start_time : float
    stop_time : float or None
        From the SSP DefaultExperiment; may be given at run time instead.
    step_size : float or None
        Communication step of this master (SSP: ``osp:FixedStepAlgorithm
        baseStepSize``, or ``cosim:StepSize`` when the two differ).
    osp_base_step : float or None
        The base step a single-rate fixed-step (Jacobi) master such as
        libcosim runs, when it differs from ``step_size``: with the
        components' ``step_hint`` it runs the sampled loops multi-rate, so a
        Jacobi master adds one base step of delay to the plant-controller
        loop instead of one controller period (see :meth:`libcosim_plan`).
    base_dir : Path or None
        Directory relative component sources are resolved against (the
        directory of the system file); None means the working directory.
    source_file : Path or None
        The system file this was read from, for messages only (not compared).
    """

    name: str
    components: list[Component]
    connections: list[Connection] = field(default_factory=list)
    start_time: float = 0.0
    stop_time: float | None = None
    step_size: float | None = None
    base_dir: Path | None = None
    source_file: Path | None = field(default=None, compare=False)
    osp_base_step: float | None = None

    def __post_init__(self) -> None:
        self.components = list(self.components)
        self.connections = list(self.connections)
        if self.base_dir is not None:
            self.base_dir = Path(self.base_dir)
        if self.source_file is not None:
            self.source_file = Path(self.source_file)

    @property
    def label(self) -> str:
        """How messages name this system: its file, else its name."""
        return str(self.source_file) if self.source_file is not None else f"system '{self.name}'"

    def component(self, name: str) -> Component:
        """The component called ``name``."""
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(f"{self.label} has no component '{name}'")

    def resolve(self, component: Component) -> Path:
        """Absolute path of a component's FMU file."""
        src = component.source
        if not src.is_absolute():
            src = (self.base_dir or Path.cwd()) / src
        return _resolve(src)

    def resolved(self) -> "System":
        """A copy with absolute component sources (for comparing systems
        read from different places)."""
        return replace(
            self,
            components=[replace(c, source=self.resolve(c), parameters=dict(c.parameters)) for c in self.components],
            base_dir=None,
        )

    def with_fmu_dir(self, fmu_dir: str | Path) -> "System":
        """A copy whose every component uses the FMU of the same file name in ``fmu_dir``.

        This runs one system file on any flavour of the FMUs (``fmus/``,
        ``fmus/native/``, ``fmus/fmi3/``).

        Raises
        ------
        SystemValidationError
            Naming every component whose FMU file is missing from ``fmu_dir``.
        """
        folder = Path(fmu_dir).resolve()
        problems = []
        if not folder.is_dir():
            problems.append(f"{self.label}: --fmu-dir {fmu_dir}: not a directory")
        else:
            for c in self.components:
                if not (folder / c.source.name).is_file():
                    problems.append(f"{self.label}: component '{c.name}': {c.source.name} not found in {folder}")
        if problems:
            raise SystemValidationError(problems)
        return replace(
            self,
            components=[replace(c, source=folder / c.source.name, parameters=dict(c.parameters))
                        for c in self.components],
        )

    def with_interfaces(self, interfaces: dict[str, str] | None) -> "System":
        """A copy with the interface of the named components changed, e.g.
        ``{"plant": "me"}`` (see :class:`Component`); None or {}: this system.

        Raises
        ------
        SystemValidationError
            Naming every unknown component and every value that is not an
            interface (all listed).
        """
        if not interfaces:
            return self
        names = [c.name for c in self.components]
        problems = []
        wanted: dict[str, str] = {}
        for name, value in interfaces.items():
            if name not in names:
                problems.append(f"{self.label}: interface {name}={value}: no component '{name}' "
                                f"(components: {', '.join(names)})")
                continue
            try:
                wanted[name] = normalize_interface(value)
            except ValueError as exc:
                problems.append(f"{self.label}: component '{name}': {exc}")
        if problems:
            raise SystemValidationError(problems)
        return replace(self, components=[replace(c, parameters=dict(c.parameters), interface=wanted.get(c.name, c.interface))
                                         for c in self.components])

    def libcosim_plan(self) -> "System":
        """The system as libcosim runs it: step ``osp_base_step``, each component every
        ``max(1, round(step_hint / osp_base_step))`` base steps (libcosim's decimation
        factor); this system when it has no ``osp_base_step``.

        Raises
        ------
        SystemValidationError
            When a hint is not a whole multiple of the base step (1e-9 relative).
        """
        base = self.osp_base_step
        if base is None:
            return self
        problems, comps = [], []
        for c in self.components:
            hint = c.step_hint if c.step_hint is not None else base
            m = max(1, round(hint / base))
            if abs(m * base - hint) > 1e-9 * hint:
                problems.append(f"{self.label}: component '{c.name}': osp:StepSizeHint {hint!r} is not a whole "
                                f"multiple of the base step {base!r}")
            comps.append(replace(c, parameters=dict(c.parameters), step_multiple=int(m)))
        if problems:
            raise SystemValidationError(problems)
        return replace(self, components=comps, step_size=base, osp_base_step=None)

    def with_connections_by_name(self) -> "System":
        """A copy whose connections are :func:`connect_by_name` of its components."""
        return replace(
            self,
            connections=connect_by_name(self.components, base_dir=self.base_dir),
        )


def connect_by_name(
    components: Sequence[Component],
    *,
    base_dir: Path | None = None,
    exclude: Iterable[str] = (),
) -> list[Connection]:
    """Connect every output to every input of the same name in another component.

    Parameters
    ----------
    components : sequence of Component
    base_dir : Path, optional
        Directory relative sources resolve against (default: working directory).
    exclude : iterable of str
        Input names ("element.connector" or bare "connector") to leave unconnected.

    Returns
    -------
    list of Connection
        In component order, then input order.

    Raises
    ------
    SystemValidationError
        Listing every input that two or more components could feed, and
        every FMU that cannot be read.
    """
    from .fmuinfo import fmu_info

    excluded = set(exclude)
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    infos = {}
    problems: list[str] = []
    for c in components:
        path = c.source if c.source.is_absolute() else base / c.source
        try:
            infos[c.name] = fmu_info(path)
        except (OSError, ValueError) as exc:
            problems.append(f"component '{c.name}': {exc}")
    if problems:
        raise SystemValidationError(problems)

    sources: dict[str, list[str]] = {}
    for c in components:
        for out in infos[c.name].outputs:
            sources.setdefault(out, []).append(c.name)

    connections: list[Connection] = []
    for c in components:
        for inp in infos[c.name].inputs:
            if inp in excluded or f"{c.name}.{inp}" in excluded:
                continue
            feeders = [s for s in sources.get(inp, []) if s != c.name]
            if len(feeders) > 1:
                problems.append(
                    f"input {c.name}.{inp} could be fed by several components: "
                    + ", ".join(f"{s}.{inp}" for s in feeders)
                )
            elif feeders:
                connections.append(Connection(feeders[0], inp, c.name, inp))
    if problems:
        raise SystemValidationError(problems)
    return connections
