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

**Decision rule** (docs/fault_detection.md section 8 says why these values), from the detection t_d on,
at each sample, with j* = argmin s_j:

- its *type leads* when s_j* * ``margin`` <= every score of another type and s_j* <= ``accept``; its
  *segment leads* when, besides, s_j* * ``margin`` <= the scores of its type on the other segments; a
  type that has led without a break for ``hold`` s is the *held type* until another type has;
- the answer is j* (type and segment) as soon as its segment has led without a break for ``hold`` s,
  unless j* is the healthy model (healthy data leading for a while after t_d do not end the decision:
  a fault that shows intermittently, e.g. a blocked tube while its pump idles, shows again);
- at t_d + ``deadline``, by the held type: none, or the healthy model's (the data no longer look faulty:
  a transient, or a fault the bank does not hold that has passed), unknown; a type without segments
  (the supply), that type; else the type alone (segment unknown). Unknown too if the bank's observers
  diverged.

(The type alone matters: a segment held by a hand or an obstacle holds the cap all three segments are
bonded to, so which one is held shows little in the tip's motion; the operator still learns "look for an
obstacle".)

**Chamber pressures**, where the actuators report them (`pressure`; ``ActuatorState.pressure_known``): a
stuck segment's segment is then not the bank's but `held_segment`'s (the chamber that no longer moves the
tip, over the data from t_d to the last sample at which the stuck type led: a segment released before the
deadline is not judged on the free columns' motion), answered at t_d + ``deadline`` when the stuck type is
the held type; the type alone if that test does not tell. Without pressures (the prototype) nothing changes.

The bank's observers run from the start (their windows are full at t_d, so a fault that began before t_d
is judged on the data since its onset). Cost: one model evaluation per bank entry per sample.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from softfd_identify.fd_observer import FDObserver
from softfd_identify.model_bank import HEALTHY, SEGMENTED
from softfd_monitor.held_segment import held_segment
from softfd_monitor.l1_window import SlidingL1Norm
from softfd_sim.faults import FaultType

#: the type whose segment the chamber pressures tell (`held_segment`), when the actuators report them
STUCK = FaultType.SEGMENT_STUCK.name.lower()


@dataclass(frozen=True)
class IsolatorConfig:
    """The decision's parameters (s, and dimensionless ratios of scores)."""

    window: float = 1.0        # s: each model's L1 residual window
    margin: float = 1.5        # the leader's score x margin must stay below the runner-up's
    accept: float = 3.0        # the leader's score at most this (in thresholds): else no model explains y
    hold: float = 0.5          # s the same mode must lead before it is the answer
    deadline: float = 3.0      # s after t_d: unknown if nothing has held
    pressure_margin: float = 1.2    # held_segment: the second smallest pressure-to-tip gain over the smallest
    pressure_swing: float = 2000.0  # Pa: held_segment's least swing of every chamber's pressure

    def validate(self) -> None:
        if not (np.isfinite(self.pressure_margin) and self.pressure_margin >= 1):
            raise ValueError(f'isolation pressure_margin: must be >= 1, got {self.pressure_margin}')
        for name in ('window', 'accept', 'deadline', 'pressure_swing'):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f'isolation {name}: must be > 0, got {getattr(self, name)}')
        if not (np.isfinite(self.margin) and self.margin >= 1):
            raise ValueError(f'isolation margin: must be >= 1, got {self.margin}')
        if not (np.isfinite(self.hold) and 0 <= self.hold < self.deadline):
            raise ValueError(f'isolation hold: must be in [0, deadline), got {self.hold}')


