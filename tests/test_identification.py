"""Identification experiments, models and the paper's Tables 2-4 (experiments.identification).

The identification itself (16 + 1 experiments, 16 x 36 ARX fits, SNPOM) runs
once and is cached under build/identification/<key>; these tests use the
cache (about 15 s the first time).
"""
from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from signals.schedule import ScheduleError, SineWave, SumSignal, WhiteNoise
from experiments.identification import (LocalExperiment, cache_key, default_config, identify,
                                        physical_model_predict, region_bounds, region_center, region_of,
                                        run_experiment)
from experiments.paper import PAPER_TABLE2
from sysid.arx import fit_arx, order_search
from sysid.data import IdData, IdDataError
from sysid.rbfarx import fit_rbfarx


@pytest.fixture(scope="module")
def ident():
    return identify()


# ---------------------------------------------------------------------- regions and signals
def test_region_of_is_eq15():
    assert region_of(3.0, 6.0) == 1 and region_of(41.0, 34.0) == 16
    assert region_of(12.0, 5.0) == 5  # the lower border belongs to the region above it (fix())
    assert region_of(22.0 - 1e-9, 20.0 - 1e-9) == 6 and region_of(22.0, 20.0) == 11
    assert region_of(-10.0, 100.0) == 4  # outside the envelope: nearest region
    for i in range(1, 17):
        assert region_of(*region_center(i)) == i
        (p0, p1), (r0, r1) = region_bounds(i)
        assert p1 - p0 == 10.0 and r1 - r0 == 7.5
    with pytest.raises(ValueError, match="region must be 1..16"):
        region_bounds(17)


def test_white_noise_is_a_seeded_pure_function_of_the_sample():
    n = WhiteNoise((1.0, 2.0, 0.0, 0.5), seed=3)
    a = [n.value(0.1 * k) for k in range(2000)]
    assert [n.value(0.1 * k) for k in range(5)] == a[:5]  # no hidden state
    assert n.value(0.1 * 7 + 0.05) == a[7]  # held over the sample
    arr = np.array(a)
    assert np.allclose(arr.std(axis=0), [1.0, 2.0, 0.0, 0.5], rtol=0.06)
    assert abs(np.corrcoef(arr[:-1, 0], arr[1:, 0])[0, 1]) < 0.06  # white
    assert WhiteNoise((1.0,) * 4, seed=4).value(0.3) != n.value(0.3)
    with pytest.raises(ScheduleError, match="noise std"):
        WhiteNoise((-1.0, 0.0, 0.0, 0.0))


def test_sine_and_sum_signals():
    s = SineWave((2.0, 0.0, 1.0), (10.0, 5.0, 0.0), (0.0, 0.0, 0.0))
    assert s.value(2.5) == pytest.approx((2.0, 0.0, 0.0))
    tot = SumSignal((s, s))
    assert tot.value(2.5) == pytest.approx((4.0, 0.0, 0.0))
    with pytest.raises(ScheduleError, match="periods"):
        SineWave((1.0, 1.0, 1.0), (-1.0, 1.0, 1.0))


# ---------------------------------------------------------------------- experiments
def test_local_data_stays_in_its_region_and_carries_metadata(ident):
    assert len(ident.local_data) == 16
    for i, d in enumerate(ident.local_data, start=1):
        assert d.metadata["definition"]["region"] == i
        assert d.metadata["fraction_in_region"] >= 0.99, f"region {i} left its region"
        assert d.metadata["definition"]["noise_seed"] == i and "Jp" in d.metadata["plant_params"]
        assert d.N == 1000 and d.problems(4, 3, 1) == []
    g = ident.global_data
    assert g.N == 1400
    # the sine setpoints swing the whole envelope
    assert g.y[:, 0].min() < 8 and g.y[:, 0].max() > 36 and g.y[:, 1].min() < 10 and g.y[:, 1].max() > 30
    regions = {region_of(p, r) for p, r in g.y[:800, :2]}
    assert len(regions) == 16
    assert (ident.path / "data" / "global.npz").is_file()
    assert (ident.path / "data" / "region_07.npz").is_file()


def test_experiments_are_reproducible():
    exp = LocalExperiment(region=6, n_samples=60, noise_seed=5, plant_seed=5, settle=1.0)
    a, b = run_experiment(exp), run_experiment(exp)
    assert np.array_equal(a.u, b.u) and np.array_equal(a.y, b.y)
    c = run_experiment(replace(exp, noise_seed=6))
    assert not np.array_equal(a.u, c.u)


def test_experiment_as_cosimulation_matches_in_process(fmu_dir):
    exp = LocalExperiment(region=3, n_samples=40, noise_seed=2, plant_seed=2, settle=0.5)
    a = run_experiment(exp)
    b = run_experiment(exp, runner="cosim", fmu_dir=fmu_dir)
    assert np.max(np.abs(a.y - b.y)) <= 1e-9 and np.max(np.abs(a.u - b.u)) <= 1e-9


