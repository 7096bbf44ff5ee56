"""The accuracy tables of the identification (the paper's Tables 2-4) and the AIC order table.

Std and rms of the one-step-ahead residuals of the physical model (eq. 5,
ZOH-discretised, ``Us = 0``), the ARX model-set and the RBF-ARX model on the
local test data; the published figures are in :mod:`experiments.paper`.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from controller_fmu.physical_model import physical_model
from experiments.paper import PAPER_TABLE2, PAPER_TABLE3, PAPER_TABLE4
from sysid._detlin import matmul
from sysid.arx import ArxModel
from sysid.data import IdData
from sysid.rbfarx import RbfArxModel

#: The paper's table per model.
TITLES = {"arx": "Table 2: ARX model-set", "physical": "Table 3: physical model", "rbfarx": "Table 4: MIMO RBF-ARX"}
#: The paper's residual std [deg] per model (rows: regions 1..16; columns: pitch, roll, yaw).
PAPER = {"arx": PAPER_TABLE2, "physical": PAPER_TABLE3, "rbfarx": PAPER_TABLE4}


# ---------------------------------------------------------------------- physical model predictor
def physical_model_predict(data: IdData, nominal=None) -> np.ndarray:
    """One-step-ahead prediction of the physical model, eq. (5), ZOH-discretised at Ts.

    Per axis eq. (5) is a double integrator ``y'' = b . U``; its exact
    zero-order-hold discretisation is
    ``y(t) = 2 y(t-1) - y(t-2) + Ts^2/2 b . (U(t-1) + U(t-2))``, with the
    paper's ``Us = 0`` (it knows no trim or gravity). First two rows NaN.
    """
    _, B, _ = physical_model(nominal)
    b = np.rad2deg(B[[1, 4, 7], :])  # deg/s^2 per V
    y, u = data.y, data.u
    out = np.full(y.shape, np.nan)
    out[2:] = 2.0 * y[1:-1] - y[:-2] + 0.5 * data.Ts ** 2 * matmul(u[1:-1] + u[:-2], np.ascontiguousarray(b.T))
    return out


def _stats(res: np.ndarray) -> dict[str, list[float]]:
    r = res[np.all(np.isfinite(res), axis=1)]
    return {"std": r.std(axis=0).tolist(), "rms": np.sqrt((r ** 2).mean(axis=0)).tolist(),
            "mean": r.mean(axis=0).tolist()}


def accuracy_tables(tests: Sequence[IdData], arx: Sequence[ArxModel], rbf: RbfArxModel) -> dict[str, Any]:
    """Std, rms and mean [deg] of the one-step residuals per region (rows) and axis (columns).

    Returns ``{"physical"|"arx"|"rbfarx": {"std"|"rms"|"mean": (16, 3) lists}}``.
    """
    out: dict[str, Any] = {k: {"std": [], "rms": [], "mean": []} for k in ("physical", "arx", "rbfarx")}
    for d, m in zip(tests, arx):
        for key, res in (("physical", d.y - physical_model_predict(d)), ("arx", m.residuals(d)),
                         ("rbfarx", rbf.residuals(d))):
            s = _stats(res)
            for k in ("std", "rms", "mean"):
                out[key][k].append(s[k])
    return out


def format_tables(tables: dict[str, Any]) -> str:
    """The three tables (ours std / rms beside the paper's std) as Markdown."""
    paper = PAPER
    lines = []
    for key in ("arx", "physical", "rbfarx"):
        std = np.asarray(tables[key]["std"])
        rms = np.asarray(tables[key]["rms"])
        lines.append(f"### {TITLES[key]}: one-step-ahead residual [deg], local test data")
        lines.append("")
        lines.append("| region | pitch std | (paper) | pitch rms | roll std | (paper) | roll rms "
                     "| yaw std | (paper) | yaw rms |")
        lines.append("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for i in range(std.shape[0]):
            cells = []
            for a in range(3):
                cells += [f"{std[i, a]:.4f}", f"({paper[key][i, a]:.4f})", f"{rms[i, a]:.4f}"]
            lines.append(f"| {i + 1} | " + " | ".join(cells) + " |")
        m = std.mean(axis=0)
        pm = paper[key].mean(axis=0)
        rm = rms.mean(axis=0)
        cells = []
        for a in range(3):
            cells += [f"{m[a]:.4f}", f"({pm[a]:.4f})", f"{rm[a]:.4f}"]
        lines.append("| mean | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def format_arx_order_table(orders: dict[str, Any], top: int | None = None) -> str:
    """The summed-AIC table of the ARX order search (sorted, best first)."""
    rows = sorted(orders["table"], key=lambda r: r["aic_sum"])
    if top:
        rows = rows[:top]
    lines = [f"{'ny':>3} {'nu':>3} {'nk':>3} {'params':>6} {'sum AIC (16 regions)':>22}", "-" * 41]
    for r in rows:
        lines.append(f"{r['ny']:>3} {r['nu']:>3} {r['nk']:>3} {r['n_params']:>6} {r['aic_sum']:>22.1f}")
    return "\n".join(lines)
