"""Plots of the global identification test data (PNG)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sysid.data import TS

from .cache import Identification
from .tables import physical_model_predict


def plot_global(ident: Identification, out_dir: Path | str) -> list[Path]:
    """Residual histograms and predicted-vs-measured plots on the global test data (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    _, test = ident.global_split()
    pred = ident.rbfarx.predict(test)
    phys = physical_model_predict(test)
    t = test.time + test.metadata.get("t_first_sample", 0.0) + ident.global_data.metadata["definition"]["n_identify"] * TS
    names = ("pitch", "roll", "yaw")
    paths = []
    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for a in range(3):
        ax[a].plot(t, test.y[:, a], "k-", lw=1.0, label="measured")
        ax[a].plot(t, pred[:, a], "r--", lw=0.8, label="RBF-ARX one-step prediction")
        ax[a].set_ylabel(f"{names[a]} [deg]")
    ax[0].legend(loc="upper right")
    ax[-1].set_xlabel("time [s]")
    fig.suptitle("Global test data (last 600 samples): measured vs one-step-ahead prediction")
    fig.tight_layout()
    paths.append(out_dir / "global_prediction.png")
    fig.savefig(paths[-1], dpi=110, metadata={"Software": None})
    plt.close(fig)
    fig, ax = plt.subplots(2, 3, figsize=(12, 6))
    for row, (label, p) in enumerate((("RBF-ARX", pred), ("physical model", phys))):
        res = test.y - p
        for a in range(3):
            r = res[np.isfinite(res[:, a]), a]
            ax[row, a].hist(r, bins=40, color="C0" if row == 0 else "C3")
            ax[row, a].set_title(f"{label}: {names[a]} (std {r.std():.3f}, rms {np.sqrt((r ** 2).mean()):.3f})",
                                 fontsize=9)
            ax[row, a].set_xlabel("residual [deg]")
    fig.tight_layout()
    paths.append(out_dir / "global_residual_histograms.png")
    fig.savefig(paths[-1], dpi=110, metadata={"Software": None})
    plt.close(fig)
    return paths
