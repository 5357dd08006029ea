"""Training data: bags and snapshot files onto the identifier's grid, and what a bad input does."""

import numpy as np
import pytest

from softfd_identify import training_data
from softfd_identify.training_data import Samples, resample


def write_bag(path, t_y, y, t_u, u, valid=None):
    training_data.write_bag(path, t_u, u, t_y, y, valid)


def ramp(t):
    return np.column_stack([t, 2 * t, -t, np.ones_like(t), 2 * np.ones_like(t), -np.ones_like(t)])


def test_resample_holds_u_and_interpolates_y_on_irregular_stamps():
    rng = np.random.default_rng(1)
    t_y = np.cumsum(0.01 + 0.004 * rng.uniform(-1, 1, 300))          # jittered 100 Hz
    t_u = np.arange(0.0, 3.5, 0.25)
    u = np.column_stack([np.arange(len(t_u)), -np.arange(len(t_u)), np.zeros(len(t_u))]) * 0.1
    (s,) = resample(Samples(t_u, u), Samples(t_y, ramp(t_y)), None, 0.01, 0.1)
    assert np.allclose(np.diff(s.t), 0.01)
    np.testing.assert_allclose(s.y, ramp(s.t), atol=1e-12)           # linear data: interpolation exact
    expected_u = u[np.searchsorted(t_u, s.t, side='right') - 1]      # last command issued at or before t
    np.testing.assert_array_equal(s.u, expected_u)


def test_a_gap_splits_the_data_instead_of_bridging_it():
    t = np.concatenate([np.arange(0, 2, 0.01), np.arange(2.5, 4, 0.01)])
    parts = resample(Samples(np.array([0.0]), np.zeros((1, 3))), Samples(t, ramp(t)), None, 0.01, 0.1)
    assert len(parts) == 2
    assert parts[0].t[-1] <= 1.99 + 1e-9 and parts[1].t[0] >= 2.5 - 1e-9


def test_nan_and_duplicate_samples_are_dropped_and_counted():
    s = Samples.of([(0.0, [1.0]), (0.01, [np.nan]), (0.02, [2.0]), (0.02, [5.0]), (0.015, [3.0])], 1, 'y')
    np.testing.assert_array_equal(s.t, [0.0, 0.015, 0.02])
    np.testing.assert_array_equal(s.values[:, 0], [1.0, 3.0, 2.0])
    assert s.rejected == 2


def test_bag_round_trip_skips_invalid_samples(tmp_path):
    t = np.arange(1.0, 3.0, 0.01)
    valid = np.ones(len(t), bool)
    valid[50] = False                                                # one INVALID frame: interpolated over
    write_bag(tmp_path / 'bag', t, ramp(t), [0.5, 2.0], [[0.1, 0.2, 0.3], [-0.1, 0, 0]], valid)
    samples = training_data.read_bag(tmp_path / 'bag')
    assert samples['y'].rejected == 1 and len(samples['y'].t) == len(t) - 1
    (s,) = training_data.from_bag(tmp_path / 'bag')
    assert s.t[0] == pytest.approx(1.0) and s.t[-1] == pytest.approx(2.99)
    np.testing.assert_allclose(s.y, ramp(s.t), atol=1e-9)
    np.testing.assert_allclose(s.u[s.t < 2.0 - 1e-9], [[0.1, 0.2, 0.3]] * int(np.sum(s.t < 2.0 - 1e-9)))


def test_bag_without_the_needed_topic_is_refused_by_name(tmp_path):
    t = np.arange(0, 1, 0.01)
    write_bag(tmp_path / 'bag', t, ramp(t), [], [])
    with pytest.raises(ValueError, match=r'has no actuator_cmd topic \(it has: end_effector\)'):
        training_data.from_bag(tmp_path / 'bag')


def test_corrupt_or_missing_bag_is_a_clear_error(tmp_path):
    t = np.arange(0, 1, 0.01)
    write_bag(tmp_path / 'bag', t, ramp(t), [0.0], [[0, 0, 0]])
    (data,) = (tmp_path / 'bag').glob('*.mcap')
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])  # truncated
    with pytest.raises(ValueError, match='cannot read bag'):
        training_data.from_bag(tmp_path / 'bag')
    with pytest.raises(ValueError, match='cannot read bag'):
        training_data.from_bag(tmp_path / 'nothing')


def test_the_start_up_skip_counts_from_the_recording_not_from_each_stretch():
    t = np.concatenate([np.arange(0, 5, 0.01), np.arange(5.5, 12, 0.01)])
    parts = resample(Samples(np.array([0.0]), np.zeros((1, 3))), Samples(t, ramp(t)), None, 0.01, 0.1, 'bag')
    assert len(parts) == 2
    kept = training_data.skip_start(parts, 8.0)
    assert len(kept) == 1 and kept[0].t[0] == pytest.approx(8.0)      # the second stretch from t = 8, not 13.5
    assert training_data.skip_start(parts, 20.0) == []
