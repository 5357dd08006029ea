"""Mocap -> end-effector state against synthetic trajectories with known truth."""

import numpy as np
import pytest

from softfd_monitor.end_effector import (STATUS_DEGRADED, STATUS_INVALID, STATUS_OK, EndEffectorEstimator,
                                         EstimatorConfig)
from softfd_monitor.rigid_fit import fit_template
from softfd_monitor.velocity_estimator import WindowVelocity
from softfd_sim.rigid import matrix_to_quaternion, quaternion_to_matrix
from softfd_sim.trunk import DEFAULT_MARKERS

LABELS = tuple(f'cap_{i}' for i in range(5))
RATE = 100.0


def rotation(axis, angle):
    return quaternion_to_matrix(np.r_[np.sin(angle / 2) * np.asarray(axis) / np.linalg.norm(axis),
                                      np.cos(angle / 2)])


def trajectory(t):
    """A tip circling at 10 mm radius, 8 s period, tilting with it (like the training motion)."""
    w = 2 * np.pi / 8
    p = np.array([0.01 * np.cos(w * t), 0.01 * np.sin(w * t), 0.114 + 0.002 * np.sin(2 * w * t)])
    v = np.array([-0.01 * w * np.sin(w * t), 0.01 * w * np.cos(w * t), 0.004 * w * np.cos(2 * w * t)])
    R = rotation([-np.sin(w * t), np.cos(w * t), 0.0], 0.15)
    return p, v, R


def frames(duration, noise=0.0, seed=0, jitter=0.0):
    rng = np.random.default_rng(seed)
    for k in range(int(duration * RATE)):
        t = k / RATE + (rng.uniform(-jitter, jitter) if jitter else 0.0)
        p, v, R = trajectory(t)
        markers = DEFAULT_MARKERS @ R.T + p + rng.normal(0, noise, (5, 3))
        yield t, markers, p, v


def estimator(**kw):
    return EndEffectorEstimator(EstimatorConfig(template=DEFAULT_MARKERS, **kw))


def test_rigid_fit_recovers_the_pose_and_rejects_outliers_and_swaps():
    R, t = rotation([1, 2, 3], 0.8), np.array([0.1, -0.2, 0.3])
    observed = DEFAULT_MARKERS @ R.T + t
    fit = fit_template(DEFAULT_MARKERS, observed, np.ones(5, bool), 1e-3)
    assert fit.valid and fit.rms < 1e-12 and np.allclose(fit.R, R) and np.allclose(fit.t, t)
    ghost = observed.copy()
    ghost[2] += [0.02, 0, 0]                       # one marker 2 cm off
    fit = fit_template(DEFAULT_MARKERS, ghost, np.ones(5, bool), 1e-3)
    assert fit.valid and fit.rejected.tolist() == [False, False, True, False, False] and np.allclose(fit.R, R)
    swapped = observed[[1, 0, 2, 3, 4]]
    fit = fit_template(DEFAULT_MARKERS, swapped, np.ones(5, bool), 1e-3)
    assert fit.valid and fit.used.sum() == 3 and not fit.used[0] and not fit.used[1]
    occluded = np.array([True, False, True, False, True])
    fit = fit_template(DEFAULT_MARKERS, np.where(occluded[:, None], observed, np.nan), occluded, 1e-3)
    assert fit.valid and np.allclose(fit.t, t)
    fit = fit_template(DEFAULT_MARKERS, observed, np.array([True, True, False, False, False]), 1e-3)
    assert not fit.valid and '2 usable markers, 3 needed' in fit.reason


def test_velocity_window_is_exact_for_lines_and_delayed_by_half_a_window():
    est = WindowVelocity(window=0.05)
    for k in range(10):
        t = 0.01 * k + (0.003 if k % 2 else 0.0)     # irregular spacing
        v, valid, delay = est.add(t, np.array([2.0 * t, -t, 0.5]))
    assert valid and np.allclose(v, [2.0, -1.0, 0.0])
    assert delay == pytest.approx(0.5 * 0.04, abs=0.004)
    v, valid, _ = est.add(0.3, np.zeros(3))           # after a gap: history dropped
    assert not valid


