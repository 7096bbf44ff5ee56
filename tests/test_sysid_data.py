"""IdData: validation lists every problem; npz round trip."""

import numpy as np
import pytest

from sysid.data import IdData, IdDataError, min_samples


def _data(N=100, seed=0):
    rng = np.random.default_rng(seed)
    return IdData(rng.standard_normal((N, 4)), rng.standard_normal((N, 3)), 0.1,
                  {"seed": seed, "region": 7, "plant": {"Jp": 0.08}})


def test_valid_data_has_no_problems():
    d = _data()
    assert d.problems(3, 1, 2) == []
    d.validate(3, 1, 2)
    assert d.N == 100 and d.time[-1] == pytest.approx(9.9)


def test_error_is_value_error_and_names_channel_and_sample():
    d = _data()
    d.y[17, 1] = np.nan
    d.u[42, 3] = np.inf
    with pytest.raises(ValueError, match=r"y\[:, 1\] \(roll\) has non-finite values at sample 17"):
        d.validate()
    with pytest.raises(IdDataError, match=r"u\[:, 3\] \(Vb\) .* sample 42"):
        d.validate()
    assert len(d.problems()) == 2


def test_constant_channel_and_too_short():
    d = _data(N=12)
    d.u[:, 2] = 1.5
    probs = d.problems(3, 1, 2)
    assert any("u[:, 2] (Vl) is constant" in p for p in probs)
    assert any("too short: 12 samples" in p for p in probs)
    assert min_samples(3, 1, 2) == 3 + 1 + 9 + 4 + 1


def test_shape_errors():
    with pytest.raises(IdDataError, match="u must have shape"):
        IdData(np.zeros((10, 3)), np.zeros((10, 3)))
    with pytest.raises(IdDataError, match="u has 10 samples but y has 9"):
        IdData(np.zeros((10, 4)), np.zeros((9, 3)))


def test_save_load_round_trip(tmp_path):
    d = _data()
    path = d.save(tmp_path / "exp")
    assert path.suffix == ".npz"
    e = IdData.load(path)
    np.testing.assert_array_equal(e.u, d.u)
    np.testing.assert_array_equal(e.y, d.y)
    assert e.Ts == d.Ts and e.metadata == d.metadata


def test_split_is_paper_style():
    d = _data(N=1400)
    a, b = d.split(800)
    assert (a.N, b.N) == (800, 600)
    np.testing.assert_array_equal(b.y[0], d.y[800])
    assert b.metadata["segment"] == [800, 1400]
