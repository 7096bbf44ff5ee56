"""Simulation results: a structured array with a ``time`` field and one float
field per recorded variable ``"component.variable"``; CSV and PNG output."""
from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

__all__ = ["Result", "StepRejection", "Termination", "Event", "write_csv", "read_csv", "plot_result", "plot_csv", "match_names"]


@dataclass(frozen=True)
class StepRejection:
    """A step that was rejected and retried with a smaller one.

    Attributes
    ----------
    time : float
        Start of the rejected step.
    step : float
        Its size.
    component : str or None
        The component that returned fmi2Discard (None when the error
        estimate of the step-size control rejected it).
    reason : str
    """

    time: float
    step: float
    component: str | None
    reason: str


@dataclass(frozen=True)
class Termination:
    """A component asked to end the simulation (FMI 2.0: fmi2DoStep returned
    fmi2Discard and fmi2GetBooleanStatus(fmi2Terminated) is true; FMI 3.0:
    fmi3DoStep set terminateSimulation).  The run ended there, a result, not
    a failure.

    Attributes
    ----------
    component : str
    time : float
        The communication point where the run ended (the last row).
    reason : str
        How the component asked.
    """

    component: str
    time: float
    reason: str

    @property
    def message(self) -> str:
        return (f"component '{self.component}' asked to end the simulation at t = {self.time:.9g} "
                f"({self.reason}); the run ended there")


@dataclass(frozen=True)
class Event:
    """An event of a Model Exchange component during the integration (see :mod:`cosim.me`).

    Attributes
    ----------
    component : str
    time : float
        When it happened (a state event: the root CVode located).
    kind : str
        ``"time"`` (nextEventTime reached), ``"state"`` (an event indicator
        crossed zero), ``"step"`` (completedIntegratorStep asked for it),
        joined by ``+`` when several coincide.  Input changes at
        communication points are events too; they are only counted
        (``Result.me_stats``), not listed.
    indicators : tuple of int
        State events: the (0-based) event indicators that crossed zero.
    directions : tuple of int
        Their directions (+1 rising, -1 falling), as CVode reports them.
    """

    component: str
    time: float
    kind: str
    indicators: tuple[int, ...] = ()
    directions: tuple[int, ...] = ()


def match_names(names: Sequence[str], wanted: Sequence[str]) -> list[str]:
    """Field names selected by ``wanted``: an exact name, or a suffix after a
    dot (``"pitch"`` selects ``"plant.pitch"``).  In ``wanted`` order, each
    name once.

    Raises
    ------
    KeyError
        Naming every entry of ``wanted`` that matches nothing.
    """
    out: list[str] = []
    missing = []
    for w in wanted:
        hits = [n for n in names if n == w] or [n for n in names if n.endswith("." + w)]
        if not hits:
            missing.append(w)
        out.extend(h for h in hits if h not in out)
    if missing:
        raise KeyError(f"no recorded variable matches {', '.join(map(repr, missing))} "
                       f"(have: {', '.join(names)})")
    return out


