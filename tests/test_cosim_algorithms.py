"""Master algorithms against analytic solutions: a linear two-mass oscillator
split across two FMUs (CosimFxMass, exact for a held input), algebraic loops
(CosimFxSum + CosimFxGain), step rejection, multi-rate, error control, call
timeout.  Fixture FMUs: tests/fmu_fixtures/cosim."""
from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from cosim import (
    AlgebraicLoopError,
    Component,
    Connection,
    FmuCallError,
    Simulation,
    StepControl,
    System,
    SystemValidationError,
    read_ssd,
    simulate,
    write_ssd,
)

M1, M2, K1, K2, KC = 1.0, 2.0, 1.0, 2.0, 0.5
X10 = 1.0


@pytest.fixture(scope="module")
def fmus(cosim_fixture_fmus) -> Path:
    """The master's test FMUs (tests/conftest.py)."""
    return cosim_fixture_fmus


def oscillator(fmus, h, stop=4.0, m2_multiple=1, **m2):
    comps = [
        Component("m1", fmus / "CosimFxMass.fmu", {"m": M1, "k": K1, "kc": KC, "x0": X10}),
        Component("m2", fmus / "CosimFxMass.fmu", {"m": M2, "k": K2, "kc": KC, **m2}, step_multiple=m2_multiple),
    ]
    conns = [Connection("m1", "x", "m2", "x_other"), Connection("m2", "x", "m1", "x_other")]
    return System("oscillator", comps, conns, stop_time=stop, step_size=h)


# z = [x1, v1, x2, v2],  z' = A z
A = np.array([
    [0.0, 1.0, 0.0, 0.0],
    [-(K1 + KC) / M1, 0.0, KC / M1, 0.0],
    [0.0, 0.0, 0.0, 1.0],
    [KC / M2, 0.0, -(K2 + KC) / M2, 0.0],
])


def analytic(t):
    return np.array([expm(A * ti) @ np.array([X10, 0.0, 0.0, 0.0]) for ti in t])


def mass_step(x, v, x_other, m, k, kc, h):
    """Exact step of m x'' = -k x - kc (x - x_other), x_other held (as the FMU)."""
    w = math.sqrt((k + kc) / m)
    xe = kc * x_other / (k + kc)
    c, s = math.cos(w * h), math.sin(w * h)
    return xe + (x - xe) * c + v / w * s, -(x - xe) * w * s + v * c


def reference(algorithm, steps, m2_multiple=1):
    """The co-simulation scheme written out: returns x1, x2 after each step of ``steps``."""
    x1, v1, x2, v2 = X10, 0.0, 0.0, 0.0
    x2_seen = x2  # multi-rate: m2's output is visible when its step ends
    held1 = 0.0
    out = [(x1, x2_seen)]
    for k, h in enumerate(steps):
        if m2_multiple == 1:
            if algorithm == "jacobi":
                (x1, v1), (x2, v2) = mass_step(x1, v1, x2, M1, K1, KC, h), mass_step(x2, v2, x1, M2, K2, KC, h)
            else:
                x1, v1 = mass_step(x1, v1, x2, M1, K1, KC, h)
                x2, v2 = mass_step(x2, v2, x1, M2, K2, KC, h)
            x2_seen = x2
        else:
            if k % m2_multiple == 0:
                held1 = x1  # Jacobi: m2's input is m1's output at its step start
            x1, v1 = mass_step(x1, v1, x2_seen, M1, K1, KC, h)
            if k % m2_multiple == 0:
                x2, v2 = mass_step(x2, v2, held1, M2, K2, KC, m2_multiple * h)
            if (k + 1) % m2_multiple == 0:
                x2_seen = x2
        out.append((x1, x2_seen))
    return np.array(out)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_oscillator_converges_at_first_order(fmus, algorithm):
    hs = [0.04, 0.02, 0.01, 0.005]
    errors = []
    for h in hs:
        r = simulate(oscillator(fmus, h), algorithm=algorithm)
        n = len(r) - 1
        np.testing.assert_array_equal(r.time, np.arange(n + 1) * h)  # t0 + k h
        # the FMUs and the master do exactly the scheme written out above
        ref = reference(algorithm, [h] * n)
        np.testing.assert_allclose(r["m1.x"], ref[:, 0], atol=1e-12, rtol=0)
        np.testing.assert_allclose(r["m2.x"], ref[:, 1], atol=1e-12, rtol=0)
        z = analytic(r.time)
        errors.append(max(np.max(np.abs(r["m1.x"] - z[:, 0])), np.max(np.abs(r["m2.x"] - z[:, 2]))))
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(len(errors) - 1)]
    print(f"\n{algorithm}: max error {['%.3e' % e for e in errors]} for h = {hs}; orders {['%.4f' % p for p in orders]}")
    assert all(0.97 < p < 1.03 for p in orders), orders
    assert errors[-1] < 1.5e-3


