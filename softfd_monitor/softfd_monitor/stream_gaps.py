"""Gaps and lost samples in a stamped sample stream (mocap frames, end-effector states).

The stream's nominal period is the median of the last ``history`` spacings
between stamps (at least ``min_history`` of them; before that nothing is
judged), so it follows whatever rate the mocap system runs at (100, 120,
240 Hz) without a parameter, and a jittered stream is not a gappy one. A
spacing longer than ``factor`` periods is a gap, and it lost

    round(spacing / period) - 1

samples. Only regular spacings (not gaps) enter the median, so a burst of
gaps never redefines the rate.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class StreamGaps:
    """Counts ``gaps``, ``samples_lost`` and the ``longest`` gap (s) of increasing stamps given to `add`."""

    def __init__(self, factor: float = 1.5, history: int = 64, min_history: int = 8):
        if not (factor > 1 and history >= min_history >= 1):
            raise ValueError('gap factor must be > 1 and history >= min_history >= 1')
        self.factor, self.min_history = factor, min_history
        self._spacings: deque[float] = deque(maxlen=history)
        self._period = None
        self._last = None
        self.gaps = self.samples_lost = 0
        self.longest = 0.0

    @property
    def period(self) -> float | None:
        """The nominal period, s (None until ``min_history`` regular spacings were seen)."""
        return self._period

    def add(self, t: float) -> float:
        """The next stamp (s); returns its spacing if it ends a gap, else 0. A stamp not after the last one
        (a duplicate, an out-of-order message) is no part of the stream: ignored."""
        if self._last is not None and not t > self._last:
            return 0.0
        last, self._last = self._last, t
        if last is None:
            return 0.0
        spacing = t - last
        if self._period is not None and spacing > self.factor * self._period:
            self.gaps += 1
            self.samples_lost += max(int(round(spacing / self._period)) - 1, 1)
            self.longest = max(self.longest, spacing)
            return spacing
        self._spacings.append(spacing)
        if len(self._spacings) >= self.min_history:
            self._period = float(np.median(self._spacings))
        return 0.0

    def restart(self) -> None:
        """Forget the last stamp (a re-armed or reset stream), keep the counts and the period."""
        self._last = None

    def as_dict(self) -> dict:
        return {'gaps': self.gaps, 'samples_lost': self.samples_lost, 'longest_gap': self.longest}
