"""A stand-in for a motion-capture system: marker noise, dropouts and latency (all off by default).

Each simulated frame carries the true marker positions captured at time t;
the model adds independent Gaussian noise (std ``noise_std``, m, per
coordinate), hides each marker independently with probability
``dropout_rate`` (hidden markers: visible false, NaN position, as a real
system reports an occlusion), and delivers the frame ``latency`` s later,
still stamped with its capture time (as mocap drivers stamp frames).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MocapFrame:
    stamp: float              # capture time, s
    positions: np.ndarray     # (K, 3), m; NaN where hidden
    visible: np.ndarray       # (K,) bool


class MocapModel:
    def __init__(self, noise_std: float = 0.0, dropout_rate: float = 0.0, latency: float = 0.0,
                 seed: int = 0):
        if not (np.isfinite(noise_std) and noise_std >= 0):
            raise ValueError(f'mocap noise_std must be >= 0 m, got {noise_std}')
        if not 0 <= dropout_rate < 1:
            raise ValueError(f'mocap dropout_rate must be in [0, 1), got {dropout_rate}')
        if not (np.isfinite(latency) and latency >= 0):
            raise ValueError(f'mocap latency must be >= 0 s, got {latency}')
        self.noise_std, self.dropout_rate, self.latency = noise_std, dropout_rate, latency
        self._rng = np.random.default_rng(seed)
        self._queue: deque[MocapFrame] = deque()

    def capture(self, stamp: float, markers: np.ndarray) -> None:
        """Record the true markers (K, 3) at ``stamp``."""
        positions = markers + self._rng.normal(0.0, self.noise_std, markers.shape) if self.noise_std else markers.copy()
        visible = self._rng.random(len(markers)) >= self.dropout_rate if self.dropout_rate \
            else np.ones(len(markers), bool)
        positions[~visible] = np.nan
        self._queue.append(MocapFrame(stamp, positions, visible))

    def deliver(self, now: float) -> list[MocapFrame]:
        """Frames whose latency has elapsed at ``now``, oldest first."""
        out = []
        while self._queue and self._queue[0].stamp + self.latency <= now + 1e-9:
            out.append(self._queue.popleft())
        return out
