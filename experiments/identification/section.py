"""Report section of the identification (Wu et al. section 3-4, Tables 2-4).

Uses the cached :func:`experiments.identification.identify` (the same models the
GainScheduledARX and RBFARXLQR FMUs carry), so it costs nothing when
``build_fmus.py`` already ran.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from experiments.numbers import round_sig
from experiments.report import Section, Table

from .cache import identify
from .plots import plot_global
from .tables import PAPER, TITLES

AXES = ("pitch", "roll", "yaw")


def report_section(out_dir: Path) -> tuple[Section, dict]:
    ident = identify()
    tabs = ident.tables
    paper = PAPER
    sec = Section("Identification: modelling accuracy (the paper's Tables 2-4)", paragraphs=[
        "16 local data sets, one per working region of eq. (15): the truth plant held at the region's centre "
        "by the physical-model LQR and excited by 1.0 V white noise on every motor (seeded by region); the "
        "first 600 samples identify, the last 400 test. Global set: sine setpoints over the whole envelope "
        "plus the same noise, 1,400 samples, the first 800 identify the RBF-ARX model (SNPOM), the last 600 "
        "test it. Figures: the standard deviation of the one-step-ahead prediction residual on the local "
        "test data [deg], ours beside the paper's, and the rms: the physical model ignores trim and gravity, "
        "so its residual is biased and its std hides most of its error.",
        f"AIC orders: ARX ny={ident.arx_orders['ny']}, nu={ident.arx_orders['nu']}, "
        f"nk={ident.arx_orders['nk']} (minimum of the AIC summed over the 16 regions; paper 3, 1, 2); "
        f"RBF-ARX ny={ident.rbfarx.ny}, nu={ident.rbfarx.nu}, nk={ident.rbfarx.nk}, h={ident.rbfarx.h} "
        "(eq. 28; paper 3, 1, 2, 1). nk = 1 because the 40 ms rotor lag is shorter than Ts."])
    res: dict = {"orders": {"arx": {k: ident.arx_orders[k] for k in ("ny", "nu", "nk")},
                            "rbfarx": {"ny": ident.rbfarx.ny, "nu": ident.rbfarx.nu, "nk": ident.rbfarx.nk,
                                       "h": ident.rbfarx.h}},
                 "arx_aic_table": ident.arx_orders["table"],
                 "rbfarx_candidates": [{k: c[k] for k in ("orders", "aic_paper", "aic_count")}
                                       for c in ident.rbf_orders],
                 "tables": {k: tabs[k] for k in ("arx", "physical", "rbfarx")},
                 "global": tabs["global"],
                 "paper": {k: v.tolist() for k, v in paper.items()}}
    for key in ("arx", "physical", "rbfarx"):
        std, rms, p = np.asarray(tabs[key]["std"]), np.asarray(tabs[key]["rms"]), paper[key]
        rows = [[i + 1] + [v for a in range(3) for v in (std[i, a], p[i, a], rms[i, a])] for i in range(16)]
        rows.append(["mean"] + [v for a in range(3) for v in (std[:, a].mean(), p[:, a].mean(), rms[:, a].mean())])
        sec.tables.append(Table(f"{TITLES[key]}: one-step residual [deg]",
                                ["region"] + [f"{a} {w}" for a in AXES for w in ("std", "paper std", "rms")],
                                rows))
    aic = sorted(ident.arx_orders["table"], key=lambda r: r["aic_sum"])[:8]
    sec.tables.append(Table("ARX order search (AIC summed over the 16 regions, best 8 of the grid)",
                            ["ny", "nu", "nk", "parameters", "AIC"],
                            [[r["ny"], r["nu"], r["nk"], r["n_params"], r["aic_sum"]] for r in aic]))
    sec.tables.append(Table("RBF-ARX order candidates (global identification data)",
                            ["ny, nu, nk, h", "AIC eq. (28)", "AIC (parameter count)"],
                            [[", ".join(map(str, c["orders"])), c["aic_paper"], c["aic_count"]]
                             for c in ident.rbf_orders]))
    g = tabs["global"]
    sec.tables.append(Table("Global test data (last 600 samples): one-step residual [deg]",
                            ["model"] + [f"{a} {w}" for a in AXES for w in ("std", "rms")],
                            [[m] + [v for a in range(3) for v in (g[m]["std"][a], g[m]["rms"][a])]
                             for m in ("rbfarx", "physical")]))
    for p in plot_global(ident, out_dir / "figures"):
        sec.figures.append((str(p.relative_to(out_dir)), p.stem.replace("_", " ")))
    # the claim: both identified models beat the physical model in every region and axis
    # compared at 10 significant digits (experiments.numbers): a tie cannot flip with the summation order
    sig = np.vectorize(round_sig, otypes=[float])
    phys = sig(np.asarray(tabs["physical"]["std"]))
    arx = sig(np.asarray(tabs["arx"]["std"]))
    rbf = sig(np.asarray(tabs["rbfarx"]["std"]))
    res["identified_beat_physical"] = bool(np.all(arx < phys) and np.all(rbf < phys))
    res["identified_beat_physical_detail"] = (
        f"residual std below the physical model's in {int(np.sum(arx < phys))}/48 (ARX) and "
        f"{int(np.sum(rbf < phys))}/48 (RBF-ARX) region-axis cells; worst ratio physical/identified "
        f"{float(np.min(phys / arx)):.2f} (ARX), {float(np.min(phys / rbf)):.2f} (RBF-ARX); mean std "
        f"{float(arx.mean()):.3f} / {float(rbf.mean()):.3f} / {float(phys.mean()):.3f} deg (ARX / RBF-ARX / physical)")
    res["rbf_close_to_arx"] = bool(abs(rbf.mean() - arx.mean()) < 0.2 * arx.mean())
    return sec, res
