"""Simulation results: a structured array with a ``time`` field and one float
field per recorded variable ``"component.variable"``; CSV and PNG output."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Result", "write_csv", "plot_result"]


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

    def to_csv(self, path: str | Path) -> Path:
        """Write the data as CSV (header = field names); returns the path."""
        return write_csv(self.data, path)

    def plot(self, path: str | Path, *, group_by: str = "unit", title: str | None = None) -> Path:
        """Plot every recorded variable into a PNG; see :func:`plot_result`."""
        return plot_result(self, path, group_by=group_by, title=title)


def write_csv(data: np.ndarray, path: str | Path) -> Path:
    """Write a structured array as CSV with full float precision."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(data.dtype.names)
    table = np.column_stack([np.asarray(data[n], dtype=float) for n in names]) if len(data) else np.empty((0, len(names)))
    # %.17g round-trips every float64 exactly
    np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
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
        if len(names) > 10:  # default cycle repeats after 10 colours
            ax.set_prop_cycle(color=plt.cm.tab20(np.linspace(0, 1, 20))[: len(names)])
        for name in names:
            ax.plot(t, result.data[name], label=name, drawstyle="steps-post" if len(t) < 60 else "default")
        ax.set_ylabel(f"[{key}]" if group_by == "unit" else key)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small", ncol=min(4, len(names)))
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title or f"{result.system} ({result.algorithm}, h = {result.step:g} s)")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
