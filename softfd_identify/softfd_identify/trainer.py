"""Offline deterministic learning: training series -> constant RBF model (paper Section IV, eqs. 15-18, 16).

`Trainer.fit` runs the identifier over the training series for several
passes (deterministic learning needs the NN input to be recurrent; repeating
a recorded run whose input is periodic makes it so, [15]), fed either the
reduced state x_r (state feedback, eq. 15) or the high-gain observer's
estimate x_check of it from y (output feedback, eqs. 17-18). The constant
weights W1_bar, W2_bar of eq. (16) are the time averages over the last
``average_passes`` passes (the window [t1, t2] after the transient; the
paper: 1100-1200 s). At the start of every series the observer and x_hat
restart from the data (the weights carry over).

The result keeps what Figs. 5 and 6 of the paper show: x_hat against x (the
NN input) over the last pass, x_check against x_r when x_r is known, and the
weight norms over training time, plus the identification error per pass.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from softfd_identify.coverage import Coverage
from softfd_identify.identifier import HighGainObserver, IdentifierParams, RBFIdentifier
from softfd_identify.model import ConstantModel
from softfd_identify.rbf_lattice import LatticeSpec, RBFLattice
from softfd_identify.training_data import Series, skip_start

FEEDBACK = ('output', 'state')


@dataclass(frozen=True)
class TrainConfig:
    """Training parameters: the paper's (Section IV-D2) but for the identifier's affine part and Gamma
    (`IdentifierParams`; ``identifier=IdentifierParams.paper()`` for the paper's case)."""

    passes: int = 20
    average_passes: int = 2
    skip: float = 0.0                 # s dropped at the start of every series (start-up transient)
    feedback: str = 'output'          # output: eqs. 17-18 on y; state: eq. 15 on x_r
    observer_gain: float = 20.0       # K_h = -gain C_r^-1
    lattice: LatticeSpec = LatticeSpec()
    identifier: IdentifierParams = IdentifierParams()
    norm_every: float = 1.0           # s of training time between weight-norm samples

    def __post_init__(self):
        if self.feedback not in FEEDBACK:
            raise ValueError(f'feedback must be one of {FEEDBACK}, got {self.feedback!r}')
        if not (self.passes >= 1 and 1 <= self.average_passes <= self.passes):
            raise ValueError(f'need passes >= 1 and 1 <= average_passes <= passes, got {self.passes}, '
                             f'{self.average_passes}')
        if not (self.skip >= 0 and self.observer_gain > 0 and self.norm_every > 0):
            raise ValueError('skip must be >= 0, observer_gain and norm_every > 0')

    def as_metadata(self) -> dict:
        return asdict(self)


@dataclass
class TrainHistory:
    """What the figures show. Last pass: t (k,), x (k, r) NN input, x_hat (k, r), x_r (k, r) or None;
    norms: t_norm (j,), W1_norm (j,), W2_norm (j,) over all passes; pass_error (passes, r) mean |x_hat - x|."""

    t: list = field(default_factory=list)
    x: list = field(default_factory=list)
    x_hat: list = field(default_factory=list)
    x_r: list = field(default_factory=list)
    t_norm: list = field(default_factory=list)
    W1_norm: list = field(default_factory=list)
    W2_norm: list = field(default_factory=list)
    pass_error: list = field(default_factory=list)

    def arrays(self) -> dict:
        out = {name: np.asarray(value) for name, value in self.__dict__.items() if name != 'x_r'}
        out['x_r'] = np.asarray(self.x_r) if self.x_r and self.x_r[0] is not None else None
        return out


class Trainer:
    """Deterministic learning over recorded series, sklearn style: ``Trainer(basis, config).fit(series)``.

    Parameters
    ----------
    basis : the `PODBasis` (C_r, y_ref and the lattice normalisation of x_r).
    config : `TrainConfig`.
    threads : threads of the identifier (`RBFIdentifier`; default 1, 0: every core).
    """

    CHUNK = 2000                               # steps per identifier call (the progress granularity)

    def __init__(self, basis, config: TrainConfig = TrainConfig(), threads: int = 1):
        if config.lattice.dim != basis.r:
            raise ValueError(f'lattice dimension {config.lattice.dim} != basis r = {basis.r}')
        self.basis, self.config, self.threads = basis, config, threads
        self.identifier = None
        self.series, self.recorded, self.inputs = [], [], []
        self.history = TrainHistory()

    def total_steps(self, series: list[Series]) -> int:
        return self.config.passes * sum(len(s.t) for s in skip_start(series, self.config.skip))

    def fit(self, series: list[Series], progress=None) -> 'Trainer':
        """Train on ``series`` (each with u (s, m) and y (s, p), and x_r for state feedback); ``progress``:
        a bar (`tqdm`) told ``update(n)`` per chunk of n steps, or None."""
        cfg, basis = self.config, self.basis
        self.recorded = list(series)           # as recorded, from each record's start (the coverage's predictor)
        series = skip_start(series, cfg.skip)
        self._check(series)
        self.series = series                   # what was trained on, after the skip
        m = series[0].u.shape[1]
        ident = RBFIdentifier(RBFLattice(cfg.lattice), m, cfg.identifier, basis.to_lattice, self.threads)
        self.identifier, self.history = ident, TrainHistory()
        self.inputs = inputs = [self.nn_input(s) for s in series]      # the NN input along each series
        dt, done, next_norm = cfg.identifier.dt, 0, 0.0
        for p in range(cfg.passes):
            if p == cfg.passes - cfg.average_passes:
                ident.start_averaging()
            error, count = np.zeros(basis.r), 0
            for s, x_in in zip(series, inputs):
                ident.reset(x_in[0])
                for k in range(0, len(s.t), self.CHUNK):
                    x_hat, norms = ident.run(x_in[k:k + self.CHUNK], s.u[k:k + self.CHUNK])
                    error += np.abs(x_hat - x_in[k:k + self.CHUNK]).sum(axis=0)
                    next_norm = self._record_norms(dt * (done + 1 + np.arange(len(x_hat))), norms, next_norm)
                    if p == cfg.passes - 1:
                        self._record_last_pass(s, k, x_in, x_hat)
                    done += len(x_hat)
                    if progress is not None:
                        progress.update(len(x_hat))
                count += len(s.t)
            self.history.pass_error.append(error / count)
        return self

    def _check(self, series: list[Series]) -> None:
        if not series:
            raise ValueError(f'no training data (after skipping the first {self.config.skip:g} s of each record)')
        p = self.basis.C_r.shape[0]
        for s in series:
            if s.y.shape[1] != p:
                raise ValueError(f'{s.source}: y has {s.y.shape[1]} outputs, the basis C_r {p}')
            if self.config.feedback == 'state' and (s.x_r is None or s.x_r.shape[1] != self.basis.r):
                raise ValueError(f'{s.source}: state feedback needs x_r of size {self.basis.r} (reduced_state)')
            spacing = np.diff(s.t)
            if not np.allclose(spacing, self.config.identifier.dt, rtol=1e-3, atol=1e-9):
                raise ValueError(f'{s.source}: samples must be {self.config.identifier.dt} s apart '
                                 f'(resample first); got {spacing.min():g}..{spacing.max():g} s')

    def nn_input(self, s: Series) -> np.ndarray:
        """x_r (state feedback) or x_check of eq. (17) along the series (output feedback)."""
        if self.config.feedback == 'state':
            return s.x_r
        observer = HighGainObserver(self.basis.C_r, self.basis.y_ref, self.config.observer_gain,
                                    self.config.identifier.dt)
        return np.array([observer.step(yk) for yk in s.y])

    def _record_last_pass(self, s: Series, k: int, x, x_hat) -> None:
        """Samples k .. k + len(x_hat) of series s."""
        h, part = self.history, slice(k, k + len(x_hat))
        h.t.extend(s.t[part])
        h.x.extend(x[part])
        h.x_hat.extend(x_hat)
        h.x_r.extend([None] * len(x_hat) if s.x_r is None else s.x_r[part])

    def _record_norms(self, t: np.ndarray, norms: np.ndarray, next_norm: float) -> float:
        """Weight norms (|W1|, |W2| after each step at training times t) every norm_every s; returns
        the time of the next sample."""
        h = self.history
        k = int(np.searchsorted(t, next_norm))
        while k < len(t):
            h.t_norm.append(t[k])
            h.W1_norm.append(norms[k, 0])
            h.W2_norm.append(norms[k, 1])
            next_norm += self.config.norm_every
            k = max(k + 1, int(np.searchsorted(t, next_norm)))
        return next_norm

    def model(self, metadata: dict | None = None, coverage: bool = True, air=None) -> ConstantModel:
        """The constant model of eq. (16) from the averaging window, with its coverage (`Coverage.fit`: the
        nodes the training excited, the command-driven state predictor and the command histories, with the
        chambers' ``air`` estimate (`softfd_identify.air_estimate.AirEstimate`) if given; ValueError if the
        series are too short for the predictor) unless ``coverage`` is false (a bank's fault models: the
        isolator compares them where the healthy model judges)."""
        if self.identifier is None:
            raise RuntimeError('fit() first')
        meta = {'training': self.config.as_metadata(),
                'final_pass_error': np.asarray(self.history.pass_error[-1]).tolist(), **(metadata or {})}
        model = ConstantModel.from_identifier(self.identifier, self.basis, meta)
        if coverage:
            model.coverage = Coverage.fit(self, air)
        return model
