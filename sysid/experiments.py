"""Identification experiments on the truth plant and the models built from them.

This module is the design-time pipeline of Wu et al. 2013, sections 3-4:

1. **experiments** (typed, seeded, runner-independent definitions):

   * :class:`LocalExperiment` -- one per working region of eq. (15): the
     physical-model LQR holds the region's centre, seeded white noise on the
     four motor inputs (Disturbance FMU ``noise_std``/``noise_seed``) plus the
     plant's own turbulence make the rig swing a little inside the region;
   * :class:`GlobalExperiment` -- sine setpoints (Setpoints FMU
     ``<axis>_amplitude/_period/_phase``) swinging the whole envelope plus
     small white input noise, 1,400 samples at Ts = 0.1 s; the first 800
     identify, the last 600 test.

   Each experiment is the closed loop ``setpoints, disturbance -> plant <->
   PhysicalLQR`` and runs either as a co-simulation of the FMUs
   (``runner="cosim"``, :func:`experiment_system` gives the
   :class:`cosim.System`) or on the same pure cores in process
   (``runner="inprocess"``, :func:`experiments.inprocess.run_loop`, which
   reproduces the master's Gauss-Seidel co-simulation bit for bit; it is the
   default because it needs no built FMUs and is 50x faster).

2. **models**: per region a MIMO ARX (eq. 16) with an AIC order table
   (:func:`sysid.arx.order_search`); one MIMO RBF-ARX (eq. 24) by SNPOM on the
   global identification data, orders by the AIC of eq. (28).

3. **accuracy tables** (the paper's Tables 2-4): std and rms of the
   one-step-ahead residuals of the physical model (eq. 5, ZOH-discretised,
   ``Us = 0``), the ARX model-set and the RBF-ARX model on the local test data.

4. **cache**: :func:`identify` stores data sets, models and tables under
   ``build/identification/<key>/`` where ``key`` hashes every input (plant
   parameters, experiment definitions, seeds, order grids, and the source
   code of the packages involved), so ``build_fmus.py`` re-identifies only
   when one of them changes.

Command line: ``python -m sysid.experiments [--force] [--plots]`` prints the
tables and the AIC orders.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .arx import ArxModel, OrderSearchResult, order_search
from .data import TS, IdData
from .rbfarx import RbfArxModel, fit_rbfarx
from .regions import region_bounds, region_center, region_of  # noqa: F401 (part of this module's API)

__all__ = [
    "PAPER_TABLE2", "PAPER_TABLE3", "PAPER_TABLE4", "PAPER_ORDERS",
    "LocalExperiment", "GlobalExperiment", "IdentificationConfig", "Identification",
    "region_of", "region_center", "region_bounds", "default_config",
    "run_experiment", "experiment_system", "physical_model_predict", "accuracy_tables",
    "identify", "cache_key", "format_tables", "DEFAULT_CACHE",
]

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CACHE = ROOT / "build" / "identification"

#: Paper orders (section 3.1 and 4.1): ny, nu, nk (and h = 1 for the RBF-ARX).
PAPER_ORDERS = {"ny": 3, "nu": 1, "nk": 2, "h": 1}

# Wu et al. 2013, residual std [deg] per region (rows 1..16: pitch, roll, yaw).
PAPER_TABLE2 = np.array([  # 16 ARX models
    [0.08409, 0.15942, 0.05988], [0.08137, 0.14798, 0.06425], [0.07995, 0.14044, 0.06481],
    [0.07387, 0.13977, 0.05696], [0.08155, 0.15697, 0.05336], [0.07119, 0.11337, 0.05543],
    [0.06803, 0.12433, 0.06166], [0.07525, 0.13354, 0.04781], [0.07910, 0.13902, 0.05717],
    [0.09002, 0.09742, 0.05270], [0.07823, 0.11515, 0.05529], [0.08965, 0.14741, 0.05134],
    [0.09584, 0.12968, 0.06395], [0.09611, 0.09736, 0.05857], [0.10190, 0.10607, 0.05354],
    [0.10145, 0.13660, 0.06416]])
PAPER_TABLE3 = np.array([  # physical model
    [0.27540, 0.51759, 0.15524], [0.24629, 0.30584, 0.12272], [0.24464, 0.28601, 0.12955],
    [0.25461, 0.43836, 0.14071], [0.21382, 0.54285, 0.11951], [0.20383, 0.36895, 0.12767],
    [0.19917, 0.30248, 0.11814], [0.18682, 0.50068, 0.12215], [0.17178, 0.52032, 0.11861],
    [0.15259, 0.41090, 0.13090], [0.16282, 0.35907, 0.12595], [0.17483, 0.49034, 0.12552],
    [0.19508, 0.54313, 0.14181], [0.18419, 0.54569, 0.15156], [0.19212, 0.51051, 0.15662],
    [0.19985, 0.43155, 0.14126]])
PAPER_TABLE4 = np.array([  # MIMO RBF-ARX
    [0.12069, 0.14334, 0.07597], [0.12040, 0.15015, 0.06463], [0.10845, 0.14612, 0.07327],
    [0.11264, 0.16021, 0.07580], [0.11078, 0.16360, 0.06646], [0.09537, 0.14166, 0.06749],
    [0.09811, 0.13789, 0.06082], [0.09006, 0.15414, 0.06874], [0.12415, 0.14965, 0.06072],
    [0.09894, 0.13478, 0.07016], [0.08680, 0.14197, 0.06472], [0.09036, 0.16699, 0.06667],
    [0.10610, 0.15922, 0.07072], [0.09913, 0.16542, 0.07845], [0.09094, 0.16232, 0.07627],
    [0.08848, 0.17551, 0.06616]])

#: Source folders whose code defines the identification results (part of the cache key).
_CODE_FILES = ("sysid/arx.py", "sysid/rbfarx.py", "sysid/_regress.py", "sysid/data.py", "sysid/regions.py",
               "sysid/experiments.py", "plant_model/params.py", "plant_model/testbed.py",
               "controller_fmu/physical_lqr.py", "controller_fmu/physical_model.py",
               "signals/schedule.py", "experiments/inprocess.py")


# ---------------------------------------------------------------------- experiment definitions
@dataclass(frozen=True)
class LocalExperiment:
    """Hold one region's centre with the physical LQR and excite with white input noise.

    Attributes
    ----------
    region : int
        1..16 (eq. 15); the setpoint is the region's centre, yaw 0.
    n_samples : int
        Samples recorded after ``settle`` seconds.
    n_identify : int
        The first ``n_identify`` recorded samples identify the region's ARX
        model; the rest is the local test data of Tables 2-4.
    noise_std : float
        Std [V] of the white noise on each motor input, held for Ts.
    noise_seed, plant_seed : int
        Seeds of the input noise and of the plant (sensor noise, turbulence).
    settle : float
        Seconds run before recording starts (the start transient).
    """

    region: int
    n_samples: int = 1000
    n_identify: int = 600
    noise_std: float = 1.0
    noise_seed: int = 0
    plant_seed: int = 0
    settle: float = 5.0

    @property
    def setpoint(self) -> tuple[float, float, float]:
        p, r = region_center(self.region)
        return (p, r, 0.0)

    @property
    def name(self) -> str:
        return f"region_{self.region:02d}"


@dataclass(frozen=True)
class GlobalExperiment:
    """Sine setpoints over the whole envelope plus white input noise (paper Fig. 14).

    ``ref(t) = offset + amplitude * sin(2 pi t / period + phase)`` per axis
    (pitch, roll, yaw). The default periods are incommensurate so that
    (pitch, roll) covers the envelope in a Lissajous pattern in 140 s.
    """

    n_samples: int = 1400
    n_identify: int = 800
    offset: tuple[float, float, float] = (22.0, 20.0, 0.0)
    amplitude: tuple[float, float, float] = (16.0, 11.0, 10.0)
    period: tuple[float, float, float] = (41.0, 27.0, 33.0)
    phase: tuple[float, float, float] = (0.0, 0.0, 0.0)
    noise_std: float = 1.0
    noise_seed: int = 100
    plant_seed: int = 100
    settle: float = 5.0

    @property
    def name(self) -> str:
        return "global"


@dataclass(frozen=True)
class IdentificationConfig:
    """Everything that determines the identified models (and the cache key)."""

    params: Any = None  # plant_model.params.TestbedParams; None = defaults
    local: tuple[LocalExperiment, ...] = ()
    global_: GlobalExperiment = field(default_factory=GlobalExperiment)
    arx_grid: tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]] = ((1, 2, 3, 4), (1, 2, 3), (1, 2, 3))
    #: RBF-ARX candidate orders (ny, nu, nk, h) scored by the AIC of eq. (28)
    rbf_grid: tuple[tuple[int, int, int, int], ...] = ((2, 1, 2, 1), (3, 1, 2, 1), (3, 1, 2, 2), (3, 1, 1, 1),
                                                      (3, 2, 1, 1), (3, 2, 1, 2), (4, 3, 1, 1))
    rbf_starts: int = 3
    rbf_grid_starts: int = 1
    rbf_seed: int = 0
    physical_lqr: dict = field(default_factory=dict)  # overrides of design_physical_lqr()

    def plant_params(self):
        from plant_model.params import TestbedParams

        return self.params if self.params is not None else TestbedParams()

    def to_jsonable(self) -> dict[str, Any]:
        return {"params": self.plant_params().to_dict(),
                "local": [asdict(e) for e in self.local], "global": asdict(self.global_),
                "arx_grid": [list(g) for g in self.arx_grid], "rbf_grid": [list(g) for g in self.rbf_grid],
                "rbf_starts": self.rbf_starts, "rbf_grid_starts": self.rbf_grid_starts,
                "rbf_seed": self.rbf_seed, "physical_lqr": dict(self.physical_lqr)}


def default_config(**changes: Any) -> IdentificationConfig:
    """16 local experiments (seeds 1..16) and the global one, with the defaults above."""
    local = tuple(LocalExperiment(region=i, noise_seed=i, plant_seed=i) for i in range(1, 17))
    return replace(IdentificationConfig(local=local), **changes)


# ---------------------------------------------------------------------- running
def _physical_design(config: IdentificationConfig):
    from controller_fmu.physical_lqr import design_physical_lqr

    return design_physical_lqr(**config.physical_lqr)


def _signals(exp: LocalExperiment | GlobalExperiment):
    from signals.schedule import SetpointSchedule, SineWave, SumSignal, WhiteNoise

    noise = WhiteNoise((exp.noise_std,) * 4, exp.noise_seed, TS)
    if isinstance(exp, LocalExperiment):
        return SetpointSchedule.from_rows([(0.0, *exp.setpoint)]), noise, exp.setpoint
    sched = SetpointSchedule.from_rows([(0.0, *exp.offset)])
    sine = SineWave(exp.amplitude, exp.period, exp.phase)
    start = tuple(o + v for o, v in zip(exp.offset, sine.value(0.0)))
    return SumSignal((sched, sine)), noise, start


def _start_voltages(params, pitch: float, roll: float) -> list[float]:
    from plant_model.testbed import trim

    V, _ = trim(params, pitch, roll)
    return [float(v) for v in V]


def run_experiment(exp: LocalExperiment | GlobalExperiment, config: IdentificationConfig | None = None,
                   runner: str = "inprocess", fmu_dir: Path | str | None = None) -> IdData:
    """Run one experiment and return its recorded data (after ``settle``).

    The plant starts at the first setpoint; the controller's integrators start
    at the plant's trim voltages there (bumpless start: the FMU's
    ``u_start_*`` parameters).

    Parameters
    ----------
    runner : {"inprocess", "cosim"}
        ``"cosim"`` runs :func:`experiment_system` with :func:`cosim.simulate`
        (needs Setpoints, Disturbance, QuadrotorTestbed and PhysicalLQR FMUs
        in ``fmu_dir``, default ``fmus/``); both give the same numbers.
    """
    config = config or default_config()
    params = config.plant_params()
    sched, noise, start = _signals(exp)
    u0 = _start_voltages(params, start[0], start[1])
    n_settle = int(round(exp.settle / TS))
    stop = (n_settle + exp.n_samples) * TS
    if runner == "inprocess":
        from controller_fmu.physical_lqr import PhysicalLQRController
        from experiments.inprocess import run_loop
        from plant_model.testbed import TestbedPlant

        plant = TestbedPlant(params, seed=exp.plant_seed, initial_deg=start)
        ctrl = PhysicalLQRController(_physical_design(config), u_start=u0)
        d = run_loop(plant, ctrl, sched, noise, stop, TS)
        get = d.__getitem__
    elif runner == "cosim":
        import cosim

        if config.physical_lqr:
            raise ValueError("runner='cosim' uses the PhysicalLQR.fmu design as built; "
                             f"config.physical_lqr overrides {sorted(config.physical_lqr)} need runner='inprocess'")
        res = cosim.simulate(experiment_system(exp, config, fmu_dir), stop_time=stop, step=TS)
        get = res.__getitem__
    else:
        raise ValueError(f"runner must be 'inprocess' or 'cosim', got {runner!r}")
    # u(t) is what the plant holds from sample t to t+1: the controller output
    # recorded at t plus the disturbance of the step (t, t+Ts], recorded at t+1
    # (Gauss-Seidel: the disturbance FMU steps first and gives its value at t+Ts).
    k0, k1 = n_settle, n_settle + exp.n_samples
    u = np.column_stack([get("controller." + n)[k0:k1] + get("disturbance.d" + n)[k0 + 1:k1 + 1]
                         for n in ("Vf", "Vr", "Vl", "Vb")])
    y = np.column_stack([get("plant." + n)[k0:k1] for n in ("pitch", "roll", "yaw")])
    meta = {"experiment": exp.name, "definition": asdict(exp), "kind": type(exp).__name__,
            "runner": runner, "plant_params": params.to_dict(), "u_start": u0,
            "Ts": TS, "t_first_sample": n_settle * TS,
            "u_definition": "controller output at t plus the disturbance held on (t, t+Ts]",
            "y_definition": "measured plant angles at t (encoder degrees)"}
    if isinstance(exp, LocalExperiment):
        inside = np.array([region_of(p, r) == exp.region for p, r in y[:, :2]])
        meta["fraction_in_region"] = float(inside.mean())
    return IdData(u, y, TS, meta)


def experiment_system(exp: LocalExperiment | GlobalExperiment, config: IdentificationConfig | None = None,
                      fmu_dir: Path | str | None = None):
    """The experiment as a :class:`cosim.System` of FMUs (setpoints, disturbance, plant, controller).

    The plant's truth parameters travel in its ``params_json`` parameter.
    """
    import cosim

    config = config or default_config()
    params = config.plant_params()
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else ROOT / "fmus"
    sched, noise, start = _signals(exp)
    u0 = _start_voltages(params, start[0], start[1])
    if isinstance(exp, LocalExperiment):
        sp = {"schedule": f"0 {exp.setpoint[0]!r} {exp.setpoint[1]!r} {exp.setpoint[2]!r}"}
    else:
        sp = {"schedule": "0 " + " ".join(repr(float(v)) for v in exp.offset)}
        for i, axis in enumerate(("pitch", "roll", "yaw")):
            sp[axis + "_amplitude"] = float(exp.amplitude[i])
            sp[axis + "_period"] = float(exp.period[i])
            sp[axis + "_phase"] = float(exp.phase[i])
    comps = [
        cosim.Component("setpoints", fmu_dir / "Setpoints.fmu", sp),
        cosim.Component("disturbance", fmu_dir / "Disturbance.fmu",
                        {"noise_std": float(exp.noise_std), "noise_seed": int(exp.noise_seed),
                         "noise_period": TS}),
        cosim.Component("plant", fmu_dir / "QuadrotorTestbed.fmu",
                        {"seed": int(exp.plant_seed), "pitch0": float(start[0]), "roll0": float(start[1]),
                         "yaw0": float(start[2]), "params_json": json.dumps(params.to_dict())}),
        cosim.Component("controller", fmu_dir / "PhysicalLQR.fmu",
                        {f"u_start_{n}": float(v) for n, v in zip(("Vf", "Vr", "Vl", "Vb"), u0)}),
    ]
    system = cosim.System(f"identification_{exp.name}", comps, step_size=TS)
    return system.with_connections_by_name()


# ---------------------------------------------------------------------- physical model predictor
def physical_model_predict(data: IdData, nominal=None) -> np.ndarray:
    """One-step-ahead prediction of the physical model, eq. (5), ZOH-discretised at Ts.

    Per axis eq. (5) is a double integrator ``y'' = b . U``; its exact
    zero-order-hold discretisation is
    ``y(t) = 2 y(t-1) - y(t-2) + Ts^2/2 b . (U(t-1) + U(t-2))``, with the
    paper's ``Us = 0`` (it knows no trim or gravity). First two rows NaN.
    """
    from controller_fmu.physical_model import physical_model

    _, B, _ = physical_model(nominal)
    b = np.rad2deg(B[[1, 4, 7], :])  # deg/s^2 per V
    y, u = data.y, data.u
    out = np.full(y.shape, np.nan)
    out[2:] = 2.0 * y[1:-1] - y[:-2] + 0.5 * data.Ts ** 2 * (u[1:-1] + u[:-2]) @ b.T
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
    paper = {"arx": PAPER_TABLE2, "physical": PAPER_TABLE3, "rbfarx": PAPER_TABLE4}
    titles = {"arx": "Table 2: ARX model-set", "physical": "Table 3: physical model",
              "rbfarx": "Table 4: MIMO RBF-ARX"}
    lines = []
    for key in ("arx", "physical", "rbfarx"):
        std = np.asarray(tables[key]["std"])
        rms = np.asarray(tables[key]["rms"])
        lines.append(f"### {titles[key]}: one-step-ahead residual [deg], local test data")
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


# ---------------------------------------------------------------------- identification + cache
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


def _select_arx_orders(searches: list[OrderSearchResult]) -> dict[str, Any]:
    total = sum(s.table["aic"] for s in searches)
    t0 = searches[0].table
    k = int(np.argmin(total))
    rows = [{"ny": int(t0["ny"][i]), "nu": int(t0["nu"][i]), "nk": int(t0["nk"][i]),
             "n_params": int(t0["n_params"][i]), "aic_sum": float(total[i])} for i in range(len(t0))]
    per_region = []
    for s in searches:
        j = int(np.argmin(s.table["aic"]))
        per_region.append([int(s.table["ny"][j]), int(s.table["nu"][j]), int(s.table["nk"][j])])
    return {"ny": rows[k]["ny"], "nu": rows[k]["nu"], "nk": rows[k]["nk"], "index": k,
            "per_region": per_region, "table": rows}


def format_arx_order_table(orders: dict[str, Any], top: int | None = None) -> str:
    """The summed-AIC table of the ARX order search (sorted, best first)."""
    rows = sorted(orders["table"], key=lambda r: r["aic_sum"])
    if top:
        rows = rows[:top]
    lines = [f"{'ny':>3} {'nu':>3} {'nk':>3} {'params':>6} {'sum AIC (16 regions)':>22}", "-" * 41]
    for r in rows:
        lines.append(f"{r['ny']:>3} {r['nu']:>3} {r['nk']:>3} {r['n_params']:>6} {r['aic_sum']:>22.1f}")
    return "\n".join(lines)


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
    g_ident, g_test = glob.split(config.global_.n_identify)
    cands = []
    for ny, nu, nk, h in config.rbf_grid:
        fit = fit_rbfarx(g_ident, ny, nu, nk, h, n_starts=config.rbf_grid_starts, seed=config.rbf_seed)
        cands.append({"orders": [ny, nu, nk, h], "aic_paper": fit.model.aic("paper"),
                      "aic_count": fit.model.aic("count"), "elapsed": fit.elapsed,
                      "cost": [s.cost for s in fit.starts]})
        log(f"RBF-ARX {(ny, nu, nk, h)}: AIC {cands[-1]['aic_paper']:.1f} ({fit.elapsed:.1f} s)")
    best = min(range(len(cands)), key=lambda i: cands[i]["aic_paper"])
    ny, nu, nk, h = cands[best]["orders"]
    t = time.perf_counter()
    fit = fit_rbfarx(g_ident, ny, nu, nk, h, n_starts=config.rbf_starts, seed=config.rbf_seed)
    timings["snpom_final_s"] = time.perf_counter() - t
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


# ---------------------------------------------------------------------- validation: region steps
HOME = (22.0, 20.0, 0.0)  # horizontal posture (a corner of regions 6, 7, 10, 11)


def region_step_schedule(hold: float = 12.0, regions: Sequence[int] = range(1, 17)):
    """Setpoints stepping from the horizontal posture into each region's centre and back.

    Rows: ``HOME`` for ``hold`` s, then region i's centre for ``hold`` s, for
    each region in turn, ending at ``HOME``. Returns ``(SetpointSchedule,
    stop_time, steps)`` with ``steps`` a list of ``(region, t_switch, t_end,
    ref_before, ref_after)`` for every step in and out.
    """
    from signals.schedule import SetpointSchedule

    rows, steps, t = [], [], 0.0
    for i in regions:
        c = (*region_center(i), 0.0)
        rows.append((t, *HOME))
        rows.append((t + hold, *c))
        steps.append((i, t + hold, t + 2 * hold, HOME, c))
        steps.append((i, t + 2 * hold, t + 3 * hold, c, HOME))
        t += 2 * hold
    rows.append((t, *HOME))
    return SetpointSchedule.from_rows(rows), t + hold, steps


@dataclass(frozen=True)
class StepResult:
    """Settling of one region step (pitch and roll stepped; yaw held at 0)."""

    region: int
    direction: str  # "in" or "out"
    transient_time: tuple[float, float, float]  # [s] per axis (metrics.step_response rule)
    overshoot: tuple[float, float, float]  # [deg]
    final_error: tuple[float, float, float]  # mean error over the last 3 s of the hold [deg]
    ss_std: tuple[float, float, float]

    @property
    def settled(self) -> bool:
        """Pitch and roll settle inside the band before the hold ends, and every axis
        ends within 1 deg of its setpoint on average (turbulence: 0.2-0.7 deg std)."""
        return all(math.isfinite(t) for t in self.transient_time[:2]) and \
            all(abs(e) <= 1.0 for e in self.final_error)


def run_region_steps(controller, params=None, seed: int = 7, hold: float = 12.0,
                     regions: Sequence[int] = range(1, 17)) -> tuple[list[StepResult], np.ndarray]:
    """Run :func:`region_step_schedule` in closed loop with the truth plant (in process).

    ``controller`` must have been built with ``u_start`` = the trim at
    ``HOME``. Returns the per-step results and the recorded run.
    """
    from experiments.inprocess import run_loop
    from metrics.step_response import transition_metrics
    from plant_model.params import TestbedParams
    from plant_model.testbed import TestbedPlant
    from signals.schedule import PulseSchedule

    params = params or TestbedParams()
    sched, stop, steps = region_step_schedule(hold, regions)
    plant = TestbedPlant(params, seed=seed, initial_deg=HOME)
    d = run_loop(plant, controller, sched, PulseSchedule(), stop, TS)
    t = d["time"]
    out = []
    for k, (i, t0, t1, a, b) in enumerate(steps):
        tt, ov, fe, sd = [], [], [], []
        for ax, name in enumerate(("pitch", "roll", "yaw")):
            y = d["plant." + name]
            m = transition_metrics(t, y, t0, t1 - TS, a[ax], b[ax], axis=name)
            tt.append(m.transient_time)
            ov.append(m.overshoot)
            sd.append(m.ss_std)
            late = (t >= t1 - 3.0) & (t < t1 - 1e-9)
            fe.append(float(np.mean(y[late]) - b[ax]))
        out.append(StepResult(i, "in" if k % 2 == 0 else "out", tuple(tt), tuple(ov), tuple(fe), tuple(sd)))
    return out, d


def format_region_steps(results: Sequence[StepResult]) -> str:
    lines = ["| region | step | transient time p/r/y [s] | overshoot p/r/y [deg] | final error p/r/y [deg] "
             "| ss std p/r/y [deg] | settled |", "|---:|---|---|---|---|---|---|"]
    for r in results:
        f = lambda v, d: "/".join(f"{x:.{d}f}" for x in v)  # noqa: E731
        lines.append(f"| {r.region} | {r.direction} | {f(r.transient_time, 1)} | {f(r.overshoot, 2)} | "
                     f"{f(r.final_error, 2)} | {f(r.ss_std, 2)} | {'yes' if r.settled else 'NO'} |")
    return "\n".join(lines)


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
    fig.savefig(paths[-1], dpi=110)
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
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="Identification experiments, models and Tables 2-4")
    ap.add_argument("--force", action="store_true", help="recompute even if cached")
    ap.add_argument("--runner", default="inprocess", choices=("inprocess", "cosim"))
    ap.add_argument("--plots", type=Path, default=None, help="write the global-test PNG plots here")
    args = ap.parse_args(argv)
    ident = identify(force=args.force, runner=args.runner, verbose=True)
    print(ident.summary())
    print(format_arx_order_table(ident.arx_orders, top=10))
    print(format_tables(ident.tables))
    if args.plots:
        for p in plot_global(ident, args.plots):
            print("wrote", p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
