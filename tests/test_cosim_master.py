"""The co-simulation master against analytic solutions (fixture FMUs from
tests/fmu_fixtures/cosim)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cosim import (
    Component,
    Connection,
    FmuCallError,
    Simulation,
    System,
    SystemValidationError,
    connect_by_name,
    simulate,
)
from cosim.fmuinfo import extracted_dir

H = 0.1


@pytest.fixture(scope="module")
def fmus(cosim_fixture_fmus) -> Path:
    """The master's test FMUs (tests/conftest.py)."""
    return cosim_fixture_fmus


def step_source(t, v0, v1, t_step):
    return np.where(t >= t_step - 1e-12, v1, v0)


def zoh_lag(u, y0, T, h):
    """Exact response of T y' = u - y to u[k] held on [t_k, t_k+1)."""
    a = math.exp(-h / T)
    y = np.empty(len(u) + 1)
    y[0] = y0
    for k, uk in enumerate(u):
        y[k + 1] = uk + (y[k] - uk) * a  # y(t+h) = u + (y - u) e^{-h/T}
    return y


def chain(fmus, **lag):
    comps = [
        Component("lag", fmus / "CosimFxLag.fmu", {"T": 0.5, "y0": 0.25, **lag}),
        Component("src", fmus / "CosimFxSource.fmu", {"v0": 1.0, "v1": 3.0, "t_step": 0.3}),
    ]
    return System("chain", comps, [Connection("src", "y", "lag", "u")], stop_time=2.0, step_size=H)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_source_lag_equals_exact_zoh_response(fmus, algorithm):
    r = simulate(chain(fmus), algorithm=algorithm)
    t = r.time
    assert len(t) == 21
    np.testing.assert_array_equal(t, 0.0 + np.arange(21) * H)  # grid t0 + k h, not accumulated
    s = step_source(t, 1.0, 3.0, 0.3)
    np.testing.assert_allclose(r["src.y"], s, atol=0, rtol=0)
    # Gauss-Seidel: the source is stepped first, so the lag holds s(t+h) over
    # [t, t+h]; Jacobi: the lag holds s(t).
    u = s[1:] if algorithm == "gauss-seidel" else s[:-1]
    np.testing.assert_allclose(r["lag.y"], zoh_lag(u, 0.25, 0.5, H), atol=1e-9, rtol=0)
    assert r.order == (["src", "lag"] if algorithm == "gauss-seidel" else ["lag", "src"])
    assert r.algorithm == algorithm and r.step == H and r.wall_time > 0


def test_jacobi_is_gauss_seidel_delayed_one_step_on_a_chain(fmus):
    gs = simulate(chain(fmus, y0=1.0), algorithm="gauss-seidel")["lag.y"]
    ja = simulate(chain(fmus, y0=1.0), algorithm="jacobi")["lag.y"]
    # source starts at v0 = 1 = y0, so the lag is at rest until the step: the
    # Jacobi response is the Gauss-Seidel one shifted by exactly one step.
    np.testing.assert_allclose(ja[1:], gs[:-1], atol=1e-12, rtol=0)


def loop(fmus, ctl_first=False):
    lag = Component("plant", fmus / "CosimFxLag.fmu", {"T": 0.5, "y0": 1.0})
    ctl = Component("ctl", fmus / "CosimFxSampledGain.fmu", {"k": 0.8, "r": 2.0, "u0": 0.5})
    comps = [ctl, lag] if ctl_first else [lag, ctl]
    return System("loop", comps, connect_by_name(comps), stop_time=3.0, step_size=H)


def test_sampled_loop_gauss_seidel_is_delay_free_jacobi_adds_one_step(fmus):
    a = math.exp(-H / 0.5)
    n = 30
    # plant: y+ = a y + (1-a) u ; controller: u+ = k (r - y_sampled)
    y_gs, u_gs = [1.0], [0.5]
    y_ja, u_ja = [1.0], [0.5]
    for _ in range(n):
        y_gs.append(a * y_gs[-1] + (1 - a) * u_gs[-1])
        u_gs.append(0.8 * (2.0 - y_gs[-1]))  # samples y(t+h): no delay
        y_ja.append(a * y_ja[-1] + (1 - a) * u_ja[-1])
        u_ja.append(0.8 * (2.0 - y_ja[-2]))  # samples y(t): one step delay
    gs = simulate(loop(fmus), algorithm="gauss-seidel")
    ja = simulate(loop(fmus), algorithm="jacobi")
    assert gs.order == ["plant", "ctl"]  # cycle broken at the first listed
    np.testing.assert_allclose(gs["plant.y"], y_gs, atol=1e-9, rtol=0)
    np.testing.assert_allclose(gs["ctl.u"], u_gs, atol=1e-9, rtol=0)
    np.testing.assert_allclose(ja["plant.y"], y_ja, atol=1e-9, rtol=0)
    np.testing.assert_allclose(ja["ctl.u"], u_ja, atol=1e-9, rtol=0)
    assert np.max(np.abs(gs["plant.y"] - ja["plant.y"])) > 1e-3


