"""Figures of the report, in the style of the paper's: outputs with setpoints, inputs, region index."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from experiments.analysis import AXES, VOLTS
from sysid.regions import regions

COLORS = {"pitch": "tab:blue", "roll": "tab:orange", "yaw": "tab:green",
          "Vf": "tab:blue", "Vr": "tab:orange", "Vl": "tab:green", "Vb": "tab:red"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def run_figure(data: np.ndarray, path: Path, title: str, show_region: bool = False,
               show_disturbance: bool = False) -> Path:
    """Angles with setpoints (top), commands (middle), optionally the region index (bottom)."""
    plt = _plt()
    n = 3 if show_region else 2
    fig, ax = plt.subplots(n, 1, figsize=(9, 2.3 * n + 0.6), sharex=True)
    t = data["time"]
    for a in AXES:
        ax[0].plot(t, data[f"plant.{a}"], color=COLORS[a], lw=1.1, label=a)
        ax[0].plot(t, data[f"setpoints.{a}_ref"], color=COLORS[a], lw=0.8, ls="--")
    ax[0].set_ylabel("angle [deg]")
    ax[0].legend(loc="upper right", ncol=3, fontsize=8)
    for v in VOLTS:
        ax[1].plot(t, data[f"controller.{v}"], color=COLORS[v], lw=0.9, label=v)
        if show_disturbance:
            d = data[f"disturbance.d{v}"]
            if np.any(d != 0):
                ax[1].plot(t, d, color=COLORS[v], lw=0.8, ls=":")
    ax[1].set_ylabel("command [V]")
    ax[1].legend(loc="upper right", ncol=4, fontsize=8)
    if show_region:
        ax[2].step(t, regions(data["plant.pitch"], data["plant.roll"]), where="post", color="0.6", lw=0.8,
                   label="eq. (15) of the measured angles")
        if "controller.region" in (data.dtype.names or ()):
            active = np.where(data["controller.region"] >= 1, data["controller.region"], np.nan)  # 0: no sample yet
            ax[2].step(t, active, where="post", color="k", lw=1.1,
                       label="gain in use (relay with hysteresis)")
        ax[2].legend(loc="upper right", fontsize=8)
        ax[2].set_ylabel("region (eq. 15)")
        ax[2].set_ylim(0.5, 16.5)
    for a in ax:
        a.grid(alpha=0.3)
    ax[-1].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def comparison_figure(runs: dict[str, np.ndarray], axis: str, path: Path, title: str) -> Path:
    """One axis of several controllers on the same experiment."""
    plt = _plt()
    fig, ax = plt.subplots(1, 1, figsize=(9, 3.2))
    first = next(iter(runs.values()))
    ax.plot(first["time"], first[f"setpoints.{axis}_ref"], "k--", lw=0.8, label="setpoint")
    for name, d in runs.items():
        ax.plot(d["time"], d[f"plant.{axis}"], lw=1.0, label=name)
    ax.set_ylabel(f"{axis} [deg]")
    ax.set_xlabel("time [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=3)
    ax.set_title(title, fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
