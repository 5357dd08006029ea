"""The sliding L1 norm against a direct integral, on irregular samples."""

import numpy as np
import pytest

from softfd_monitor import l1_window
from softfd_monitor.l1_window import SlidingL1Norm


def direct(t_s, a_s, t, T):
    """(1/T) int_{t-T}^{t} of the piecewise-linear interpolant of |r| through the samples, by its knots."""
    start = max(t - T, t_s[0])
    knots = np.concatenate([[start], t_s[(t_s > start) & (t_s < t)], [t]])
    values = np.column_stack([np.interp(knots, t_s, a_s[:, k]) for k in range(a_s.shape[1])])
    return np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(knots)[:, None], axis=0) / T


def test_matches_the_direct_integral_on_irregular_samples():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.exponential(0.01, 2000)) + 5.0            # Poisson sample times, gaps up to ~0.08 s
    r = np.column_stack([np.sin(3 * t), rng.normal(0, 1, len(t)), np.where(t > 10, 2.0, -0.5)])
    w = SlidingL1Norm(1.5, 3)
    for k in range(len(t)):
        got = w.update(t[k], r[k])
        if k % 37 == 0 or k == len(t) - 1:
            np.testing.assert_allclose(got, direct(t[:k + 1], np.abs(r[:k + 1]), t[k], 1.5), rtol=1e-10, atol=1e-13)
    assert len(w._samples) < 1.5 / 0.01 * 2                      # only the window is kept


def test_smooth_signal_converges_to_its_mean_absolute_value():
    t = np.arange(0, 20, 0.01)
    w = SlidingL1Norm(np.pi, 1)                                  # one period of |sin t|
    for tk in t:
        value = w.update(tk, [np.sin(tk)])
    assert value[0] == pytest.approx(2 / np.pi, abs=2e-5)        # trapezoid error O(dt^2)
    assert w.full


def test_long_runs_do_not_drift(monkeypatch):
    monkeypatch.setattr(l1_window, 'RESUM', 500)
    w = SlidingL1Norm(0.5, 1)
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.005, 0.015, 5000))
    a = rng.uniform(0, 1e6, len(t))                              # large values: rounding would show
    for k in range(len(t)):
        a[k] = 1e-3 if k > 4900 else a[k]
        got = w.update(t[k], [a[k]])
    np.testing.assert_allclose(got, direct(t, a[:, None], t[-1], 0.5), rtol=1e-9)


def test_rejects_time_going_backwards_and_bad_T():
    w = SlidingL1Norm(1.0, 1)
    w.update(1.0, [1.0])
    with pytest.raises(ValueError, match='time order'):
        w.update(1.0, [1.0])
    with pytest.raises(ValueError, match='window length'):
        SlidingL1Norm(0.0, 1)