def test_clean_trajectory_position_exact_velocity_within_the_window_error():
    est = estimator()
    worst_p, worst_v = 0.0, 0.0
    for t, markers, p, v in frames(3.0):
        e = est.update_markers(t, LABELS, markers)
        assert e.valid and e.status == STATUS_OK and e.markers_used == 5
        worst_p = max(worst_p, np.abs(e.position - p).max())
        if e.velocity_valid:
            _, v_delayed, _ = trajectory(t - e.velocity_delay)
            worst_v = max(worst_v, np.abs(e.velocity - v_delayed).max())
    assert worst_p < 1e-12
    # the line fit is exact at the window centre up to the trajectory's third derivative:
    # |v_err| <= |p'''| window^2 / 24 ~ 1e-6 m/s here
    assert worst_v < 1e-5


def test_noisy_trajectory_errors_within_the_noise_bounds():
    sigma = 2e-4                                    # 0.2 mm per coordinate, a typical mocap
    est = estimator()
    dp, dv, delays = [], [], []
    for t, markers, p, v in frames(10.0, noise=sigma, seed=1, jitter=0.002):
        e = est.update_markers(t, LABELS, markers)
        if e.velocity_valid:
            dp.append(e.position - p)
            dv.append(e.velocity - trajectory(t - e.velocity_delay)[1])
            delays.append(e.velocity_delay)
    dp, dv = np.array(dp), np.array(dv)
    # the fit of 5 markers averages the noise: ~sigma / sqrt(5) per coordinate (lever arms add a bit)
    assert np.sqrt(np.mean(dp**2)) < 0.8 * sigma
    # line fit over n ~ 5 samples in 50 ms: sigma_v ~ sigma_p sqrt(12 / (n T^2)) ~ 6 mm/s for sigma_p
    assert np.sqrt(np.mean(dv**2)) < 1.5 * np.sqrt(np.mean(dp**2)) * np.sqrt(12 / (5 * 0.05**2))
    assert np.median(delays) == pytest.approx(0.02, abs=0.005)


def test_occlusions_outliers_and_too_few_markers():
    est = estimator()
    t, markers, p, _ = next(frames(0.01))
    visible = np.array([True, False, True, True, False])
    e = est.update_markers(t, LABELS, np.where(visible[:, None], markers, np.nan), visible)
    assert e.valid and e.status == STATUS_DEGRADED and e.markers_used == 3 and np.allclose(e.position, p)
    swapped = markers[[0, 1, 3, 2, 4]]
    e = est.update_markers(t + 0.01, LABELS, swapped)
    assert e.valid and e.status == STATUS_DEGRADED and e.markers_used == 3
    e = est.update_markers(t + 0.02, LABELS[:2], markers[:2])
    assert not e.valid and e.status == STATUS_INVALID and not e.velocity_valid and 'usable markers' in e.reason
    assert np.all(np.isnan(e.position))


def test_outputs_keeps_the_frames_with_a_valid_pose_and_velocity_in_order():
    from types import SimpleNamespace
    est = estimator()
    stream, truth = [], {}
    for k, (t, markers, p, v) in enumerate(frames(0.2)):
        visible = np.ones(5, bool) if k != 10 else np.array([True, True, False, False, False])
        stream.append(SimpleNamespace(stamp=t, positions=markers, visible=visible))
        truth[t] = p
    stream.insert(5, stream[4])                      # a duplicate: rejected, counted
    out = est.outputs(stream, LABELS)
    stamps = [t for t, _ in out]
    # the velocity needs 3 poses (min_samples); frame 10 has 2 markers, no pose; the duplicate is dropped
    assert stamps == sorted(stamps) and len(stamps) == len(set(stamps))
    assert 0.1 not in stamps and stamps[0] == pytest.approx(0.02) and len(out) == 20 - 2 - 1
    assert all(np.allclose(y[:3], truth[t], atol=1e-12) for t, y in out) and out[0][1].shape == (6,)
    assert est.counters.duplicate == 1 and est.counters.invalid >= 1


