"""A lab's repertoire of tasks: the input envelope a model is trained for, and the tasks drawn from it.

Deterministic learning approximates the dynamics along the orbits it was trained on (paper Section IV-B,
[15]); a monitor for a lab must hold on the lab's repertoire of motions, so it is trained on many of them.
An envelope (a YAML file, `config/task_envelope.yaml`; `TaskEnvelope.from_yaml`) bounds them:

- ``orbit``: u_i = offset + f w sin(4 pi t / P + phi_i) + f (1 - w) sin(2 pi t / P), phi_i = 0, 120,
  240 deg: the tip circles twice while the trunk extends and shortens once per period P (the demo's input
  family; docs/demo.md). P in ``period`` (s), the amplitude f in ``amplitude`` (the bound on |u - offset|,
  which the two terms' peaks nearly reach; a fraction of the actuator range |u| <= 1), the circle's share w in ``circle_share``, the offset in
  ``offset``; drawn log-uniform (P), uniform (the rest);
- ``hold``: constant commands, each segment's level in ``level``, for the whole task (a held pose);
- ``steps``: a periodic sequence of ``levels`` held commands, each segment's level in ``level``, each held
  for a time in ``hold`` (s); the sequence repeats, so the orbit is recurrent.

`TaskEnvelope.training()` is the fixed repertoire the demo trains on: the orbits at the corners of
(period, amplitude), one in the middle, a step sequence and two holds (at least six tasks, spanning the
envelope). `TaskEnvelope.draw(rng)` draws a task by the documented rule (a kind with ``weights``, then its
parameters as above) for held-out tests; `TaskEnvelope.outside()` gives tasks beyond the envelope (faster
than its shortest period; deep vacuum) on which a monitor must not judge. A `Task` is a name, its kind
and parameters, and the input-program mapping (`softfd_sim.input_program`) it runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softfd_identify.config_files import shipped_config
from softfd_sim.input_program import InputProgram, load_yaml

KINDS = ('orbit', 'hold', 'steps')
PHASES = [0.0, 2.0944, 4.1888]          # rad: the three chambers 120 deg apart
_RANGES = ('period', 'amplitude', 'circle_share', 'offset', 'level', 'hold')


@dataclass(frozen=True)
class Task:
    """One task: ``name``, ``kind`` (KINDS), its drawn ``parameters`` and the input-program mapping it runs
    (``program``); ``period`` the input's period (s; inf for a hold)."""

    name: str
    kind: str
    parameters: dict
    program: dict
    period: float

    def input_program(self) -> InputProgram:
        return InputProgram.from_mapping(self.program)

    def as_dict(self) -> dict:
        return {'name': self.name, 'kind': self.kind, 'parameters': self.parameters, 'program': self.program,
                'period': self.period}


def orbit(name: str, period: float, amplitude: float, circle_share: float = 0.5, offset: float = 0.2) -> Task:
    """The orbit task (module docstring); |offset| + amplitude <= 1 so the command is never clipped."""
    if not (period > 0 and 0 < amplitude <= 1 and 0 <= circle_share <= 1 and abs(offset) + amplitude <= 1 + 1e-9):
        raise ValueError(f'orbit {name}: need period > 0, 0 < amplitude <= 1, 0 <= circle_share <= 1 and '
                         f'|offset| + amplitude <= 1; got {period}, {amplitude}, {circle_share}, {offset}')
    a_circle, a_common = amplitude * circle_share, amplitude * (1 - circle_share)
    program = {'type': 'sines', 'offset': [round(offset, 6)] * 3, 'terms': [
        {'amplitude': [round(a_circle, 6)] * 3, 'period': round(period / 2, 6), 'phase': PHASES},
        {'amplitude': round(a_common, 6), 'period': round(period, 6)}]}
    return Task(name, 'orbit', {'period': period, 'amplitude': amplitude, 'circle_share': circle_share,
                                'offset': offset}, program, float(period))


def hold(name: str, level) -> Task:
    """A held pose: the constant command ``level`` (3,)."""
    level = [round(float(v), 6) for v in np.broadcast_to(level, (3,))]
    return Task(name, 'hold', {'level': level}, {'type': 'constant', 'offset': level}, float('inf'))