def test_gauss_seidel_order_and_jacobi_order_differ_only_in_constant(fmus):
    ja = simulate(oscillator(fmus, 0.01), algorithm="jacobi")
    gs = simulate(oscillator(fmus, 0.01), algorithm="gauss-seidel")
    assert gs.order == ["m1", "m2"]  # cycle without feedthrough: broken at the first listed
    assert np.max(np.abs(ja["m2.x"] - gs["m2.x"])) > 1e-4  # m2 sees m1(t+h) in Gauss-Seidel


# ----------------------------------------------------------------------------- step rejection


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_discarded_steps_are_retried_from_restored_states(fmus, algorithm):
    h = 0.1
    # m2 discards steps longer than h/4 from t in [1.0, 1.5) and spoils its own
    # state first: only restoring every FMU gives the right trajectory
    system = oscillator(fmus, h, discard_from=1.0, discard_to=1.5, max_step=h / 4, corrupt=True)
    # without retry: pythonfmu answers fmi2Terminated = true after a discard (its
    # do_step returned False), so the run ends there, as fmpy ends it
    ended = simulate(system, algorithm=algorithm)
    assert ended.termination.component == "m2" and ended.termination.time == pytest.approx(1.0)
    np.testing.assert_allclose(ended.time, np.arange(11) * h)
    r = simulate(system, algorithm=algorithm, on_discard="retry")
    np.testing.assert_array_equal(r.time, np.arange(41) * h)  # rows stay on the grid
    steps = []
    for k in range(40):
        steps += [h / 4] * 4 if 10 <= k < 15 else [h]
    ref = reference(algorithm, steps)
    grid = [0]
    for s in steps:
        grid.append(grid[-1] + 1)
    keep = np.cumsum([0] + [4 if 10 <= k < 15 else 1 for k in range(40)])
    np.testing.assert_allclose(r["m1.x"], ref[keep, 0], atol=1e-12, rtol=0)
    np.testing.assert_allclose(r["m2.x"], ref[keep, 1], atol=1e-12, rtol=0)
    # where: each of the 5 macro steps rejected at h, then both halves at h/2
    assert len(r.rejections) == 15
    assert {(rj.component, rj.reason) for rj in r.rejections} == {("m2", "fmi2Discard")}
    first = r.rejections[:3]
    assert [(rj.time, rj.step) for rj in first] == [(1.0, 0.1), (1.0, 0.05), (1.05, 0.05)]
    # still correct: as close to the analytic solution as the plain run
    z = analytic(r.time)
    plain = simulate(oscillator(fmus, h), algorithm=algorithm)
    assert np.max(np.abs(r["m1.x"] - z[:, 0])) <= np.max(np.abs(plain["m1.x"] - z[:, 0]))


def test_discard_beyond_max_halvings_fails(fmus):
    system = oscillator(fmus, 0.1, discard_from=1.0, discard_to=1.5, max_step=0.1 / 8)
    with pytest.raises(FmuCallError, match=r"component 'm2' .* at t = 1: returned fmi2Discard \(still at h = 0\.025 after 2 halvings\)") as info:
        simulate(system, algorithm="jacobi", on_discard="retry", max_halvings=2)
    assert len(info.value.result) == 11


# ----------------------------------------------------------------------------- multi-rate