@dataclass
class Result:
    """Recorded outputs of a run and how they were obtained.

    Attributes
    ----------
    data : numpy.ndarray
        Structured array: ``time`` then ``"component.variable"`` for every
        output of every component, one row per communication point
        (``t0 + k h``), the initial point included.
    algorithm : str
        ``"gauss-seidel"`` or ``"jacobi"``.
    step : float
        Communication step size h.
    start_time, stop_time : float
    wall_time : float
        Seconds spent initialising and stepping (not loading).
    system : str
        Name of the system.
    units : dict of str to str or None
        Unit of each recorded field.
    order : list of str
        Order the components were stepped in (Gauss-Seidel) or file order.
    complete : bool
        False for the partial result attached to a failed run.
    rejections : list of StepRejection
        Steps rejected (fmi2Discard with ``on_discard="retry"``, or the
        error estimate of the step-size control), in time order.
    multiples : dict of str to int
        Step multiples of multi-rate components (those not 1).
    termination : Termination or None
        Set when a component asked to end the simulation: the run ended
        early at ``termination.time`` (``complete`` stays True).
    events : list of Event
        Time, state and step events of the Model Exchange components, in time order.
    me_stats : dict of str to dict
        Per Model Exchange component: tolerance, macro steps, CVode calls,
        internal steps, right-hand-side evaluations, resets, events by kind,
        wall-clock seconds inside its steps.

    String outputs are ``object`` fields holding ``str``, FMI 3.0 Binary
    outputs ``object`` fields holding ``bytes``; every other field is float64
    (Integer and Boolean values exactly, Int64/UInt64 up to 2**53).  An FMI
    3.0 array output is one field per element, ``name[1]``, ``name[2]``, ...
    (2-D ``name[1,2]``, row-major; :func:`cosim.fmuinfo.element_names`).
    """

    data: np.ndarray
    algorithm: str
    step: float
    start_time: float
    stop_time: float | None
    wall_time: float = 0.0
    system: str = ""
    units: dict[str, str | None] = field(default_factory=dict)
    order: list[str] = field(default_factory=list)
    complete: bool = True
    rejections: list[StepRejection] = field(default_factory=list)
    multiples: dict[str, int] = field(default_factory=dict)
    termination: Termination | None = None
    events: list[Event] = field(default_factory=list)
    me_stats: dict[str, dict] = field(default_factory=dict)

    @property
    def ended_early(self) -> bool:
        """True when a component asked to end the simulation before the stop time."""
        return self.termination is not None

    @property
    def time(self) -> np.ndarray:
        return self.data["time"]

    @property
    def names(self) -> list[str]:
        """Recorded variable names (``time`` excluded)."""
        return [n for n in self.data.dtype.names if n != "time"]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    def __len__(self) -> int:
        return len(self.data)

    def select(self, variables: Sequence[str] | None = None, *, every: int = 1) -> "Result":
        """A copy with only ``variables`` (exact names or dotted suffixes, see
        :func:`match_names`) and every ``every``-th row (the last row always kept)."""
        names = self.names if variables is None else match_names(self.names, variables)
        if every < 1:
            raise ValueError(f"every must be >= 1, not {every!r}")
        rows = np.arange(0, len(self.data), every)
        if len(self.data) and rows[-1] != len(self.data) - 1:
            rows = np.append(rows, len(self.data) - 1)
        fields = ["time", *names]
        data = np.empty(len(rows), dtype=[(n, self.data.dtype[n]) for n in fields])
        for n in fields:
            data[n] = self.data[n][rows]
        return replace(self, data=data, units={n: self.units.get(n) for n in fields})

    def to_csv(self, path: str | Path, *, variables: Sequence[str] | None = None, every: int = 1) -> Path:
        """Write the data as CSV (header = field names); returns the path.

        ``variables`` and ``every`` select columns and rows as :meth:`select`.
        """
        data = self.data if variables is None and every == 1 else self.select(variables, every=every).data
        return write_csv(data, path)

    def plot(self, path: str | Path, *, group_by: str = "unit", title: str | None = None) -> Path:
        """Plot every recorded variable into a PNG; see :func:`plot_result`."""
        return plot_result(self, path, group_by=group_by, title=title)


def _is_text(data: np.ndarray, name: str) -> bool:
    return data.dtype[name].kind in "OUS"


def _fmt_number(x: float) -> str:
    return "%.17g" % x


def _header(names: Sequence[str]) -> str:
    """The CSV header line: names with a comma or a quote quoted (RFC 4180), others bare."""
    return ",".join('"' + n.replace('"', '""') + '"' if ("," in n or '"' in n) else n for n in names)


def _fmt_text(v) -> str:
    """A String value quoted (RFC 4180), a Binary value (bytes) as quoted hex."""
    if isinstance(v, (bytes, bytearray)):
        return '"' + v.hex() + '"'
    return '"' + str(v).replace('"', '""') + '"'