def test_loop_order_follows_file_order_when_breaking_the_cycle(fmus):
    r = simulate(loop(fmus, ctl_first=True))
    assert r.order == ["ctl", "plant"]


def feedthrough_chain(fmus):
    comps = [
        Component("lag", fmus / "CosimFxLag.fmu", {"T": 0.5}),
        Component("gain", fmus / "CosimFxGain.fmu", {"k": -2.0}),
        Component("src", fmus / "CosimFxSource.fmu", {"v0": 1.0, "v1": 3.0, "t_step": 0.5}),
    ]
    conns = [Connection("src", "y", "gain", "u"), Connection("gain", "y", "lag", "u")]
    return System("ft", comps, conns, stop_time=1.0, step_size=H)


def test_feedthrough_component_steps_after_its_source_and_initial_values_propagate(fmus):
    r = simulate(feedthrough_chain(fmus))
    assert r.order == ["src", "gain", "lag"]
    s = step_source(r.time, 1.0, 3.0, 0.5)
    # row 0: the source's initial output reached the gain through propagation
    assert r["gain.y"][0] == -2.0
    np.testing.assert_allclose(r["gain.y"], -2.0 * s, atol=1e-12, rtol=0)
    np.testing.assert_allclose(r["lag.y"], zoh_lag(-2.0 * s[1:], 0.0, 0.5, H), atol=1e-9, rtol=0)


def test_algebraic_loop_is_refused_with_its_name(fmus):
    comps = [Component("g1", fmus / "CosimFxGain.fmu"), Component("g2", fmus / "CosimFxGain.fmu")]
    conns = [Connection("g1", "y", "g2", "u"), Connection("g2", "y", "g1", "u")]
    system = System("alg", comps, conns, stop_time=1.0, step_size=H)
    with pytest.raises(SystemValidationError, match=r"algebraic loop .*g1 -> g2 -> g1.*g1\.y -> g2\.u"):
        Simulation(system)
    # Jacobi breaks every connection by a step: allowed
    r = simulate(system, algorithm="jacobi")
    assert len(r) == 11


def test_manual_stepping_matches_run(fmus):
    full = simulate(loop(fmus))
    with Simulation(loop(fmus)) as sim:
        sim.initialize()
        assert sim.time == 0.0 and len(sim.result) == 1
        sim.step()
        sim.step(9)
        assert sim.steps_taken == 10 and sim.time == pytest.approx(1.0)
        part = sim.result
        assert sim.get("plant.y") == part["plant.y"][-1]
    assert len(part) == 11 and not part.complete
    np.testing.assert_array_equal(part.data, full.data[:11])


def test_two_instances_of_one_fmu_share_one_extraction(fmus):
    comps = [
        Component("src", fmus / "CosimFxSource.fmu", {"v0": 1.0, "v1": 1.0}),
        Component("lag1", fmus / "CosimFxLag.fmu", {"T": 0.5}),
        Component("lag2", fmus / "CosimFxLag.fmu", {"T": 0.25}),
    ]
    conns = [Connection("src", "y", "lag1", "u"), Connection("lag1", "y", "lag2", "u")]
    with Simulation(System("two", comps, conns, stop_time=1.0, step_size=H)) as sim:
        sim.initialize()
        dirs = {i.name: i.fmu.unzipDirectory for i in sim._instances}
        r = sim.run()
    assert dirs["lag1"] == dirs["lag2"] == str(extracted_dir(fmus / "CosimFxLag.fmu"))
    assert dirs["src"] != dirs["lag1"]
    y1 = zoh_lag(np.ones(10), 0.0, 0.5, H)
    np.testing.assert_allclose(r["lag1.y"], y1, atol=1e-9)
    np.testing.assert_allclose(r["lag2.y"], zoh_lag(y1[1:], 0.0, 0.25, H), atol=1e-9)


def test_stop_time_off_the_grid_is_refused(fmus):
    with pytest.raises(SystemValidationError, match=r"system 'chain': step size 0.1 does not divide the interval \[0, 0.25\]"):
        simulate(chain(fmus), stop_time=0.25)


