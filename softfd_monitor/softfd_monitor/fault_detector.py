"""Fault detection and decision (paper Section V): FD observer, L1 residuals, thresholds, latched alarms.

Per `end_effector` sample y(t_k) (the measured output):

1. the FD observer of eq. (19) (`softfd_identify.fd_observer`) is advanced
   from t_{k-1} to t_k on y(t_{k-1}) and the commands in force by stamp
   (`command_history`: a zero-order hold of the stamped `actuator_cmd`s),
   and y_bar(t_k) = y_ref + C_r x_bar;
2. the FD signal ||y_bar_i - y_i||_1 over the window T (`l1_window`), from
   the measured samples only (a gap's span counts 0);
3. the decision: once monitoring, the first sample whose FD signal exceeds
   its threshold rho_bar_i on any channel i gives the detection time t_d =
   its stamp, and the fault is latched until `rearm`.

The live node and the offline replay (`run`, used by calibration) are this
one object and give the same residuals: live, `submit` holds a sample until
the commands up to its stamp are known (a command stamped at or after it has
come, or ``command_wait`` s of newer samples have: commands may be
sporadic), since the executor may take a sample before older commands
still queued on the other topic; `run` processes in stamp order.

Gaps (`stream_gaps` finds them from the stamps' nominal period): the last
measurement feeds the observer back for at most 1.5 nominal periods after
its stamp; beyond that, up to ``max_bridge`` s, the observer runs on the
model and the commands alone (eq. 19 without output injection) and feedback
resumes with the next sample, with no restart and no new warm-up. A longer
gap restarts the observer from the measurement with ``resume_warmup``.

Where the model can judge (`softfd_identify.coverage`, a model file of version 3; docs/fault_detection.md
section 9): beside the observer, the command-driven state predictor runs on the same commands, and a
sample is judged only when, for the last window T (the window then holds no residual from outside the
trained region), the model's coverage at the predicted state has been at least ``min_coverage`` and the
command history (the lagged commands and the chambers' air the pump law gives from them) within
``max_command_distance`` of one the training saw (the reduced state hides the chambers' pressures). The prediction comes from the commands alone, which no
fault of the plant changes: a blocked tube or a stuck segment that drives the trunk out of its usual
region is judged as long as the commands are those of a trained task, so a fault cannot hide behind
UNTRAINED. A model without coverage judges everywhere.

Task patterns (`softfd_identify.task_patterns`: one model per task of a lab's repertoire, on one POD basis):
the pattern in force is recalled from the same command history (the nearest training within
``max_command_distance``, kept while within it), and its model, coverage and thresholds judge. The observer
runs on the pattern in force (on the first pattern's until one is recalled) and at a change of pattern keeps its
state (one basis) and runs on the new model. After a change the new pattern judges from ``pattern_settle`` s
later (the time between is not judged): the commands are the new task's at once, but the chambers' air still
holds the previous task's and the trunk reaches the task's orbit only as it drains (docs/fault_detection.md
section 10). The first pattern recalled judges at once (the warm-up covers its start). No pattern within reach:
UNTRAINED, as outside a model's coverage.

States (softfd_msgs/FaultStatus): WARMUP for ``warmup`` s after the start
(``resume_warmup`` s after a restart or a re-arm): the observer converges and
the window fills, residuals computed, no decision; MONITORING; UNTRAINED: the
commands drive the trunk where the model was not trained, residuals
computed, no decision; FAULT (latched); STALE when no valid sample arrived
for ``stale_timeout`` s: no decision until data resumes (a dropout is never
an alarm). The time after the warm-up is counted as judged or not judged
(`Counters`). Non-finite samples, stamps out of order and bad commands are
rejected and counted, and change nothing.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from softfd_identify.coverage import lag_features
from softfd_identify.fd_observer import FDObserver
from softfd_identify.task_patterns import TaskPatterns
from softfd_monitor.command_history import CommandHistory
from softfd_monitor.l1_window import SlidingL1Norm
from softfd_monitor.stream_gaps import StreamGaps

if TYPE_CHECKING:
    from softfd_identify.training_data import Samples

WARMUP, MONITORING, FAULT, STALE, UNTRAINED = 0, 1, 2, 3, 4
STATE_NAMES = {WARMUP: 'warm-up', MONITORING: 'monitoring', FAULT: 'fault', STALE: 'stale',
               UNTRAINED: 'untrained'}


@dataclass(frozen=True)
class DetectorConfig:
    """The decision's parameters (SI units); `validate` names any that is wrong."""

    thresholds: tuple = (np.inf,) * 6      # rho_bar_i, m and m/s (task patterns: 6 per pattern, in their order)
    window_length: float = 1.5             # T, s (the paper: 1.5 s)
    observer_gain: float = 8.0             # K_y = -gain C_r^-1, 1/s (the paper: 2; why 8: docs/fault_detection.md)
    warmup: float = 10.0                   # s after start: observer transient + window fill + robot start-up
    resume_warmup: float = 3.0             # s after a restart (a gap longer than max_bridge) or a re-arm
    stale_timeout: float = 0.2             # s without a valid sample -> STALE
    command_wait: float = 0.1              # s of newer samples a sample waits at most for its commands (live)
    max_bridge: float = 0.5                # s: a longer gap restarts the observer, a shorter one is bridged
                                           # (why 0.5: docs/fault_detection.md)
    min_coverage: float = 0.5              # the model's coverage c at the commanded state needed to judge
                                           # (softfd_identify.coverage; docs/fault_detection.md section 9)
    max_command_distance: float = 0.05     # the command history's distance to the training's, at most (coverage)
    pattern_settle: float = 10.0           # s after a change of task pattern before it judges

    def validate(self, p: int = 6, patterns: int = 1) -> None:
        th = np.asarray(self.thresholds, float)
        if th.shape != (p * patterns,) or np.any(np.isnan(th)) or np.any(th <= 0):
            each = f' ({p} per task pattern, {patterns} patterns)' if patterns > 1 else ''
            raise ValueError(f'thresholds: need {p * patterns} numbers > 0{each} (inf: channel not used), got '
                             f'{list(self.thresholds)}')
        for name in ('window_length', 'observer_gain', 'stale_timeout'):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f'{name}: must be > 0, got {getattr(self, name)}')
        for name in ('warmup', 'resume_warmup', 'max_bridge', 'command_wait', 'pattern_settle'):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f'{name}: must be >= 0 s, got {getattr(self, name)}')
        if not 0 <= self.min_coverage <= 1:
            raise ValueError(f'min_coverage: must lie in [0, 1], got {self.min_coverage}')
        if not self.max_command_distance > 0:
            raise ValueError(f'max_command_distance: must be > 0, got {self.max_command_distance}')


