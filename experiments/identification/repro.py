"""Is the identification the same whatever the BLAS kernel and thread count? (issue 19)

``python -m experiments.identification.repro reduced --out a.json`` runs a
reduced but representative identification and writes what it found, with the
OpenBLAS kernel that ran it; ``... full --out a.json --cache DIR`` runs the
whole :func:`~experiments.identification.identify` (forced, in ``DIR``);
``... compare a.json b.json`` says where two such files differ. Run them under
``OPENBLAS_CORETYPE=Prescott`` (SSE only), ``Nehalem``, the default, and
``OPENBLAS_NUM_THREADS=1`` or ``2``: the orders are the same, every AIC to
1e-9 relative and every model parameter to 1e-8 relative (in fact the same
bits: nothing in the identification goes through BLAS, see
:mod:`sysid._detlin`). ``tests/test_reproducibility.py`` runs the reduced
check; ``make repro-check`` the full one with the main job
(:mod:`experiments.repro_check`).

The reduced identification: the global experiment and two local ones run
(the same code and seeds as :func:`identify`), the ARX AIC order search on
the two regions (the whole grid), and SNPOM on two RBF-ARX candidates - (3,
1, 2, 2), which has several local minima (three seeded starts, each to at
most ``max_iter`` LM iterations), and the chosen (4, 3, 1, 1) run to
convergence - the orders picked by the AIC of eq. (28).
"""
from __future__ import annotations

import argparse
import ctypes
import glob
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

#: tolerances of the issue: AIC values and model parameters, relative
AIC_RTOL, PARAM_RTOL = 1e-9, 1e-8
#: RBF-ARX candidates of the reduced run: (orders, starts, LM iteration cap)
REDUCED_RBF = (((3, 1, 2, 2), 3, 40), ((4, 3, 1, 1), 1, 2000))
REDUCED_REGIONS = (6, 11)
_RBF_KEYS = ("Z_Y", "lam_Y", "Z_U", "lam_U", "Cw", "Aw", "Bw", "Sigma")


def blas_info() -> dict[str, Any]:
    """The OpenBLAS kernels numpy and scipy loaded (``OPENBLAS_CORETYPE`` picks them) and the
    thread setting; ``None`` where the library does not say."""
    names = {}
    site = Path(np.__file__).resolve().parents[1]
    for lib, pattern, symbols in (
            ("numpy", "numpy.libs/*openblas*.so*", ("scipy_openblas_get_corename64_", "openblas_get_corename64_",
                                                    "openblas_get_corename")),
            ("scipy", "scipy.libs/*openblas*.so*", ("scipy_openblas_get_corename", "openblas_get_corename"))):
        names[lib] = None
        for path in sorted(glob.glob(str(site / pattern))):
            try:
                handle = ctypes.CDLL(path)
            except OSError:
                continue
            for sym in symbols:
                fn = getattr(handle, sym, None)
                if fn is not None:
                    fn.restype = ctypes.c_char_p
                    names[lib] = fn().decode()
                    break
    return {"corename": names, "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS")}


def _rbf_record(fit) -> dict[str, Any]:
    m = fit.model
    return {"orders": [m.ny, m.nu, m.nk, m.h], "aic_paper": m.aic("paper"), "aic_count": m.aic("count"),
            "costs": [s.cost for s in fit.starts], "best_start": fit.best,
            "status": [s.status for s in fit.starts], "iterations": [s.nit for s in fit.starts],
            "params": {k: np.asarray(getattr(m, k)).ravel().tolist() for k in _RBF_KEYS},
            "elapsed_s": fit.elapsed}


def reduced() -> dict[str, Any]:
    """The reduced identification (module docstring); numbers only, JSON-ready."""
    import time

    from sysid.arx import order_search
    from sysid.rbfarx import fit_rbfarx

    from .cache import _first_min, _select_arx_orders
    from .definitions import default_config
    from .runners import run_experiment

    t0 = time.perf_counter()
    config = default_config()
    local = [config.local[r - 1] for r in REDUCED_REGIONS]
    datas = [run_experiment(e, config) for e in local]
    glob_data = run_experiment(config.global_, config)
    searches = [order_search(d.split(e.n_identify)[0], *config.arx_grid) for d, e in zip(datas, local)]
    orders = _select_arx_orders(searches)
    g_ident, _ = glob_data.split(config.global_.n_identify)
    cands = []
    for (ny, nu, nk, h), starts, max_iter in REDUCED_RBF:
        cands.append(_rbf_record(fit_rbfarx(g_ident, ny, nu, nk, h, n_starts=starts, seed=config.rbf_seed,
                                            max_iter=max_iter)))
    best = _first_min([c["aic_paper"] for c in cands])
    return {"blas": blas_info(),
            "data": {"global_u_sum": float(np.add.reduce(glob_data.u.ravel())),
                     "global_y_sum": float(np.add.reduce(glob_data.y.ravel()))},
            "arx": {"orders": [orders["ny"], orders["nu"], orders["nk"]], "per_region": orders["per_region"],
                    "aic": [r["aic_sum"] for r in orders["table"]],
                    "params": [np.concatenate([m.A.ravel(), m.B.ravel(), m.Y0.ravel()]).tolist()
                               for m in (s.models[orders["index"]] for s in searches)]},
            "rbfarx": {"orders": cands[best]["orders"], "candidates": cands},
            "elapsed_s": time.perf_counter() - t0}


