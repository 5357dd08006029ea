"""Causal end-effector velocity from time-stamped positions: a sliding-window least-squares line.

Over the samples with stamps in (t - window, t], fit p(tau) = a + b (tau - tau_mean)
by least squares, per coordinate; the slope b is the velocity estimate. It
uses the message stamps (not arrival times), so irregular spacing and jitter
are handled exactly. For a trajectory that is quadratic within the window the
slope equals the true velocity at tau_mean, so the estimate is delayed by
``delay = t - tau_mean`` (about window / 2 at a regular rate: 25 ms for the
default 50 ms window at 100 Hz), with white position noise sigma reduced to
about sigma sqrt(12 / (n window^2)) for n samples.

A gap longer than ``max_gap`` between two samples empties the window: the
velocity is reported invalid until ``min_samples`` new samples have come, so
a dropout never produces a spike from differencing across it.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class WindowVelocity:
    def __init__(self, window: float = 0.05, min_samples: int = 3, max_gap: float = 0.1):
        if not (window > 0 and min_samples >= 2 and max_gap > 0):
            raise ValueError('velocity window and max_gap must be > 0 s, min_samples >= 2')
        self.window, self.min_samples, self.max_gap = window, min_samples, max_gap
        self._t: deque[float] = deque()
        self._p: deque[np.ndarray] = deque()

    def reset(self) -> None:
        self._t.clear()
        self._p.clear()

    def add(self, t: float, p: np.ndarray) -> tuple[np.ndarray, bool, float]:
        """Add a sample; returns (velocity (3,) m/s, valid, delay s). Stamps must increase."""
        if self._t and t - self._t[-1] > self.max_gap:
            self.reset()
        self._t.append(t)
        self._p.append(np.asarray(p, float))
        while self._t and self._t[0] <= t - self.window - 1e-12:
            self._t.popleft()
            self._p.popleft()
        if len(self._t) < self.min_samples:
            return np.zeros(3), False, float('nan')
        tau = np.fromiter(self._t, float)
        P = np.array(self._p)
        centre = tau.mean()
        d = tau - centre
        slope = (d @ (P - P.mean(axis=0))) / (d @ d)
        return slope, True, t - centre