@dataclass
class Status:
    """The result of one sample (the content of a FaultStatus message)."""

    t: float
    state: int
    y: np.ndarray
    y_bar: np.ndarray
    residual: np.ndarray
    exceeded: np.ndarray
    pattern: str = ''          # the task pattern in force ('' for one model, or when none is)


@dataclass
class Alarm:
    """One detection: t_d, the channels over threshold, residuals and thresholds at t_d."""

    alarm_id: int
    t_d: float
    channels: list
    residual: np.ndarray
    threshold: np.ndarray
    pattern: str = ''          # the task pattern that judged ('' for one model)

    @property
    def message(self) -> str:
        ratios = ', '.join(f'{self.residual[i] / self.threshold[i]:.2f}' for i in self.channels)
        names = ', '.join(f'y{i + 1}' for i in self.channels)
        task = f', task {self.pattern}' if self.pattern else ''
        return f'fault detected at t = {self.t_d:.3f} s on {names} (residual/threshold {ratios}{task})'


@dataclass
class Counters:
    samples: int = 0
    rejected_samples: int = 0
    rejected_commands: int = 0
    rejected_pressures: int = 0
    bridged: int = 0          # gaps bridged by the model
    restarts: int = 0         # gaps longer than max_bridge: observer restarted
    judged_time: float = 0.0  # s after the warm-up in which decisions were made (MONITORING or FAULT)
    untrained_time: float = 0.0   # s after the warm-up not judged: the commands outside the model's coverage
    pattern_changes: int = 0      # task patterns: changes of the pattern in force

    @property
    def judged_share(self) -> float | None:
        """The share of the time after the warm-up that was judged (None before any)."""
        total = self.judged_time + self.untrained_time
        return self.judged_time / total if total > 0 else None


