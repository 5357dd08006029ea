"""Fault isolation by a bank of learned models (issue #16): which fault mode, on which segment.

Deterministic learning learns a fault mode's dynamics as it learns the healthy one (paper Section IV
on a run with the fault active). The bank holds one constant model of eq. (16) per mode j: healthy,
tube blocked on segment 0/1/2, segment stuck on 0/1/2, supply overvoltage (`softfd_identify.model_bank`).
One FD observer of eq. (19) per model runs beside the detector's on the same y and u (the detector
steps them with its own observer's arguments: the same commands by stamp, the same gap bridging and
restarts), each with its L1 residual of Section V-B over ``window`` s. Model j's **score** is the
detector's own test applied to it: its largest residual over the detection thresholds,

    s_j(t) = max_i ||ybar_j,i - y_i||_1 (t) / rho_i,

so a model that explains the data as well as the healthy model explains healthy data scores below 1
(the healthy model on healthy data stays below 1 at the thresholds' false-alarm rate), and the healthy
model scores above 1 at t_d by definition.

**Decision rule** (docs/fault_detection.md section 8 says why these values), from the detection t_d on:

- at each sample, j* = argmin s_j and j2 the runner-up; j* *leads* when s_j* * ``margin`` <= s_j2 and
  s_j* <= ``accept``;
- the answer is j* as soon as the same j* has led without a break for ``hold`` s (not before t_d);
- if nothing has held by t_d + ``deadline``, the answer is *unknown*; also unknown if the mode that holds
  is the healthy model (the data no longer look faulty: a transient, or a fault the bank does not know
  that has passed), or if the bank's observers diverged.

The bank's observers run from the start (their windows are full at t_d, so a fault that began before t_d
is judged on the data since its onset). Cost: one model evaluation per bank entry per sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softfd_identify.fd_observer import FDObserver
from softfd_monitor.l1_window import SlidingL1Norm

HEALTHY = ('none', None)


@dataclass(frozen=True)
class IsolatorConfig:
    """The decision's parameters (s, and dimensionless ratios of scores)."""

    window: float = 1.0        # s: each model's L1 residual window
    margin: float = 1.5        # the leader's score x margin must stay below the runner-up's
    accept: float = 1.0        # the leader's score at most this (in thresholds): else no model explains y
    hold: float = 0.5          # s the same mode must lead before it is the answer
    deadline: float = 3.0      # s after t_d: unknown if nothing has held

    def validate(self) -> None:
        for name in ('window', 'accept', 'deadline'):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f'isolation {name}: must be > 0, got {getattr(self, name)}')
        if not (np.isfinite(self.margin) and self.margin >= 1):
            raise ValueError(f'isolation margin: must be >= 1, got {self.margin}')
        if not (np.isfinite(self.hold) and 0 <= self.hold < self.deadline):
            raise ValueError(f'isolation hold: must be in [0, deadline), got {self.hold}')


@dataclass
class Diagnosis:
    """The isolation's answer for one alarm: ``mode`` (type name, segment) or None (unknown), the time of
    the answer ``at`` (s, the stamp of the sample that decided), the scores of every mode then, and the
    runner-up's score over the winner's (the confidence: >= margin when answered)."""

    alarm_id: int
    mode: tuple | None
    at: float
    t_d: float
    scores: np.ndarray
    ratio: float
    reason: str

    @property
    def message(self) -> str:
        if self.mode is None:
            return f'fault not isolated ({self.reason}), {self.at - self.t_d:.2f} s after detection'
        kind, segment = self.mode
        where = '' if segment is None else f' on segment {segment}'
        return (f'isolated: {kind}{where}, {self.at - self.t_d:.2f} s after detection '
                f'(runner-up / best score {self.ratio:.2f})')