def steps(name: str, levels, holds, duration: float) -> Task:
    """A step sequence: command ``levels[k]`` (3,) for ``holds[k]`` s, repeated up to ``duration`` s."""
    levels = np.asarray(levels, float).reshape(-1, 3)
    holds = np.asarray(holds, float).reshape(-1)
    if len(levels) != len(holds) or len(holds) < 2 or np.any(holds <= 0):
        raise ValueError(f'steps {name}: need as many holds (> 0 s) as levels, at least two')
    period = float(holds.sum())
    at, out = 0.0, []
    while at < duration:
        for level, h in zip(levels, holds):
            out.append({'at': round(float(at), 6), 'u': [round(float(v), 6) for v in level]})
            at += h
    return Task(name, 'steps', {'levels': levels.round(6).tolist(), 'holds': holds.round(6).tolist()},
                {'type': 'steps', 'steps': out}, period)


@dataclass(frozen=True)
class TaskEnvelope:
    """The bounds of a repertoire (module docstring): each range a (low, high) pair; ``levels`` the number of
    levels in a step sequence; ``weights`` the probabilities of orbit, hold, steps in `draw`; ``duration``
    the length (s) a drawn step sequence is written for; ``source`` the file it came from."""

    period: tuple = (4.0, 16.0)
    amplitude: tuple = (0.3, 1.0)
    circle_share: tuple = (0.3, 0.7)
    offset: tuple = (-0.2, 0.3)
    level: tuple = (-0.5, 1.0)
    hold: tuple = (3.0, 8.0)
    levels: int = 4
    weights: tuple = (0.6, 0.15, 0.25)
    duration: float = 600.0
    source: str = ''

    def __post_init__(self):
        for name in _RANGES:
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise ValueError(f'task envelope {name}: need finite low <= high, got {getattr(self, name)}')
        if not (self.period[0] > 0 and self.amplitude[0] > 0 and self.amplitude[1] <= 1 and self.hold[0] > 0
                and -1 <= self.level[0] and self.level[1] <= 1 and 0 <= self.circle_share[0]
                and self.circle_share[1] <= 1):
            raise ValueError('task envelope: periods and holds > 0 s, amplitudes in (0, 1], levels in [-1, 1], '
                             'circle_share in [0, 1]')
        if not (isinstance(self.levels, int) and self.levels >= 2):
            raise ValueError(f'task envelope levels: an integer >= 2, got {self.levels!r}')
        w = np.asarray(self.weights, float)
        if w.shape != (len(KINDS),) or np.any(w < 0) or not w.sum() > 0:
            raise ValueError(f'task envelope weights: {len(KINDS)} numbers >= 0 ({", ".join(KINDS)}), got '
                             f'{list(self.weights)}')

    @classmethod
    def from_mapping(cls, doc: dict, source: str = '') -> 'TaskEnvelope':
        """From the mapping under ``envelope:`` (config/task_envelope.yaml); unknown keys are refused."""
        if not isinstance(doc, dict):
            raise ValueError(f'{source or "task envelope"}: a mapping under "envelope:" is needed')
        names = set(_RANGES) | {'levels', 'weights', 'duration'}
        unknown = sorted(set(doc) - names)
        if unknown:
            raise ValueError(f'{source or "task envelope"}: unknown key(s) {", ".join(unknown)}')
        kw = {}
        for key, value in doc.items():
            if key in _RANGES or key == 'weights':
                if not (isinstance(value, list) and all(isinstance(v, (int, float)) for v in value)):
                    raise ValueError(f'{source or "task envelope"}: {key} must be a list of numbers, got {value!r}')
                if key in _RANGES and len(value) != 2:
                    raise ValueError(f'{source or "task envelope"}: {key} must be [low, high], got {value!r}')
                kw[key] = tuple(float(v) for v in value)
            else:
                kw[key] = value
        return cls(**kw, source=source)

    @classmethod
    def from_yaml(cls, path) -> 'TaskEnvelope':
        doc = load_yaml(path)
        if not isinstance(doc, dict) or 'envelope' not in doc:
            raise ValueError(f'{path}: a task envelope needs a top-level "envelope:" mapping')
        return cls.from_mapping(doc['envelope'], str(path))

    def as_dict(self) -> dict:
        """What a model file records of the envelope it was trained for."""
        return {**{name: list(getattr(self, name)) for name in _RANGES}, 'levels': self.levels,
                'weights': list(self.weights), 'duration': self.duration, 'source': self.source}

    # --- the tasks --------------------------------------------------------------------------------------------
    def training(self) -> list[Task]:
        """The training repertoire: orbits at the four corners of (period, amplitude) and one in the middle (at
        the middle offset and circle share), a sequence of four steps through the level range (the segments at 90,
        20 and 50 % of it, the two rotations of that, then all at 10 %; held for times at both ends and the middle
        of the hold range), every pose of a 3 x 3 x 3 grid
        of levels held in turn (the middle of the hold range each) and two holds (at a third and two thirds of
        the level range): nine tasks spanning the envelope."""
        (p0, p1), (a0, a1) = self.period, self.amplitude
        w, o = float(np.mean(self.circle_share)), float(np.mean(self.offset))
        pm, am = float(np.sqrt(p0 * p1)), (a0 + a1) / 2
        tasks = [orbit(f'orbit_P{p:g}_A{a:g}', p, a, w, float(np.clip(o, -(1 - a), 1 - a)))
                 for p, a in ((p0, a1), (p1, a1), (p0, a0), (p1, a0), (pm, am))]
        lo, hi = self.level
        span = hi - lo
        fractions = ((0.9, 0.2, 0.5), (0.2, 0.5, 0.9), (0.5, 0.9, 0.2), (0.1, 0.1, 0.1))
        tasks.append(steps('steps_train', [[lo + span * f for f in row] for row in fractions],
                           [self.hold[1], self.hold[0], float(np.mean(self.hold)), self.hold[1]], self.duration))
        grid = [lo, (lo + hi) / 2, hi]                      # every held pose of a 3 x 3 x 3 grid of levels
        tasks.append(steps('steps_grid', [[grid[i], grid[(i + j) % 3], grid[(i + 2 * j + k) % 3]]
                                          for i in range(3) for j in range(3) for k in range(3)],
                           [float(np.mean(self.hold))] * 27, self.duration))
        tasks += [hold('hold_low', lo + span / 3), hold('hold_high', lo + 2 * span / 3)]
        return tasks

    def draw(self, rng: np.random.Generator, name: str = '') -> Task:
        """A task drawn from the envelope: the kind by ``weights``, then its parameters (module docstring)."""
        w = np.asarray(self.weights, float)
        kind = KINDS[int(rng.choice(len(KINDS), p=w / w.sum()))]
        name = name or kind
        if kind == 'orbit':
            period = float(np.exp(rng.uniform(*np.log(self.period))))
            amplitude = float(rng.uniform(*self.amplitude))
            share = float(rng.uniform(*self.circle_share))
            lo, hi = max(self.offset[0], amplitude - 1), min(self.offset[1], 1 - amplitude)
            offset = float(rng.uniform(lo, hi)) if lo <= hi else float(np.clip(0.0, -(1 - amplitude), 1 - amplitude))
            return orbit(name, period, amplitude, share, offset)
        if kind == 'hold':
            return hold(name, rng.uniform(*self.level, size=3))
        return steps(name, rng.uniform(*self.level, size=(self.levels, 3)), rng.uniform(*self.hold, size=self.levels),
                     self.duration)

    def contains(self, task: Task) -> bool:
        """Whether ``task``'s parameters lie in the envelope."""
        p, inside = task.parameters, lambda v, r: r[0] - 1e-9 <= v <= r[1] + 1e-9   # noqa: E731
        if task.kind == 'orbit':
            return (inside(p['period'], self.period) and inside(p['amplitude'], self.amplitude)
                    and inside(p['circle_share'], self.circle_share))
        if task.kind == 'hold':
            return all(inside(v, self.level) for v in p['level'])
        if task.kind == 'steps':
            return (all(inside(v, self.level) for row in p['levels'] for v in row)
                    and all(inside(h, self.hold) for h in p['holds']))
        return False

    def outside(self) -> list[Task]:
        """Two tasks beyond the envelope: an orbit at half its shortest period (full amplitude) and a hold in
        deep vacuum (every chamber at -0.9)."""
        return [orbit('outside_fast', self.period[0] / 2, self.amplitude[1], float(np.mean(self.circle_share)), 0.0),
                hold('outside_vacuum', -0.9)]


def default_envelope_path() -> str:
    """The shipped envelope, softfd_identify's ``config/task_envelope.yaml``."""
    return shipped_config('task_envelope.yaml')