def test_bad_stamps_are_rejected_and_counted():
    est = estimator()
    t, markers, _, _ = next(frames(0.01))
    assert est.update_markers(1.0, LABELS, markers).valid
    assert est.update_markers(1.0, LABELS, markers) == 'duplicate stamp'
    assert est.update_markers(0.5, LABELS, markers).startswith('out-of-order stamp')
    assert est.update_markers(float('nan'), LABELS, markers) == 'non-finite stamp'
    assert est.update_markers(1.1, LABELS[:4], markers) == 'labels, positions and visibility differ in length'
    c = est.counters
    assert (c.accepted, c.duplicate, c.out_of_order, c.malformed) == (1, 1, 1, 2)


def test_dropout_goes_stale_and_recovers_without_a_velocity_spike():
    est = estimator()
    spikes = []
    for t, markers, p, v in frames(4.0):
        if 1.0 <= t < 1.5:                         # 0.5 s mocap dropout
            assert t < 1.1 or est.is_stale(t, timeout=0.1)
            continue
        e = est.update_markers(t, LABELS, markers)
        if t >= 1.5 and e.velocity_valid:
            spikes.append(np.abs(e.velocity - trajectory(t - e.velocity_delay)[1]).max())
        if t == pytest.approx(1.5):
            assert not e.velocity_valid, 'no velocity from differencing across the gap'
    assert max(spikes) < 1e-5 and not est.is_stale(4.0, timeout=0.1)


def test_template_captured_at_rest_then_tracking():
    est = EndEffectorEstimator(EstimatorConfig(template=None, capture_frames=10))
    rest = DEFAULT_MARKERS + [0.0, 0.0, 0.114]
    for k in range(10):
        e = est.update_markers(0.01 * k, LABELS, rest)
        assert not e.valid and 'capturing' in e.reason
    R, t = rotation([0, 1, 0], 0.2), np.array([0.005, 0.0, 0.001])
    e = est.update_markers(0.2, LABELS, (rest - rest.mean(0)) @ R.T + rest.mean(0) + t)
    # the captured frame's origin is the markers' centroid
    assert e.valid and np.allclose(e.position, rest.mean(0) + t)
    assert np.allclose(quaternion_to_matrix(e.orientation), R)


def test_calibration_and_pose_input():
    q_bm = matrix_to_quaternion(rotation([0, 0, 1], np.pi / 2))
    est = EndEffectorEstimator(EstimatorConfig(template=DEFAULT_MARKERS, base_from_mocap_rotation=q_bm,
                                               base_from_mocap_translation=np.array([0.0, 0.0, -1.0]),
                                               ee_offset=np.array([0.0, 0.0, -0.01])))
    e = est.update_pose(0.0, [1.0, 0.0, 1.2], [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(e.position, [0.0, 1.0, 0.19], atol=1e-12)
    assert est.update_pose(0.01, [0, 0, 0], [0, 0, 0, 0]).startswith('not a valid quaternion')
    assert est.update_pose(0.02, [np.nan, 0, 0], [0, 0, 0, 1]).startswith('non-finite pose')


@pytest.mark.parametrize('kw, message', [
    ({'template': np.zeros((4, 3))}, 'template: need 5 x 3'),
    ({'template': np.c_[np.arange(5.0), np.zeros(5), np.zeros(5)]}, 'collinear'),
    ({'ee_offset': [0, 0]}, 'ee_offset'),
    ({'base_from_mocap_rotation': [0, 0, 0, 0]}, 'quaternion'),
    ({'labels': ('a', 'a', 'b')}, 'distinct'),
])
def test_bad_configuration_is_refused(kw, message):
    with pytest.raises(ValueError, match=message):
        EndEffectorEstimator(EstimatorConfig(**{'template': DEFAULT_MARKERS, **kw}))
