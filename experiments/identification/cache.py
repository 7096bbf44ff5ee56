"""The identification pipeline and its cache: :func:`identify`.

:func:`identify` runs the experiments, fits the models (per region a MIMO
ARX, eq. 16, at the orders of the summed AIC, :func:`sysid.arx.order_search`;
one MIMO RBF-ARX, eq. 24, by SNPOM on the global identification data, orders
by the AIC of eq. 28) and the tables, and stores data sets, models and tables
under ``build/identification/<key>/`` where ``key`` hashes every input (plant
parameters, experiment definitions, seeds, order grids, and the source code of
the packages involved), so ``build_fmus.py`` re-identifies only when one of
them changes.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sysid.arx import ArxModel, OrderSearchResult, order_search
from sysid.data import IdData
from sysid.rbfarx import RbfArxModel, fit_rbfarx

from experiments.numbers import round_sig

from .definitions import IdentificationConfig, default_config
from .runners import run_experiment
from .tables import _stats, accuracy_tables, format_arx_order_table, format_tables, physical_model_predict

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_CACHE = ROOT / "build" / "identification"

#: Source files whose code defines the identification results (part of the cache key).
_CODE_FILES = ("sysid/arx.py", "sysid/rbfarx.py", "sysid/_regress.py", "sysid/_detlin.py", "sysid/data.py",
               "sysid/regions.py", "experiments/identification/definitions.py",
               "experiments/identification/runners.py", "experiments/identification/tables.py",
               "experiments/identification/cache.py",
               "experiments/paper.py", "plant_model/params.py", "plant_model/testbed.py",
               "controller_fmu/lqr.py", "controller_fmu/physical_lqr.py", "controller_fmu/physical_model.py",
               "signals/schedule.py", "experiments/inprocess.py")


def _code_digest() -> str:
    h = hashlib.sha256()
    for rel in _CODE_FILES:
        p = ROOT / rel
        h.update(rel.encode())
        h.update(p.read_bytes() if p.is_file() else b"<missing>")
    return h.hexdigest()


def cache_key(config: IdentificationConfig) -> str:
    """Hash of every input of :func:`identify` (config and the code that uses it)."""
    blob = json.dumps({"config": config.to_jsonable(), "code": _code_digest()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


@dataclass
class Identification:
    """Results of :func:`identify` (loaded from the cache or freshly computed).

    Attributes
    ----------
    local_data : list of IdData
        The 16 local data sets (full records).
    global_data : IdData
    arx : list of ArxModel
        One per region (index 0 = region 1), at the common AIC orders.
    arx_orders : dict
        ``{"ny", "nu", "nk"}`` selected (common to all regions), the per-region
        AIC optima and the summed AIC table.
    rbfarx : RbfArxModel
    rbf_orders : list of dict
        The RBF-ARX candidates with their AIC (eq. 28 as printed and by count).
    tables : dict
        :func:`accuracy_tables` output, plus ``"global"`` residual stats.
    path : Path
        Cache folder.
    """

    local_data: list
    global_data: IdData
    arx: list
    arx_orders: dict
    rbfarx: RbfArxModel
    rbf_orders: list
    tables: dict
    path: Path
    timings: dict = field(default_factory=dict)

    def local_split(self, region: int) -> tuple[IdData, IdData]:
        exp = self.local_data[region - 1]
        n = int(exp.metadata["definition"]["n_identify"])
        return exp.split(n)

    def global_split(self) -> tuple[IdData, IdData]:
        return self.global_data.split(int(self.global_data.metadata["definition"]["n_identify"]))

    def summary(self) -> str:
        o = self.arx_orders
        lines = [f"identification cache: {self.path}",
                 f"ARX orders (min summed AIC over 16 regions): ny={o['ny']} nu={o['nu']} nk={o['nk']} "
                 f"(paper ny=3 nu=1 nk=2)",
                 "per-region AIC optimum: " + ", ".join(f"{i + 1}:{tuple(b)}" for i, b in enumerate(o["per_region"])),
                 f"RBF-ARX orders: ny={self.rbfarx.ny} nu={self.rbfarx.nu} nk={self.rbfarx.nk} h={self.rbfarx.h} "
                 "(paper 3, 1, 2, 1)"]
        for c in self.rbf_orders:
            lines.append(f"  candidate {tuple(c['orders'])}: AIC(eq. 28) {c['aic_paper']:.1f}, "
                         f"AIC(count) {c['aic_count']:.1f}, SNPOM {c['elapsed']:.1f} s")
        return "\n".join(lines)


#: significant digits of an AIC when orders are compared: a tie at this precision goes to the
#: first order of the grid, so a difference in the last bits cannot swap two orders
AIC_DIGITS = 10


def _first_min(values) -> int:
    """Index of the smallest value compared at :data:`AIC_DIGITS` significant digits (ties: the first)."""
    r = [round_sig(float(v), AIC_DIGITS) for v in values]
    return min(range(len(r)), key=lambda i: (r[i], i))


def _select_arx_orders(searches: list[OrderSearchResult]) -> dict[str, Any]:
    total = sum(s.table["aic"] for s in searches)
    t0 = searches[0].table
    k = _first_min(total)
    rows = [{"ny": int(t0["ny"][i]), "nu": int(t0["nu"][i]), "nk": int(t0["nk"][i]),
             "n_params": int(t0["n_params"][i]), "aic_sum": float(total[i])} for i in range(len(t0))]
    per_region = []
    for s in searches:
        j = _first_min(s.table["aic"])
        per_region.append([int(s.table["ny"][j]), int(s.table["nu"][j]), int(s.table["nk"][j])])
    return {"ny": rows[k]["ny"], "nu": rows[k]["nu"], "nk": rows[k]["nk"], "index": k,
            "per_region": per_region, "table": rows}


def _compute(config: IdentificationConfig, out: Path, runner: str, log) -> dict[str, Any]:
    timings: dict[str, float] = {}
    (out / "data").mkdir(parents=True)
    (out / "arx").mkdir()
    t = time.perf_counter()
    local = [run_experiment(e, config, runner) for e in config.local]
    glob = run_experiment(config.global_, config, runner)
    timings["experiments_s"] = time.perf_counter() - t
    log(f"experiments: {timings['experiments_s']:.1f} s")
    for d, e in zip(local, config.local):
        d.save(out / "data" / f"{e.name}.npz")
    glob.save(out / "data" / "global.npz")
    # ARX per region, AIC over the grid, common orders
    t = time.perf_counter()
    splits = [d.split(e.n_identify) for d, e in zip(local, config.local)]
    searches = [order_search(ident, *config.arx_grid) for ident, _ in splits]
    orders = _select_arx_orders(searches)
    arx = [s.models[orders["index"]] for s in searches]
    for m, e in zip(arx, config.local):
        m.metadata = {"region": e.region, "data": e.name, "samples": [0, e.n_identify]}
        m.save(out / "arx" / f"{e.name}.json")
    timings["arx_s"] = time.perf_counter() - t
    (out / "arx_orders.json").write_text(json.dumps(orders, indent=1))
    (out / "arx_aic_table.txt").write_text(format_arx_order_table(orders) + "\n")
    # RBF-ARX by SNPOM: candidates by AIC (eq. 28), the best refitted with all starts
    # (the same fit when the grid already used them: SNPOM is deterministic)
    g_ident, g_test = glob.split(config.global_.n_identify)
    cands, fits = [], []
    for ny, nu, nk, h in config.rbf_grid:
        fit = fit_rbfarx(g_ident, ny, nu, nk, h, n_starts=config.rbf_grid_starts, seed=config.rbf_seed)
        fits.append(fit)
        cands.append({"orders": [ny, nu, nk, h], "aic_paper": fit.model.aic("paper"),
                      "aic_count": fit.model.aic("count"), "elapsed": fit.elapsed,
                      "cost": [s.cost for s in fit.starts], "best_start": fit.best,
                      "iterations": [s.nit for s in fit.starts], "status": [s.message for s in fit.starts]})
        log(f"RBF-ARX {(ny, nu, nk, h)}: AIC {cands[-1]['aic_paper']:.1f} ({fit.elapsed:.1f} s)")
    best = min(range(len(cands)), key=lambda i: (round_sig(cands[i]["aic_paper"], AIC_DIGITS), i))
    ny, nu, nk, h = cands[best]["orders"]
    t = time.perf_counter()
    if config.rbf_starts == config.rbf_grid_starts:
        fit = fits[best]
    else:
        fit = fit_rbfarx(g_ident, ny, nu, nk, h, n_starts=config.rbf_starts, seed=config.rbf_seed)
    timings["snpom_final_s"] = time.perf_counter() - t
    timings["snpom_grid_s"] = sum(c["elapsed"] for c in cands)
    rbf = fit.model
    rbf.metadata = {"estimator": "SNPOM", "data": "global", "samples": [0, config.global_.n_identify],
                    "n_starts": config.rbf_starts, "seed": config.rbf_seed,
                    "start_costs": [s.cost for s in fit.starts], "best_start": fit.best,
                    "elapsed_s": fit.elapsed}
    rbf.save(out / "rbfarx.json")
    np.savez(out / "snpom_history.npz", **{f"start_{i}": s.history for i, s in enumerate(fit.starts)})
    (out / "rbf_orders.json").write_text(json.dumps(cands, indent=1))
    # tables
    tables = accuracy_tables([te for _, te in splits], arx, rbf)
    gres = {"rbfarx": _stats(rbf.residuals(g_test)), "physical": _stats(g_test.y - physical_model_predict(g_test))}
    tables["global"] = gres
    (out / "tables.json").write_text(json.dumps(tables, indent=1))
    (out / "tables.md").write_text(format_tables(tables))
    timings["total_s"] = sum(timings.values())
    return timings


def _load(config: IdentificationConfig, path: Path) -> Identification:
    local = [IdData.load(path / "data" / f"{e.name}.npz") for e in config.local]
    glob = IdData.load(path / "data" / "global.npz")
    arx = [ArxModel.load(path / "arx" / f"{e.name}.json") for e in config.local]
    manifest = json.loads((path / "manifest.json").read_text())
    return Identification(local, glob, arx, json.loads((path / "arx_orders.json").read_text()),
                          RbfArxModel.load(path / "rbfarx.json"),
                          json.loads((path / "rbf_orders.json").read_text()),
                          json.loads((path / "tables.json").read_text()), path,
                          manifest.get("timings", {}))


def identify(config: IdentificationConfig | None = None, cache_dir: Path | str | None = None,
             force: bool = False, runner: str = "inprocess", verbose: bool = False) -> Identification:
    """Run (or load from the cache) the experiments, the models and the tables.

    Parameters
    ----------
    cache_dir : path, optional
        Default ``build/identification`` (env ``SYSID_CACHE`` overrides).
    force : bool
        Recompute even if a cached result with the same key exists.
    runner : {"inprocess", "cosim"}
        How the experiments run (same numbers; not part of the key).
    """
    config = config or default_config()
    base = Path(cache_dir or os.environ.get("SYSID_CACHE") or DEFAULT_CACHE)
    key = cache_key(config)
    path = base / key
    log = print if verbose else (lambda *a: None)
    if path.is_dir() and (path / "manifest.json").is_file() and not force:
        return _load(config, path)
    base.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}.", dir=base))
    try:
        work = tmp / "out"
        timings = _compute(config, work, runner, log)
        (work / "config.json").write_text(json.dumps(config.to_jsonable(), indent=1))
        (work / "manifest.json").write_text(json.dumps({"key": key, "runner": runner, "timings": timings,
                                                        "code_files": list(_CODE_FILES)}, indent=1))
        if path.exists():  # a stale or forced result
            shutil.rmtree(path, ignore_errors=True)
        try:
            os.replace(work, path)  # atomic publish: readers never see a half-written folder
        except OSError:
            if not (path / "manifest.json").is_file():  # not a concurrent identical run: a real error
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    _prune(base, keep=KEEP_CACHED)
    ident = _load(config, path)
    (base / "summary.md").write_text(  # stable name for the README/report
        f"# Identification summary (cache key {key})\n\n```\n{ident.summary()}\n\n"
        f"{format_arx_order_table(ident.arx_orders, top=12)}\n```\n\n{format_tables(ident.tables)}")
    return ident


KEEP_CACHED = 4  # identification results kept in the cache folder (newest first)


def _prune(base: Path, keep: int) -> None:
    """Delete all but the ``keep`` newest cached results (stale keys pile up otherwise)."""
    done = [p for p in base.iterdir() if p.is_dir() and not p.name.startswith(".")
            and (p / "manifest.json").is_file()]
    done.sort(key=lambda p: (p / "manifest.json").stat().st_mtime, reverse=True)
    for p in done[keep:]:
        shutil.rmtree(p, ignore_errors=True)
