"""Step-response metrics against analytic responses."""
import math

import numpy as np
import pytest

from metrics.step_response import moving_average, schedule_metrics, transition_metrics


def test_first_order_transient_time_is_tau_ln20():
    tau, h = 1.3, 0.01
    t = np.arange(0, 20, h)
    y = np.where(t < 2, 0.0, 1 - np.exp(-(t - 2) / tau))
    m = transition_metrics(t, y, 2.0, 20.0, 0.0, 1.0, smooth=0.0)
    assert m.transient_time == pytest.approx(tau * math.log(20), abs=h)
    assert m.overshoot == 0.0
    tail = y[t >= 11.0] - 1.0  # settled window: the second half of the hold
    assert m.ss_std == pytest.approx(np.std(tail), rel=1e-9)


def test_second_order_overshoot_matches_closed_form():
    zeta, wn, h = 0.3, 2.0, 0.001
    t = np.arange(0, 30, h)
    wd = wn * math.sqrt(1 - zeta ** 2)
    y = 5 * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t)))
    m = transition_metrics(t, y, 0.0, 30.0, 0.0, 5.0, smooth=0.0)
    assert m.overshoot == pytest.approx(5 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)), rel=1e-4)
    # the 5 % envelope bound: exp(-zeta wn T) / sqrt(1-zeta^2) = 0.05 gives an upper bound
    assert m.transient_time < -math.log(0.05 * math.sqrt(1 - zeta ** 2)) / (zeta * wn)


def test_noise_widens_the_band_to_three_sigma():
    rng = np.random.default_rng(0)
    t = np.arange(0, 40, 0.1)
    y = np.where(t < 5, 0.0, 1.0) + rng.normal(0, 0.2, len(t))
    m = transition_metrics(t, y, 5.0, 40.0, 0.0, 1.0)
    sel = t >= 5.0 - 1e-9
    ts, ys = t[sel], y[sel]
    ma_std = np.std(moving_average(ts, ys, 1.0)[ts >= 22.5 - 1e-9] - 1.0)
    assert m.band == pytest.approx(3 * ma_std, rel=1e-9)
    assert m.band > 0.05
    assert m.ss_std == pytest.approx(0.2, rel=0.15)


def test_moving_average_of_a_constant_and_a_ramp():
    t = np.arange(0, 10, 0.1)
    assert moving_average(t, np.full(len(t), 3.0), 1.0) == pytest.approx(np.full(len(t), 3.0))
    r = moving_average(t, t.copy(), 1.0)
    assert r[20:-20] == pytest.approx(t[20:-20] - 0.05, abs=1e-9)  # even window: centred half a sample early


def test_schedule_metrics_finds_every_switch():
    t = np.arange(0, 30, 0.1)
    ref = np.where(t < 10, 0.0, np.where(t < 20, 2.0, 0.0))
    ms = schedule_metrics(t, {"pitch": ref.copy(), "roll": np.zeros(len(t))},
                          {"pitch": ref, "roll": np.zeros(len(t))})
    assert [(m.axis, m.t_switch, m.y0, m.y1) for m in ms] == [
        ("pitch", pytest.approx(10.0), 0.0, 2.0), ("roll", pytest.approx(10.0), 0.0, 0.0),
        ("pitch", pytest.approx(20.0), 2.0, 0.0), ("roll", pytest.approx(20.0), 0.0, 0.0)]
    assert all(m.transient_time == 0.0 and m.overshoot == 0.0 for m in ms)