@pytest.mark.parametrize("multiple", [2, 3])
def test_multirate_holds_inputs_and_outputs_between_steps(fmus, multiple, tmp_path):
    h = 0.02
    system = oscillator(fmus, h, stop=2.4, m2_multiple=multiple)
    r = simulate(system, algorithm="jacobi")
    assert r.multiples == {"m2": multiple}
    ref = reference("jacobi", [h] * (len(r) - 1), m2_multiple=multiple)
    np.testing.assert_allclose(r["m1.x"], ref[:, 0], atol=1e-12, rtol=0)
    np.testing.assert_allclose(r["m2.x"], ref[:, 1], atol=1e-12, rtol=0)
    # m2's output changes only every `multiple` steps
    changes = np.flatnonzero(np.diff(r["m2.x"]) != 0) + 1
    assert set(changes % multiple) == {0}
    # the annotation survives an SSD round trip
    back = read_ssd(write_ssd(system, tmp_path / "mr.ssd"))
    assert [c.step_multiple for c in back.components] == [1, multiple]
    assert 'cosim:StepMultiple value="%d"' % multiple in (tmp_path / "mr.ssd").read_text()
    np.testing.assert_array_equal(simulate(back, algorithm="jacobi").data, r.data)


def test_multirate_converges_and_checks_divisibility(fmus):
    errors = []
    for h in (0.02, 0.01, 0.005):
        r = simulate(oscillator(fmus, h, m2_multiple=2), algorithm="gauss-seidel")
        z = analytic(r.time)
        errors.append(np.max(np.abs(r["m1.x"] - z[:, 0])))
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    print(f"\nmulti-rate (m2 at 2h), gauss-seidel: orders {['%.4f' % p for p in orders]}")
    assert all(0.95 < p < 1.05 for p in orders)
    bad = oscillator(fmus, 0.1, stop=0.3, m2_multiple=2)
    with pytest.raises(SystemValidationError, match=r"step 2 x 0.1 = 0.2 of component 'm2' does not divide the interval"):
        Simulation(bad)


# ----------------------------------------------------------------------------- algebraic loops


def loop_system(fmus, k):
    comps = [
        Component("src", fmus / "CosimFxSource.fmu", {"v0": 1.0, "v1": 3.0, "t_step": 0.3}),
        Component("sum", fmus / "CosimFxSum.fmu", {"a": 1.0, "b": 1.0}),
        Component("gain", fmus / "CosimFxGain.fmu", {"k": k}),
    ]
    conns = [Connection("src", "y", "sum", "u1"), Connection("gain", "y", "sum", "u2"),
             Connection("sum", "y", "gain", "u")]
    return System("alg", comps, conns, stop_time=1.0, step_size=0.1)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_algebraic_loop_iterated_to_its_fixed_point(fmus, algorithm):
    r = simulate(loop_system(fmus, -0.5), algorithm=algorithm, algebraic_loops="iterate")
    s = np.where(r.time >= 0.3 - 1e-12, 3.0, 1.0)
    # y = s + k y  ->  y = s / (1 - k)
    np.testing.assert_allclose(r["sum.y"], s / 1.5, atol=1e-11, rtol=0)
    np.testing.assert_allclose(r["gain.y"], -0.5 * s / 1.5, atol=1e-11, rtol=0)


def test_algebraic_loop_refused_or_not_converging_is_named(fmus):
    system = loop_system(fmus, -0.5)
    with pytest.raises(SystemValidationError, match=r"algebraic loop .*sum -> gain -> sum"):
        Simulation(system)  # Gauss-Seidel refuses by default
    with pytest.raises(SystemValidationError, match=r"algebraic loop .*sum -> gain -> sum"):
        Simulation(system, algorithm="jacobi", algebraic_loops="refuse")
    assert len(simulate(system, algorithm="jacobi")) == 11  # default Jacobi: delayed, as libcosim
    with pytest.raises(AlgebraicLoopError, match=r"system .alg.: algebraic loop sum -> gain -> sum did not converge at t = 0 in 30") as info:
        simulate(loop_system(fmus, -2.0), algebraic_loops="iterate", loop_max_iterations=30)
    assert info.value.loop == ["sum", "gain"] and isinstance(info.value, RuntimeError)


# ----------------------------------------------------------------------------- error control


def test_step_doubling_meets_tolerance_better_than_the_fixed_step(fmus):
    fixed = simulate(oscillator(fmus, 0.1), algorithm="jacobi")
    err_fixed = np.max(np.abs(fixed["m1.x"] - analytic(fixed.time)[:, 0]))
    errs = []
    for atol in (1e-3, 1e-4):
        r = simulate(oscillator(fmus, 0.1), algorithm="jacobi",
                     step_control=StepControl(atol=atol, rtol=0.0, max_halvings=8, max_doublings=1))
        assert r.time[-1] == pytest.approx(4.0, abs=1e-12) and np.all(np.diff(r.time) > 0)
        assert len(np.unique(np.round(np.diff(r.time), 9))) > 1  # variable steps
        errs.append(np.max(np.abs(r["m1.x"] - analytic(r.time)[:, 0])))
    print(f"\nstep doubling: fixed h=0.1 error {err_fixed:.3e}; atol 1e-3 -> {errs[0]:.3e}, 1e-4 -> {errs[1]:.3e}")
    assert errs[1] < errs[0] < err_fixed