def full(cache_dir: Path) -> dict[str, Any]:
    """The whole identification, forced into ``cache_dir``; the same record as :func:`reduced`."""
    import time

    from .cache import identify

    t0 = time.perf_counter()
    ident = identify(cache_dir=cache_dir, force=True)
    rbf = ident.rbfarx
    o = ident.arx_orders
    return {"blas": blas_info(),
            "data": {"global_u_sum": float(np.add.reduce(ident.global_data.u.ravel())),
                     "global_y_sum": float(np.add.reduce(ident.global_data.y.ravel()))},
            "arx": {"orders": [o["ny"], o["nu"], o["nk"]], "per_region": o["per_region"],
                    "aic": [r["aic_sum"] for r in o["table"]],
                    "params": [np.concatenate([m.A.ravel(), m.B.ravel(), m.Y0.ravel()]).tolist() for m in ident.arx]},
            "rbfarx": {"orders": [rbf.ny, rbf.nu, rbf.nk, rbf.h],
                       "candidates": [{"orders": c["orders"], "aic_paper": c["aic_paper"], "aic_count": c["aic_count"],
                                       "costs": c["cost"], "elapsed_s": c["elapsed"]} for c in ident.rbf_orders],
                       "params": {k: np.asarray(getattr(rbf, k)).ravel().tolist() for k in _RBF_KEYS}},
            "tables": ident.tables, "timings": ident.timings, "elapsed_s": time.perf_counter() - t0}


def _rel(a: float, b: float) -> float:
    if a == b:
        return 0.0
    return abs(a - b) / max(abs(a), abs(b))


def compare(a: dict, b: dict, aic_rtol: float = AIC_RTOL, param_rtol: float = PARAM_RTOL) -> tuple[list[str], dict]:
    """Differences between two records of :func:`reduced` or :func:`full` beyond the tolerances,
    and the largest relative differences seen (``{"aic": .., "params": ..}``)."""
    problems: list[str] = []
    worst = {"aic": 0.0, "params": 0.0}

    def aic(where, x, y):
        r = _rel(x, y)
        worst["aic"] = max(worst["aic"], r)
        if not r <= aic_rtol:
            problems.append(f"{where}: AIC {x!r} != {y!r} (relative {r:.2e} > {aic_rtol:g})")

    def params(where, x, y):
        x, y = np.asarray(x, float), np.asarray(y, float)
        if x.shape != y.shape:
            problems.append(f"{where}: shapes {x.shape} != {y.shape}")
            return
        scale = max(float(np.max(np.abs(x))), float(np.max(np.abs(y))), 1e-300) if x.size else 1.0
        r = float(np.max(np.abs(x - y))) / scale if x.size else 0.0  # relative to the block's largest entry
        worst["params"] = max(worst["params"], r)
        if not r <= param_rtol:
            problems.append(f"{where}: parameters differ by {r:.2e} relative (> {param_rtol:g})")

    for key in ("arx", "rbfarx"):
        if a[key]["orders"] != b[key]["orders"]:
            problems.append(f"{key} orders {a[key]['orders']} != {b[key]['orders']}")
    if a["arx"]["per_region"] != b["arx"]["per_region"]:
        problems.append(f"ARX per-region orders {a['arx']['per_region']} != {b['arx']['per_region']}")
    for i, (x, y) in enumerate(zip(a["arx"]["aic"], b["arx"]["aic"])):
        aic(f"ARX grid row {i}", x, y)
    for i, (x, y) in enumerate(zip(a["arx"]["params"], b["arx"]["params"])):
        params(f"ARX model {i}", x, y)
    for ca, cb in zip(a["rbfarx"]["candidates"], b["rbfarx"]["candidates"]):
        where = f"RBF-ARX {tuple(ca['orders'])}"
        if ca["orders"] != cb["orders"]:
            problems.append(f"{where}: candidate orders {ca['orders']} != {cb['orders']}")
            continue
        aic(where + " (eq. 28)", ca["aic_paper"], cb["aic_paper"])
        aic(where + " (count)", ca["aic_count"], cb["aic_count"])
        if "best_start" in ca and ca["best_start"] != cb["best_start"]:
            problems.append(f"{where}: best start {ca['best_start']} != {cb['best_start']}")
        if "params" in ca:
            for k in _RBF_KEYS:
                params(f"{where} {k}", ca["params"][k], cb["params"][k])
    if "params" in a["rbfarx"]:
        for k in _RBF_KEYS:
            params(f"RBF-ARX model {k}", a["rbfarx"]["params"][k], b["rbfarx"]["params"][k])
    return problems, worst


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("reduced", help="the reduced identification")
    r.add_argument("--out", type=Path, required=True)
    f = sub.add_parser("full", help="the whole identification, forced into --cache")
    f.add_argument("--out", type=Path, required=True)
    f.add_argument("--cache", type=Path, required=True)
    c = sub.add_parser("compare", help="compare two records")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    args = ap.parse_args(argv)
    if args.cmd == "compare":
        a, b = (json.loads(p.read_text()) for p in (args.a, args.b))
        problems, worst = compare(a, b)
        print(f"{args.a} ({a['blas']}) vs {args.b} ({b['blas']}): largest relative difference "
              f"AIC {worst['aic']:.2e}, parameters {worst['params']:.2e}")
        for p in problems:
            print("  " + p)
        print("same identification" if not problems else f"{len(problems)} differences")
        return 1 if problems else 0
    rec = reduced() if args.cmd == "reduced" else full(args.cache)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rec, indent=1, allow_nan=True))
    print(f"{args.cmd} identification ({rec['blas']['corename']}, threads {rec['blas']['OPENBLAS_NUM_THREADS']}): "
          f"ARX {rec['arx']['orders']}, RBF-ARX {rec['rbfarx']['orders']}, {rec['elapsed_s']:.1f} s -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