class FaultIsolator:
    """The bank's observers and residuals, and the decision rule above.

    Parameters
    ----------
    bank : sequence of (mode, model): mode = (type name, segment or None), one of them `HEALTHY`; the
        models must share the detector's POD basis (C_r, y_ref).
    thresholds : (p,) the detector's rho_i (m, m/s).
    observer_gain : the detector's FD observer gain (1/s).
    """

    def __init__(self, bank, thresholds, observer_gain: float, config: IsolatorConfig = IsolatorConfig()):
        config.validate()
        self.modes = [tuple(mode) for mode, _ in bank]
        if len(set(self.modes)) != len(self.modes) or HEALTHY not in self.modes or len(self.modes) < 2:
            raise ValueError(f'the bank needs distinct modes, the healthy one among them: {self.modes}')
        self.config = config
        self.thresholds = np.asarray(thresholds, float)
        self.observers = [FDObserver(model, observer_gain) for _, model in bank]
        self.windows = [SlidingL1Norm(config.window, len(self.thresholds)) for _ in bank]
        self.scores = np.full(len(bank), np.inf)
        self.diverged = 0                   # observer restarts after a non-finite state
        self._alarm = None                  # (alarm_id, t_d) being isolated
        self._lead = None                   # (index, since)
        self.diagnoses: list[Diagnosis] = []

    # --- driven by the detector, with its own observer's arguments -----------------------------------
    def reset(self, y: np.ndarray) -> None:
        for observer, window in zip(self.observers, self.windows):
            observer.reset(y)
            window.reset()

    def step(self, y0: np.ndarray, u: np.ndarray, dt: float, feedback_for: float) -> None:
        for observer, window in zip(self.observers, self.windows):
            observer.step(y0, u, dt, feedback_for)
            if not np.all(np.isfinite(observer.x_bar)):       # a fault model far outside its data
                self.diverged += 1
                observer.reset(y0)
                window.reset()

    def update(self, t: float, y: np.ndarray, gap: bool) -> np.ndarray:
        """The scores s_j at t (after `step`), and the decision for an alarm being isolated."""
        for k, (observer, window) in enumerate(zip(self.observers, self.windows)):
            self.scores[k] = np.max(window.update(t, observer.y_bar - y, gap=gap) / self.thresholds)
        if self._alarm is not None:
            self._decide(t)
        return self.scores

    # --- the decision --------------------------------------------------------------------------------
    def start(self, alarm_id: int, t_d: float) -> None:
        """An alarm at t_d: decide from this sample on (`update` was called for it already)."""
        self._alarm, self._lead = (alarm_id, t_d), None
        self._decide(t_d)

    def _decide(self, t: float) -> None:
        alarm_id, t_d = self._alarm
        c = self.config
        order = np.argsort(self.scores)
        best, second = self.scores[order[0]], self.scores[order[1]]
        ratio = float(second / best) if best > 0 else np.inf
        leads = np.isfinite(best) and best * c.margin <= second and best <= c.accept
        if not leads:
            self._lead = None
        elif self._lead is None or self._lead[0] != order[0]:
            self._lead = (int(order[0]), t)
        if self._lead is not None and t - self._lead[1] >= c.hold - 1e-9:
            mode = self.modes[self._lead[0]]
            if mode == HEALTHY:
                self._answer(None, t, ratio, 'the healthy model explains the data best')
            else:
                self._answer(mode, t, ratio, 'held')
        elif t - t_d >= c.deadline - 1e-9:
            why = 'no mode led by the margin' if np.isfinite(best) else 'the bank diverged'
            self._answer(None, t, ratio, f'{why} within {c.deadline:g} s')

    def _answer(self, mode, t: float, ratio: float, reason: str) -> None:
        alarm_id, t_d = self._alarm
        self.diagnoses.append(Diagnosis(alarm_id, mode, t, t_d, self.scores.copy(), ratio, reason))
        self._alarm, self._lead = None, None

    def cancel(self) -> None:
        """The alarm was re-armed before an answer: no diagnosis for it."""
        self._alarm, self._lead = None, None

    @property
    def deciding(self) -> bool:
        return self._alarm is not None