class FaultDetector:
    """Eq. (19) + L1 residuals + thresholds on a `ConstantModel` (its C_r, y_ref, W1_bar, W2_bar)."""

    RECENT = 60.0                              # s of judged / untrained spans kept for `untrained_share`

    def __init__(self, model, config: DetectorConfig = DetectorConfig(), isolator=None):
        """``model``: a `ConstantModel`, or `TaskPatterns` (module docstring; ``config.thresholds`` then holds p per
        pattern). ``isolator``: a `softfd_monitor.fault_isolator.FaultIsolator` whose bank observers this steps
        beside its own (the same arguments) and which isolates each alarm; None: detection only."""
        self.patterns = model if isinstance(model, TaskPatterns) else None
        models = model.models if self.patterns is not None else [model]
        if self.patterns is not None and isolator is not None:
            raise ValueError('a bank isolates the alarms of one model, not of task patterns')
        p = models[0].C_r.shape[0]
        config.validate(p, len(models))
        self.config = config
        self._thresholds = np.asarray(config.thresholds, float).reshape(len(models), p)
        self._observers = [FDObserver(m, config.observer_gain) for m in models]
        self._coverages = [getattr(m, 'coverage', None) for m in models]
        self.active = 0                        # the pattern whose model the observer runs (0: the one model)
        self.recalled = None if self.patterns is not None else 0   # the pattern in force (None: none)
        self.model, self.observer, self.thresholds = models[0], self._observers[0], self._thresholds[0]
        self.window = SlidingL1Norm(config.window_length, p)
        self.counters = Counters()
        self.gaps = StreamGaps()               # gaps and samples lost, from the stamps
        self.commands = CommandHistory(models[0].m)
        self.alarms: list[Alarm] = []
        self.isolator = isolator
        self.state = WARMUP
        self._last = None                      # (t, y) of the last accepted sample
        self._last_arrival = None
        self._decide_from = None               # stamp from which decisions are made
        self._warmup_next = config.warmup
        self._pending: deque = deque()         # (t, y, arrival) submitted, waiting for their commands
        self._last_pressure = -np.inf          # stamp of the last chamber pressures accepted
        self.predictor = self._coverages[0].predictor() if self._coverages[0] is not None else None
        self.covered = self.predictor is None  # the commanded state and command history are in the coverage
        self._covered_since = -np.inf if self.predictor is None else None
        self._pattern_from = -np.inf           # the pattern in force judges a window after this stamp
        self._first_recall = None              # stamp of the first pattern recalled
        self._recent: deque = deque()          # (t, span, untrained) of the samples of the last RECENT s

    @property
    def coverage(self):
        """The coverage of the pattern in force (of the one model; None: it judges everywhere)."""
        return self._coverages[self.active]

    @property
    def pattern(self) -> str:
        """The name of the task pattern in force ('' for one model, or when none is)."""
        if self.patterns is None or self.recalled is None:
            return ''
        return self.patterns.names[self.recalled]

    def command(self, t: float, u) -> str | None:
        """Actuator command u (m,) stamped t (s), in force from t; None, or why it was rejected (counted)."""
        problem = self.commands.add(t, u)
        if problem:
            self.counters.rejected_commands += 1
        return problem

    def pressure(self, t: float, p) -> str | None:
        """Chamber gauge pressures p (3,) Pa stamped t (s), where the actuators report them: to the isolator (the
        segment of a stuck segment, `fault_isolator`); None, or why they were rejected (counted)."""
        p = np.asarray(p, float)
        if p.shape != (self.commands.m,) or not np.all(np.isfinite(p)) or not np.isfinite(t):
            self.counters.rejected_pressures += 1
            return f'pressures must be {self.model.m} finite values with a finite stamp'
        if t <= self._last_pressure:
            self.counters.rejected_pressures += 1
            return f'stamped {t:.3f} s, not after the last pressures ({self._last_pressure:.3f} s)'
        self._last_pressure = t
        if self.isolator is not None:
            self.isolator.pressure(t, p)
        return None

    def sample(self, t: float, y, arrival: float | None = None) -> Status | None:
        """Process one measurement y (p,) stamped t (s), received at ``arrival`` (s on the clock
        `check_stale` is given; default t); None if rejected (non-finite, out of order)."""
        y = np.asarray(y, float)
        if y.shape != self.thresholds.shape or not np.all(np.isfinite(y)) or not np.isfinite(t) or (
                self._last is not None and t <= self._last[0]):
            self.counters.rejected_samples += 1
            return None
        self.counters.samples += 1
        gap = self.gaps.add(t)
        previous = None if self._last is None else self._last[0]
        if self._last is None or t - self._last[0] > self.config.max_bridge:
            if self._last is not None:
                self.counters.restarts += 1
                self._predict(self._last[0], t)
            self._restart(t, y)
        else:
            t0, y0 = self._last
            n = self.observer.substeps(t - t0)
            u = self.commands.means(t0 + (t - t0) * np.arange(n + 1) / n)
            self._predict(t0, t, u)
            period = self.gaps.period
            feedback_for = np.inf if period is None else 1.5 * period
            self.observer.step(y0, u, t - t0, feedback_for=feedback_for)
            if self.isolator is not None:
                self.isolator.step(y0, u, t - t0, feedback_for)
            if gap:
                self.counters.bridged += 1
            if self.state == STALE:
                self.state = WARMUP            # back to monitoring below, unless a warm-up is still under way
        self.commands.prune(t)
        self._last = (t, y)
        self._last_arrival = t if arrival is None else arrival
        y_bar = self.observer.y_bar
        residual = self.window.update(t, y_bar - y, gap=bool(gap))
        if self.isolator is not None:
            self.isolator.update(t, y, bool(gap))
        exceeded = residual > self.thresholds
        judged = self.covered and t - self._covered_since >= self.config.window_length - 1e-9
        if self.state in (WARMUP, UNTRAINED) and t >= self._decide_from:
            self.state = MONITORING if judged else UNTRAINED
        elif self.state == MONITORING and not judged:
            self.state = UNTRAINED
        if previous is not None and t > self._decide_from and self.state in (MONITORING, UNTRAINED, FAULT):
            span = t - max(previous, self._decide_from)        # the part of the last interval after the warm-up
            if self.state == UNTRAINED:
                self.counters.untrained_time += span
            else:
                self.counters.judged_time += span
            self._recent.append((t, span, self.state == UNTRAINED))
            while self._recent and self._recent[0][0] < t - self.RECENT:
                self._recent.popleft()
        if self.state == MONITORING and exceeded.any():
            self.state = FAULT
            self.alarms.append(Alarm(len(self.alarms) + 1, t, np.flatnonzero(exceeded).tolist(), residual.copy(),
                                     self.thresholds.copy(), self.pattern))
            if self.isolator is not None:
                self.isolator.start(self.alarms[-1].alarm_id, t)
        return Status(t, self.state, y, y_bar, residual, exceeded, self.pattern)

    def submit(self, t: float, y, arrival: float | None = None) -> list[Status]:
        """Live: hold the sample until its commands are known; the statuses of the samples this releases
        (in stamp order). A sample older than the last one submitted is rejected (counted)."""
        if self._pending and not t > self._pending[-1][0]:
            self.counters.rejected_samples += 1
            return []
        self._pending.append((t, y, arrival))
        return self.release()

    def release(self, flush: bool = False) -> list[Status]:
        """Process the held samples whose commands are known (all of them with ``flush``)."""
        out = []
        while self._pending and (flush or self.commands.newest >= self._pending[0][0]
                                 or self._pending[-1][0] >= self._pending[0][0] + self.config.command_wait):
            status = self.sample(*self._pending.popleft())
            if status is not None:
                out.append(status)
        return out

    def untrained_share(self, last: float = RECENT) -> float:
        """The share of the monitored time in the ``last`` s (at most RECENT) of stamps not judged (0 if none)."""
        if not self._recent:
            return 0.0
        since = self._recent[-1][0] - min(last, self.RECENT)
        spans = [(span, untrained) for t, span, untrained in self._recent if t > since]
        total = sum(span for span, _ in spans)
        return sum(span for span, u in spans if u) / total if total > 0 else 0.0

    def _predict(self, t0: float, t: float, u: np.ndarray | None = None) -> None:
        """Advance the command-driven state predictor from t0 to t on the commands in force (``u``: their means
        over the observer's sub-steps, if already taken) and judge the model's coverage at its state."""
        if self.predictor is None:
            return
        if self.predictor.L is None:
            self.predictor.reset(self.commands.at(t0))
        if u is None:
            n = self.observer.substeps(t - t0)
            u = self.commands.means(t0 + (t - t0) * np.arange(n + 1) / n)
        h = (t - t0) / len(u)
        for uj in u:
            self.predictor.step(uj, h)
        L, history = self.predictor.L, self.predictor.h
        if self.patterns is not None:
            k = self.patterns.recall(history, self.config.max_command_distance, self.recalled)
            if k is not None and k != self.active:
                if self._first_recall is not None:     # a window of the new pattern's residuals, settled
                    self._pattern_from = t + max(self.config.pattern_settle - self.config.window_length, 0.0)
                self._change_pattern(k)
            if k is not None and self._first_recall is None:
                self._first_recall = t
            self.recalled = k
            covered = (k is not None
                       and self.coverage.judge(lag_features(L) @ self.coverage.B) >= self.config.min_coverage)
        else:
            covered = (self.coverage.judge(self.predictor.x) >= self.config.min_coverage
                       and self.coverage.command_distance(history) <= self.config.max_command_distance)
        if covered and not self.covered:
            self._covered_since = t
        if covered:
            self._covered_since = max(self._covered_since, self._pattern_from)
        self.covered = covered

    def _change_pattern(self, k: int) -> None:
        """The observer on pattern k's model from the present state (one POD basis: the state carries over)."""
        x_bar = self.observer.x_bar
        self.active = k
        self.model, self.observer, self.thresholds = self.patterns.models[k], self._observers[k], self._thresholds[k]
        self.observer.x_bar = None if x_bar is None else x_bar.copy()
        if self._first_recall is not None:     # the first pattern recalled is no change
            self.counters.pattern_changes += 1

    def _restart(self, t: float, y: np.ndarray) -> None:
        """Observer from the measurement, window emptied, warm-up; a latched fault stays latched."""
        self.observer.reset(y)
        self.window.reset()
        if self.isolator is not None:
            self.isolator.reset(y)
        # a restart never shortens a warm-up under way (the start-up one above all)
        self._decide_from = max(self._decide_from if self._decide_from is not None else -np.inf,
                                t + self._warmup_next)
        self._warmup_next = self.config.resume_warmup
        if self.state != FAULT:
            self.state = WARMUP

    def check_stale(self, now: float) -> bool:
        """Mark STALE if no valid sample arrived within the timeout before ``now``.

        Judged on arrival, not on stamps: a monitor that lags behind its input
        (its queue holds older samples) is not starved of data.
        """
        stale = self._last is None or now - self._last_arrival > self.config.stale_timeout
        if stale and self.state in (WARMUP, MONITORING, UNTRAINED):
            self.state = STALE
        return stale

    def rearm(self) -> None:
        """Release the latch; the observer restarts from the next sample with a warm-up."""
        self.state = WARMUP
        self._last = None
        self.gaps.restart()
        if self.isolator is not None:
            self.isolator.cancel()
        self._warmup_next = self.config.resume_warmup

    @property
    def latest_alarm(self) -> Alarm | None:
        return self.alarms[-1] if self.alarms else None

    def run(self, u: Samples, y: Samples, pressures: Samples | None = None, rearm: bool = False) -> list[Status]:
        """Replay recorded commands, measurements and (optionally) chamber pressures
        (`softfd_identify.training_data.Samples`) in stamp order, a command and a pressure before a measurement
        with the same stamp (as the live node gets them when y comes later than u); the statuses of the
        accepted samples. With ``rearm`` the latch is released after each alarm, as an operator re-arms, so a
        long healthy replay counts every false alarm in `alarms`."""
        events = sorted([(t, 0, k) for k, t in enumerate(u.t)] + [(t, 2, k) for k, t in enumerate(y.t)]
                        + ([] if pressures is None else [(t, 1, k) for k, t in enumerate(pressures.t)]))
        out = []
        for t, kind, k in events:
            if kind == 0:
                self.command(t, u.values[k])
            elif kind == 1:
                self.pressure(t, pressures.values[k])
            else:
                status = self.sample(t, y.values[k])
                if status is not None:
                    out.append(status)
                    if rearm and status.state == FAULT:
                        self.rearm()
        return out
