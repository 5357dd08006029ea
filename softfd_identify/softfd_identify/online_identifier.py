"""The identifier of eqs. (15)-(18) on live samples, as the ``identifier`` node runs it.

Samples come one at a time with their stamps: commands u (held until the
next one), and outputs y (or reduced states x_r, state feedback). Each
output sample one identifier step of dt is taken, so the samples must come
about dt apart: a sample less than dt / 2 after the previous one is skipped
(counted), and after a gap longer than ``max_gap`` the observer and x_hat
restart from the data (the weights are kept), as the trainer does at the
start of each record. The averaging window of eq. (16) opens after
``average_after`` s of learning; `model` is the constant model so far.
"""

from __future__ import annotations

import numpy as np

from softfd_identify.identifier import HighGainObserver, RBFIdentifier
from softfd_identify.model import ConstantModel
from softfd_identify.rbf_lattice import RBFLattice
from softfd_identify.trainer import TrainConfig


class OnlineIdentifier:
    def __init__(self, basis, config: TrainConfig = TrainConfig(), m: int = 3, average_after: float = 60.0,
                 max_gap: float = 0.1):
        if config.lattice.dim != basis.r:
            raise ValueError(f'lattice dimension {config.lattice.dim} != basis r = {basis.r}')
        if not (average_after >= 0 and max_gap > 0):
            raise ValueError('average_after must be >= 0 s and max_gap > 0 s')
        self.basis, self.config, self.average_after, self.max_gap = basis, config, average_after, max_gap
        self.dt = config.identifier.dt
        # one thread: a sample at a time, at 100 Hz, leaves the other cores to the rest of the robot
        self.identifier = RBFIdentifier(RBFLattice(config.lattice), m, config.identifier, basis.to_lattice,
                                        threads=1)
        self.observer = None
        self.u = None
        self.last_t = None
        self.learned = 0.0                       # s of learning (steps x dt)
        self.counters = {'steps': 0, 'restarts': 0, 'skipped': 0, 'rejected': 0}

    def command(self, t: float, u) -> bool:
        u = np.asarray(u, float)
        if u.shape != (self.identifier.m,) or not np.all(np.isfinite(u)):
            self.counters['rejected'] += 1
            return False
        self.u = np.clip(u, -1.0, 1.0)
        return True

    def sample(self, t: float, value) -> np.ndarray | None:
        """One output sample y (p,) (or x_r (r,) with state feedback) at stamp t; returns x_hat, or None
        if the sample was not used (no command yet, non-finite, out of order or too soon)."""
        value = np.asarray(value, float)
        if self.u is None:
            return None
        expected = self.basis.r if self.config.feedback == 'state' else self.basis.C_r.shape[0]
        if value.shape != (expected,) or not np.all(np.isfinite(value)) or not np.isfinite(t) or (
                self.last_t is not None and t <= self.last_t):
            self.counters['rejected'] += 1
            return None
        if self.last_t is not None and t - self.last_t < 0.5 * self.dt:
            self.counters['skipped'] += 1
            return None
        restart = self.last_t is None or t - self.last_t > self.max_gap
        self.last_t = t
        if self.config.feedback == 'state':
            x = value
        else:
            if restart:
                self.observer = HighGainObserver(self.basis.C_r, self.basis.y_ref, self.config.observer_gain, self.dt)
            x = self.observer.step(value)
        if restart:
            self.identifier.reset(x)
            self.counters['restarts'] += 1
        if not self.identifier.averaging and self.learned >= self.average_after:
            self.identifier.start_averaging()
        x_hat = self.identifier.step(x, self.u)
        self.learned += self.dt
        self.counters['steps'] += 1
        return x_hat

    @property
    def can_save(self) -> bool:
        return self.identifier.averaging and self.identifier.t_avg > 0

    def model(self, metadata: dict | None = None) -> ConstantModel:
        if not self.can_save:
            raise RuntimeError(f'no averaged weights yet: averaging starts after {self.average_after:g} s of '
                               f'learning ({self.learned:.1f} s so far)')
        meta = {'training': self.config.as_metadata(), 'online': True, 'learned_seconds': self.learned,
                'averaged_seconds': self.identifier.t_avg, **self.counters, **(metadata or {})}
        return ConstantModel.from_identifier(self.identifier, self.basis, meta)