# ---------------------------------------------------------------------- models and tables
def test_arx_orders_by_aic_and_table(ident):
    o = ident.arx_orders
    assert len(o["table"]) == 4 * 3 * 3  # ny 1-4, nu 1-3, nk 1-3
    best = min(o["table"], key=lambda r: r["aic_sum"])
    assert (o["ny"], o["nu"], o["nk"]) == (best["ny"], best["nu"], best["nk"])
    assert all(m.ny == o["ny"] and m.nu == o["nu"] and m.nk == o["nk"] for m in ident.arx)
    assert (ident.path / "arx_aic_table.txt").read_text().count("\n") >= 36


def test_rbfarx_orders_by_aic(ident):
    cands = ident.rbf_orders
    best = min(cands, key=lambda c: c["aic_paper"])
    m = ident.rbfarx
    assert [m.ny, m.nu, m.nk, m.h] == best["orders"]
    assert m.metadata["n_starts"] == 3 and len(m.metadata["start_costs"]) == 3


def test_identified_models_beat_the_physical_model_in_every_region_and_axis(ident):
    t = ident.tables
    phys_std, phys_rms = np.array(t["physical"]["std"]), np.array(t["physical"]["rms"])
    for key in ("arx", "rbfarx"):
        std, rms = np.array(t[key]["std"]), np.array(t[key]["rms"])
        assert std.shape == (16, 3)
        worse = np.argwhere(std >= phys_std)
        assert worse.size == 0, f"{key} not better than the physical model at (region-1, axis) {worse.tolist()}"
        assert np.all(rms < phys_rms)
    # magnitudes of the paper's Tables 2-4 (0.05-0.2 deg); the physical model is biased
    arx = np.array(t["arx"]["std"])
    assert 0.04 < arx.min() and arx.max() < 0.2
    assert 0.5 * PAPER_TABLE2.mean() < arx.mean() < 2.0 * PAPER_TABLE2.mean()
    assert np.all(phys_rms > 1.2 * phys_std)


def test_tables_recomputed_from_saved_data_and_models(ident):
    i = 9
    _, test = ident.local_split(i)
    res = ident.arx[i - 1].residuals(test)
    assert np.nanstd(res, axis=0) == pytest.approx(ident.tables["arx"]["std"][i - 1], rel=1e-12)
    phys = test.y - physical_model_predict(test)
    assert np.nanstd(phys, axis=0) == pytest.approx(ident.tables["physical"]["std"][i - 1], rel=1e-12)
    assert "| 16 |" in (ident.path / "tables.md").read_text()


def test_global_plots(ident, tmp_path):
    from experiments.identification import plot_global

    paths = plot_global(ident, tmp_path)
    assert [p.name for p in paths] == ["global_prediction.png", "global_residual_histograms.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)


# ---------------------------------------------------------------------- cache
def test_cache_is_reused_and_keyed_by_the_inputs(ident, monkeypatch):
    import experiments.identification.cache as cache

    def refit(*_a, **_k):  # a cache hit never re-runs an experiment or SNPOM
        raise AssertionError("the cached identification was recomputed")

    monkeypatch.setattr(cache, "run_experiment", refit)
    monkeypatch.setattr(cache, "fit_rbfarx", refit)
    again = identify()
    assert again.path == ident.path
    cfg = default_config()
    assert cache_key(cfg) == ident.path.name
    assert cache_key(replace(cfg, rbf_seed=1)) != cache_key(cfg)
    changed = replace(cfg, local=(replace(cfg.local[0], noise_seed=99),) + cfg.local[1:])
    assert cache_key(changed) != cache_key(cfg)
    assert cache_key(replace(cfg, params=cfg.plant_params().with_(tau_motor=0.05))) != cache_key(cfg)
    manifest = json.loads((ident.path / "manifest.json").read_text())
    assert manifest["key"] == ident.path.name


# ---------------------------------------------------------------------- bad input
def _bad(kind):
    rng = np.random.default_rng(0)
    u, y = rng.standard_normal((300, 4)), rng.standard_normal((300, 3))
    if kind == "short":
        u, y = u[:12], y[:12]
    elif kind == "constant":
        u[:, 2] = 1.5
    else:
        y[100, 0] = math.nan
    return IdData(u, y)


@pytest.mark.parametrize("kind, match", [("short", "too short"), ("constant", r"\(Vl\) is constant"),
                                         ("nonfinite", r"\(pitch\) has non-finite values at sample 100")])
def test_identification_refuses_bad_data(kind, match):
    d = _bad(kind)
    with pytest.raises(IdDataError, match=match):
        fit_arx(d, 3, 1, 2)
    with pytest.raises(IdDataError, match=match):
        order_search(d, (1, 2), (1,), (1, 2))
    with pytest.raises(IdDataError, match=match):
        fit_rbfarx(d, 2, 1, 1, 1, n_starts=1)


def test_vectorised_regions_equal_region_of():
    from sysid.regions import regions

    rng = np.random.default_rng(0)
    p, r = rng.uniform(-10, 50, 500), rng.uniform(0, 40, 500)
    assert list(regions(p, r)) == [region_of(a, b) for a, b in zip(p, r)]