def write_csv(data: np.ndarray, path: str | Path) -> Path:
    """Write a structured array as CSV with full float precision.

    String fields are written in double quotes (a quote inside doubled, as
    RFC 4180); numbers never are, so :func:`read_csv` tells them apart.  A
    column name with a comma or a quote (a 2-D array element ``m[1,2]``) is
    quoted the same way in the header line; other names are written bare.
    Binary values (``bytes``) are written as quoted lower-case hex, two
    digits per byte (``"0102ff"``; :func:`read_csv` gives that text back).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(data.dtype.names)
    if any(_is_text(data, n) for n in names):
        text = [_is_text(data, n) for n in names]
        with open(path, "w", newline="") as f:
            f.write(_header(names) + "\n")
            for row in data:
                f.write(",".join(_fmt_text(v) if t else _fmt_number(float(v)) for v, t in zip(row, text)) + "\n")
        return path
    table = np.column_stack([np.asarray(data[n], dtype=float) for n in names]) if len(data) else np.empty((0, len(names)))
    # %.17g round-trips every float64 exactly
    np.savetxt(path, table, delimiter=",", header=_header(names), comments="", fmt="%.17g")
    return path


def plot_result(result: Result, path: str | Path, *, group_by: str = "unit", title: str | None = None) -> Path:
    """One subplot per unit (``group_by="unit"``) or per component
    (``group_by="component"``), sharing the time axis; saved as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if group_by not in ("unit", "component"):
        raise ValueError(f"group_by must be 'unit' or 'component', not {group_by!r}")
    groups: dict[str, list[str]] = {}
    for name in result.names:
        if group_by == "unit":
            key = result.units.get(name) or "-"
        else:
            key = name.split(".", 1)[0]
        groups.setdefault(key, []).append(name)
    n = max(len(groups), 1)
    fig, axes = plt.subplots(n, 1, sharex=True, figsize=(9, 2.4 * n + 0.8), squeeze=False)
    t = result.time
    for ax, (key, names) in zip(axes[:, 0], groups.items()):
        names = [n for n in names if not _is_text(result.data, n)]  # String outputs are not plotted
        if len(names) > 10:  # default cycle repeats after 10 colours
            ax.set_prop_cycle(color=plt.cm.tab20(np.linspace(0, 1, 20))[: len(names)])
        for name in names:
            ax.plot(t, result.data[name], label=name, drawstyle="steps-post" if len(t) < 60 else "default")
        ax.set_ylabel(f"[{key}]" if group_by == "unit" else key)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small", ncol=max(1, min(4, len(names))))
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title or f"{result.system} ({result.algorithm}, h = {result.step:g} s)")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def read_csv(path: str | Path) -> np.ndarray:
    """Read a CSV written by :func:`write_csv` as a structured array."""
    path = Path(path)
    with open(path, newline="") as f:
        header = next(csv.reader([f.readline().strip()]))
        first = f.readline()
    if '"' in first:  # String columns: quoted
        with open(path, newline="") as f:
            f.readline()
            rows = list(csv.reader(f, quoting=csv.QUOTE_NONNUMERIC))
        text = [isinstance(v, str) for v in rows[0]]
        data = np.empty(len(rows), dtype=[(n, object if t else np.float64) for n, t in zip(header, text)])
        for j, n in enumerate(header):
            data[n] = [r[j] for r in rows]
        return data
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    data = np.empty(len(table), dtype=[(n, np.float64) for n in header])
    for j, n in enumerate(header):
        data[n] = table[:, j]
    return data


def plot_csv(csv: str | Path, variables: Sequence[str], path: str | Path | None = None) -> Path:
    """Plot ``variables`` (matched by suffix, :func:`match_names`) of a result
    CSV against time, one subplot each; PNG next to the CSV by default."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = read_csv(csv)
    names = match_names([n for n in data.dtype.names if n != "time"], variables)
    path = Path(path) if path is not None else Path(csv).with_suffix(".png")
    fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(9, 2.2 * len(names) + 0.8), squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        ax.plot(data["time"], data[name])
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(Path(csv).name)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