def test_step_control_retries_discards_too(fmus):
    system = oscillator(fmus, 0.1, discard_from=1.0, discard_to=1.5, max_step=0.025, corrupt=True)
    r = simulate(system, algorithm="gauss-seidel", step_control=StepControl(atol=1e-3, rtol=0, max_halvings=6))
    assert any(rj.reason == "fmi2Discard" and rj.component == "m2" for rj in r.rejections)
    assert np.max(np.abs(r["m1.x"] - analytic(r.time)[:, 0])) < 0.02


def test_step_control_never_restores_before_a_promised_communication_point(fmus):
    """fmi2DoStep(t, h, noSetFMUStatePriorToCurrentPoint=True) promises no
    fmi2SetFMUstate to a time before t; step doubling rejects after the second
    half step (from t + H/2) and restores to t, so it must not make that promise."""
    sim = Simulation(oscillator(fmus, 0.1), algorithm="jacobi",
                     step_control=StepControl(atol=1e-4, rtol=0.0, max_halvings=8, max_doublings=1))
    sim.initialize()
    promised = [-math.inf]  # latest communication point passed with the flag set
    violations = []
    for inst in sim._instances:
        def spy(c, t, h, no_set_prior, _do=inst.do_step):
            if no_set_prior:
                promised[0] = max(promised[0], t)
            return _do(c, t, h, no_set_prior)
        inst.do_step = spy
    restore = sim._restore

    def checked_restore(depth, t):
        if t < promised[0] - 1e-12:
            violations.append((t, promised[0]))
        restore(depth, t)

    sim._restore = checked_restore
    r = sim.run()
    assert any(rj.reason.startswith("error estimate") for rj in r.rejections)  # restores happened
    assert not violations, f"fmi2SetFMUstate to t before a promised point (t, promised): {violations[:3]}"


# ----------------------------------------------------------------------------- call timeout


def test_hanging_fmu_is_stopped_by_the_call_timeout(fmus, tmp_path):
    comps = [
        Component("src", fmus / "CosimFxSource.fmu"),
        Component("bad", fmus / "CosimFxFail.fmu", {"fail_time": 0.5, "mode": 3}),
    ]
    system = System("hang", comps, [Connection("src", "y", "bad", "u")], stop_time=1.0, step_size=0.1)
    out = tmp_path / "partial.csv"
    with pytest.raises(FmuCallError, match=r"fmi2DoStep failed for component 'bad' \(FMU .*CosimFxFail\.fmu\) at t = 0\.5: "
                                           r"did not return within the call timeout of 0\.3 s") as info:
        simulate(system, call_timeout=0.3, output=out)
    np.testing.assert_allclose(info.value.result.time, np.arange(6) * 0.1)
    assert len(out.read_text().splitlines()) == 7
    # the process goes on normally afterwards
    assert len(simulate(oscillator(fmus, 0.1, stop=0.5), call_timeout=5.0)) == 6


def test_unconnected_input_warns_with_its_start_value(fmus):
    comps = [Component("lag", fmus / "CosimFxLag.fmu", {"T": 0.5, "u": 2.0})]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        Simulation(System("w", comps, stop_time=1.0, step_size=0.1))
    msgs = [str(w.message) for w in caught]
    assert any("component 'lag', input 'u' is not connected: it keeps 2.0 (bound in the system file)" in m for m in msgs)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_generic_stepping_path_equals_the_fast_one(fmus, algorithm):
    """The options run through a second stepping loop; without discards,
    loops or multi-rate it must give the fast loop's rows bit for bit."""
    fast = simulate(oscillator(fmus, 0.05, stop=2.0), algorithm=algorithm)
    for options in ({"call_timeout": 10.0}, {"on_discard": "retry"}, {"algebraic_loops": "iterate"}):
        other = simulate(oscillator(fmus, 0.05, stop=2.0), algorithm=algorithm, **options)
        np.testing.assert_array_equal(other.data, fast.data, err_msg=str(options))
        assert other.rejections == []