@dataclass
class Diagnosis:
    """The isolation's answer for one alarm: ``mode`` (type name, segment) or None (unknown); segment None
    for a tube or a stuck segment means the type was isolated and the segment not (for the supply: every
    segment). ``at`` (s): the stamp of the sample that decided; the scores of every mode then, and the
    runner-up's score over the winner's (the runner-up of another type when the segment was not told; the
    confidence: >= margin when answered); ``evidence`` what told the segment: 'bank', or 'chamber_pressure'
    (then ``ratio`` is `held_segment`'s gain ratio)."""

    alarm_id: int
    mode: tuple | None
    at: float
    t_d: float
    scores: np.ndarray
    ratio: float
    reason: str
    evidence: str = 'bank'

    @property
    def message(self) -> str:
        if self.mode is None:
            return f'fault not isolated ({self.reason}), {self.at - self.t_d:.2f} s after detection'
        kind, segment = self.mode
        where = f' on segment {segment}' if segment is not None else \
            f' (its segment not told apart: {self.reason})' if kind in SEGMENTED else ''
        why = (f'from the chamber pressures: its chamber moves the tip least, gain ratio {self.ratio:.2f}'
               if self.evidence == 'chamber_pressure' else f'runner-up / best score {self.ratio:.2f}')
        return f'isolated: {kind}{where}, {self.at - self.t_d:.2f} s after detection ({why})'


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
        self._lead = None                   # (type, since): the type leading by the margin
        self._segment_lead = None           # (index, since): the mode leading its own type's too
        self._held_type = None              # (type, ratio, t): the type that last led for `hold` s, until t
        self._pressures: deque = deque()    # (t, p (3,) Pa) reported, the last `deadline` s (all while deciding)
        self._tip: list = []                # (t, tip position (3,) m) since t_d while deciding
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
            self._tip.append((t, np.asarray(y[:3], float)))
            self._decide(t)
        return self.scores

    def pressure(self, t: float, p: np.ndarray) -> None:
        """Chamber gauge pressures p (3,) Pa stamped t (s), from the actuators (the caller checks them)."""
        self._pressures.append((t, np.asarray(p, float)))
        if self._alarm is None:                   # keep what a decision starting now could use
            while self._pressures and self._pressures[0][0] < t - self.config.deadline:
                self._pressures.popleft()

    # --- the decision --------------------------------------------------------------------------------
    def start(self, alarm_id: int, t_d: float) -> None:
        """An alarm at t_d: decide from this sample on (`update` was called for it already)."""
        self._alarm, self._lead, self._segment_lead, self._held_type = (alarm_id, t_d), None, None, None
        self._tip = []
        self._decide(t_d)

    def _decide(self, t: float) -> None:
        alarm_id, t_d = self._alarm
        c, s = self.config, self.scores
        j = int(np.argmin(s))
        kind = self.modes[j][0]
        family = [k for k, m in enumerate(self.modes) if m[0] == kind]
        best = s[j]
        others = np.delete(s, family)                        # every mode of another type
        rivals = s[[k for k in family if k != j]]            # the same type on another segment
        kind_ratio = float(others.min() / best) if best > 0 else np.inf
        kind_leads = bool(np.isfinite(best) and best * c.margin <= others.min() and best <= c.accept)
        segment_leads = kind_leads and (not len(rivals) or best * c.margin <= rivals.min())
        self._lead = self._held(self._lead, kind if kind_leads else None, t)
        self._segment_lead = self._held(self._segment_lead, j if segment_leads else None, t)
        has_held = lambda lead: lead is not None and t - lead[1] >= c.hold - 1e-9   # noqa: E731
        if has_held(self._lead):
            self._held_type = (kind, kind_ratio, t)
        segment_held = has_held(self._segment_lead)
        held_kind, held_ratio, held_until = self._held_type or (None, kind_ratio, t)
        by_pressure = bool(self._pressures) and self._pressures[-1][0] >= t_d
        if segment_held and self.modes[j] != HEALTHY and not (kind == STUCK and by_pressure):
            ratio = float(np.partition(s, 1)[1] / best) if best > 0 else np.inf
            self._answer(self.modes[j], t, ratio, 'held')
        elif t - t_d < c.deadline - 1e-9:
            return
        elif held_kind == HEALTHY[0]:
            self._answer(None, t, held_ratio, 'the healthy model explains the data best')
        elif held_kind == STUCK and by_pressure:
            # the data while the stuck type led (a segment released before the deadline: the free columns'
            # motion after the release is not the held segment's); held_segment uses the tip samples within
            # the pressures' stamps, so bounding the pressures bounds both
            pressures = [(tp, p) for tp, p in self._pressures if tp <= held_until]
            held = held_segment([tt for tt, _ in self._tip], np.array([y for _, y in self._tip]),
                                [tp for tp, _ in pressures], np.array([p for _, p in pressures]),
                                c.pressure_margin, c.pressure_swing)
            if held.segment is None:
                self._answer((STUCK, None), t, held_ratio, f'the chamber pressures did not tell: {held.reason}')
            else:
                self._answer((STUCK, held.segment), t, held.ratio, held.reason, 'chamber_pressure')
        elif held_kind is not None:
            self._answer((held_kind, None), t, held_ratio, 'the models of its segments explain the data alike'
                         if held_kind in SEGMENTED else 'held')
        else:
            why = 'no mode led by the margin' if np.isfinite(best) else 'the bank diverged'
            self._answer(None, t, kind_ratio, f'{why} within {c.deadline:g} s')

    @staticmethod
    def _held(lead, key, t):
        """(key, since): the lead kept while the same key leads, restarted when another does, None if none."""
        if key is None:
            return None
        return lead if lead is not None and lead[0] == key else (key, t)

    def _answer(self, mode, t: float, ratio: float, reason: str, evidence: str = 'bank') -> None:
        alarm_id, t_d = self._alarm
        self.diagnoses.append(Diagnosis(alarm_id, mode, t, t_d, self.scores.copy(), ratio, reason, evidence))
        self.cancel()

    def cancel(self) -> None:
        """The alarm was re-armed before an answer: no diagnosis for it."""
        self._alarm, self._lead, self._segment_lead, self._held_type, self._tip = None, None, None, None, []

    @property
    def deciding(self) -> bool:
        return self._alarm is not None