def failing(fmus, mode, fail_time=0.5):
    comps = [
        Component("src", fmus / "CosimFxSource.fmu"),
        Component("bad", fmus / "CosimFxFail.fmu", {"fail_time": fail_time, "mode": mode}),
    ]
    return System("fail", comps, [Connection("src", "y", "bad", "u")], stop_time=1.0, step_size=H)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize(
    "mode, status, reason",
    [(0, 4, "fmi2Fatal"), (1, 2, "fmi2Discard"), (2, None, "output y NaN at t = 0.6")],
)
def test_fmu_failure_mid_run(fmus, tmp_path, algorithm, mode, status, reason):
    out = tmp_path / "partial.csv"
    with pytest.raises(FmuCallError, match=rf"fmi2DoStep failed for component 'bad' \(FMU .*CosimFxFail\.fmu\) at t = 0\.5: .*{reason}") as info:
        simulate(failing(fmus, mode), algorithm=algorithm, output=out)
    err = info.value
    assert isinstance(err, RuntimeError)
    assert (err.component, err.call, err.status) == ("bad", "fmi2DoStep", status)
    assert err.time == pytest.approx(0.5)
    assert err.fmu.name == "CosimFxFail.fmu"
    # rows t = 0 .. 0.5: everything completed before the failing step
    np.testing.assert_allclose(err.result.time, np.arange(6) * H)
    np.testing.assert_allclose(err.result["bad.y"], np.arange(6) * H)
    assert not err.result.complete
    assert any("planned failure at t=0.5" in line for line in err.log)
    assert "planned failure at t=0.5" in str(err)
    lines = out.read_text().splitlines()
    assert lines[0] == "time,src.y,bad.y" and len(lines) == 7


def test_result_csv_and_plot(fmus, tmp_path):
    r = simulate(loop(fmus), output=tmp_path / "r.csv", plot=tmp_path / "r.png")
    lines = (tmp_path / "r.csv").read_text().splitlines()
    assert lines[0] == "time,plant.y,ctl.u"
    back = np.loadtxt(tmp_path / "r.csv", delimiter=",", skiprows=1)
    for j, name in enumerate(("time", "plant.y", "ctl.u")):
        np.testing.assert_array_equal(back[:, j], r.data[name])  # full precision
    assert (tmp_path / "r.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r.plot(tmp_path / "by_component.png", group_by="component")
    assert (tmp_path / "by_component.png").stat().st_size > 1000
    assert r.data.dtype.names == ("time", "plant.y", "ctl.u")


def test_integer_and_boolean_connections(fmus):
    comps = [Component("c1", fmus / "CosimFxCounter.fmu"), Component("c2", fmus / "CosimFxCounter.fmu")]
    conns = [Connection("c1", "count", "c2", "inc"), Connection("c1", "odd", "c2", "hold")]
    r = simulate(System("ints", comps, conns, stop_time=1.0, step_size=H))
    assert r.data.dtype.names == ("time", "c1.count", "c1.odd", "c2.count", "c2.odd")
    c1 = np.arange(11)
    c2 = [0]
    for k in range(10):  # Gauss-Seidel: c2 sees c1 at t+h
        c2.append(c2[-1] + (0 if c1[k + 1] % 2 else c1[k + 1]))
    np.testing.assert_array_equal(r["c1.count"], c1)
    np.testing.assert_array_equal(r["c1.odd"], c1 % 2)
    np.testing.assert_array_equal(r["c2.count"], c2)


def test_cycle_with_feedthrough_is_broken_at_the_component_without_it(fmus):
    comps = [
        Component("gain2", fmus / "CosimFxGain.fmu", {"k": 0.5}),
        Component("gain1", fmus / "CosimFxGain.fmu", {"k": -1.5}),
        Component("lag", fmus / "CosimFxLag.fmu", {"T": 0.5, "y0": 1.0}),
        Component("src", fmus / "CosimFxSource.fmu", {"v0": 1.0, "v1": 1.0}),
        Component("lag2", fmus / "CosimFxLag.fmu", {"T": 0.5}),
    ]
    conns = [
        Connection("lag", "y", "gain1", "u"),
        Connection("gain1", "y", "gain2", "u"),
        Connection("gain2", "y", "lag", "u"),
        Connection("src", "y", "lag2", "u"),
    ]
    r = simulate(System("mixed", comps, conns, stop_time=1.0, step_size=H))
    assert r.order == ["src", "lag", "gain1", "gain2", "lag2"]
    a, g = math.exp(-H / 0.5), 0.5 * -1.5
    y = [1.0]
    for _ in range(10):
        y.append(a * y[-1] + (1 - a) * g * y[-1])  # lag holds the loop's value at t
    np.testing.assert_allclose(r["lag.y"], y, atol=1e-9, rtol=0)
    np.testing.assert_allclose(r["gain2.y"], g * np.array(y), atol=1e-12, rtol=0)


def test_initial_values_propagate_through_a_feedthrough_chain(fmus):
    comps = [
        Component("g2", fmus / "CosimFxGain.fmu", {"k": 3.0}),
        Component("g1", fmus / "CosimFxGain.fmu", {"k": 2.0}),
        Component("src", fmus / "CosimFxSource.fmu", {"v0": 1.0, "v1": 1.0}),
    ]
    conns = [Connection("src", "y", "g1", "u"), Connection("g1", "y", "g2", "u")]
    for algorithm in ("gauss-seidel", "jacobi"):
        r = simulate(System("prop", comps, conns, stop_time=0.2, step_size=H), algorithm=algorithm)
        # src.y becomes v0 only in exitInitializationMode; two hops to g2
        assert (r["src.y"][0], r["g1.y"][0], r["g2.y"][0]) == (1.0, 2.0, 6.0), algorithm
