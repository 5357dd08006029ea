"""held_segment: the chamber whose pressure no longer moves the tip is the held one; no answer where the data
cannot tell (gains alike, a chamber whose pressure stood still, too few samples)."""

import numpy as np
import pytest

from softfd_monitor.held_segment import held_segment

T = np.arange(0.0, 3.0, 0.01)                                                  # s
P = 2e4 * np.column_stack([np.sin(2.0 * T), np.sin(1.3 * T + 1.0), np.sin(0.7 * T + 2.0)])   # Pa
GAIN = np.array([[2.0, 0.5, 1.0], [-1.0, 1.5, 1.0], [-1.0, -2.0, 1.0]]) * 1e-8   # m/Pa, chamber x coordinate


def tip(held, noise=0.0, seed=0):
    """The free chambers move the tip (m); the held one does not; mocap_state-like noise."""
    g = GAIN.copy()
    g[held] = 0.0
    return P @ g + np.random.default_rng(seed).normal(0.0, noise, (len(T), 3))


@pytest.mark.parametrize('held', [0, 1, 2])
def test_the_chamber_that_no_longer_moves_the_tip_names_the_held_segment(held):
    # 2 mm of motion from the free chambers, 0.05 mm of noise on the tip (the estimate of 5 markers at 0.1 mm)
    answer = held_segment(T, tip(held, noise=5e-5), T, P)
    assert answer.segment == held and answer.reason == 'its chamber moves the tip least'
    free = np.delete(answer.gains, held)
    assert answer.ratio == pytest.approx(free.min() / answer.gains[held]) and answer.ratio > 2   # (margin 1.2)
    exact = held_segment(T, tip(held), T, P)                       # without noise: the gains themselves
    np.testing.assert_allclose(np.delete(exact.gains, held), np.delete(np.linalg.norm(GAIN, axis=1), held),
                               rtol=1e-9)
    assert exact.gains[held] < 1e-20


def test_pressures_at_other_stamps_are_interpolated_and_tip_samples_outside_them_unused():
    t_p = np.arange(-0.5, 2.0, 0.013)                              # another rate, ending before the tip does
    p = 2e4 * np.column_stack([np.sin(2.0 * t_p), np.sin(1.3 * t_p + 1.0), np.sin(0.7 * t_p + 2.0)])
    y = tip(1)
    y[T > 2.0] = 1.0                                               # would ruin the fit if it were used
    assert held_segment(T, y, t_p, p).segment == 1


def test_no_answer_where_the_data_cannot_tell():
    alike = held_segment(T, P @ np.ones((3, 3)) * 1e-8, T, P)       # every chamber moves the tip alike
    assert alike.segment is None and alike.ratio == pytest.approx(1.0, abs=1e-6)
    assert alike.reason.startswith('the two smallest gains within 1.2x')
    still = P.copy()
    still[:, 2] = 1e4 + 500.0 * np.sin(T)                          # chamber 2 swung by 0.5 kPa only
    idle = held_segment(T, tip(0), T, still)
    assert idle.segment is None and idle.reason == 'chamber 2 pressure swung by 500 Pa, less than 2000'
    assert held_segment(T[:5], tip(0)[:5], T, P).segment is None
    assert held_segment(T, tip(0), T[:1], P[:1]).reason == 'too few samples'
