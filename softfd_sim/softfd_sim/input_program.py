"""Actuator input programs u(t): the shared YAML schema of ../shared/ARCHITECTURE.md.

The same mapping drives ``sim_snapshots``, the excitation node and scenario
files. Deterministic learning needs a recurrent NN input trajectory (paper
Section IV-B); periodic programs (sine) give one.

    input:
      type: sine               # sine | constant | steps | chirp | sines | sequence
      amplitude: [0.6, 0.6, 0.6]   # per segment, in units of u (|u| <= 1); or one number for all
      offset:    [0.0, 0.0, 0.0]
      period:    [8.0, 8.0, 8.0]   # s
      phase:     [0.0, 2.0944, 4.1888]  # rad
      steps: [{at: 0.0, u: [0.5, 0, 0]}, ...]   # type steps only
      # chirp only: period sweeps from period to period_end over sweep_time (s)
      period_end: [2.0, 2.0, 2.0]
      sweep_time: 60.0
      # sines only: a sum of sine terms, each with its own period (one number) and per-segment
      # amplitude and phase; a term common to the three segments moves the chamber volume, so z
      terms: [{amplitude: [0.4, 0.4, 0.4], period: 4.0, phase: [0.0, 2.0944, 4.1888]},
              {amplitude: 0.4, period: 8.0}]
      # sequence only: programs one after another, each for its duration (s) and on its own clock (it starts
      # at its own t = 0, as a task a lab's scheduler starts); the last one goes on
      parts: [{duration: 40.0, input: {type: sine, ...}}, {duration: 30.0, input: {type: constant, ...}}]

    sine:     u_i = offset_i + amplitude_i sin(2 pi t / period_i + phase_i)
    constant: u_i = offset_i
    steps:    u = the u of the last step with at <= t (offset before the first)
    chirp:    u_i = offset_i + amplitude_i sin(phase_i + 2 pi (f0 t + (f1 - f0) t^2 / (2 T))),
              f0 = 1 / period_i, f1 = 1 / period_end_i, T = sweep_time (then f1 held)
    sines:    u_i = offset_i + sum_k amplitude_ki sin(2 pi t / period_k + phase_ki)
    sequence: u = part_j(t - t_j), part j the one in force at t, t_j its start (the sum of the durations before it)

``sines`` and ``sequence`` extend the shared schema of ../shared/ARCHITECTURE.md (docs/file_formats.md): three sines
120 deg apart sum to a constant volume, so the trunk circles but hardly rises; the prototype-scale
training input adds a term common to the three chambers.

The result is clipped to [-1, 1]. Unknown keys, wrong lengths, non-finite or
out-of-range values raise ValueError naming the key.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import yaml

TYPES = ('sine', 'constant', 'steps', 'chirp', 'sines', 'sequence')
_KEYS = {
    'sine': {'type', 'amplitude', 'offset', 'period', 'phase'},
    'constant': {'type', 'offset'},
    'steps': {'type', 'offset', 'steps'},
    'chirp': {'type', 'amplitude', 'offset', 'period', 'phase', 'period_end', 'sweep_time'},
    'sines': {'type', 'offset', 'terms'},
    'sequence': {'type', 'parts'},
}
_TERM_KEYS = {'amplitude', 'period', 'phase'}


def _vector(spec: dict, key: str, default, positive: bool = False) -> np.ndarray:
    value = spec.get(key, default)
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    except (ValueError, TypeError):
        raise ValueError(f'input.{key} must be a number or a list of 3 numbers, got {value!r}') from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'input.{key} must be finite, got {value!r}')
    if positive and np.any(arr <= 0):
        raise ValueError(f'input.{key} must be > 0, got {value!r}')
    return arr


def _term_vector(term: dict, name: str, key: str, default, positive: bool = False) -> np.ndarray:
    """`_vector` of one key of a sines term, named input.<name>.<key> in its errors."""
    return _vector({f'{name}.{key}': term.get(key, default)}, f'{name}.{key}', default, positive)


@dataclass(frozen=True)
class InputProgram:
    """A validated input program; call it with a time (s) to get u (3,)."""

    type: str
    amplitude: np.ndarray = field(default_factory=lambda: np.zeros(3))
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    period: np.ndarray = field(default_factory=lambda: np.ones(3))
    phase: np.ndarray = field(default_factory=lambda: np.zeros(3))
    period_end: np.ndarray = field(default_factory=lambda: np.ones(3))
    sweep_time: float = 1.0
    step_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    step_values: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    terms: tuple = ()               # sines: ((amplitude (3,), period s, phase (3,)), ...)
    parts: tuple = ()               # sequence: ((start s, InputProgram), ...)
    source: dict = field(default_factory=dict)

    @classmethod
    def from_mapping(cls, spec) -> 'InputProgram':
        """From the mapping under ``input:`` (see the module docstring)."""
        if not isinstance(spec, dict):
            raise ValueError(f'input must be a mapping, got {type(spec).__name__}')
        kind = spec.get('type')
        if kind not in TYPES:
            raise ValueError(f'input.type must be one of {", ".join(TYPES)}, got {kind!r}')
        unknown = sorted(set(spec) - _KEYS[kind])
        if unknown:
            raise ValueError(f'unknown key(s) for a {kind} input: {", ".join("input." + k for k in unknown)}')
        kw = {'type': kind, 'offset': _vector(spec, 'offset', 0.0), 'source': dict(spec)}
        if kind in ('sine', 'chirp'):
            kw.update(amplitude=_vector(spec, 'amplitude', 0.0), period=_vector(spec, 'period', 1.0, True),
                      phase=_vector(spec, 'phase', 0.0))
        if kind == 'chirp':
            kw['period_end'] = _vector(spec, 'period_end', None, True) if 'period_end' in spec else None
            sweep = spec.get('sweep_time')
            if kw['period_end'] is None or not isinstance(sweep, (int, float)) or not sweep > 0:
                raise ValueError('a chirp input needs input.period_end and input.sweep_time > 0')
            kw['sweep_time'] = float(sweep)
        if kind == 'sines':
            terms = spec.get('terms')
            if not isinstance(terms, list) or not terms:
                raise ValueError('a sines input needs input.terms, a list of {amplitude, period, phase}')
            parsed = []
            for k, term in enumerate(terms):
                name = f'terms[{k}]'
                if not isinstance(term, dict) or 'period' not in term or set(term) - _TERM_KEYS:
                    raise ValueError(f'input.{name} must be a mapping with a period and only the keys '
                                     f'{", ".join(sorted(_TERM_KEYS))}')
                period = _term_vector(term, name, 'period', None, True)
                if not np.all(period == period[0]):
                    raise ValueError(f'input.{name}.period must be one number (s), got {term["period"]!r}')
                amplitude = _term_vector(term, name, 'amplitude', 0.0)
                if np.any(np.abs(amplitude) > 1):
                    raise ValueError(f'input.{name}.amplitude must lie in [-1, 1] (units of u)')
                parsed.append((amplitude, float(period[0]), _term_vector(term, name, 'phase', 0.0)))
            kw['terms'] = tuple(parsed)
        if kind == 'sequence':
            parts = spec.get('parts')
            if not isinstance(parts, list) or not parts:
                raise ValueError('a sequence input needs input.parts, a list of {duration, input}')
            parsed, start = [], 0.0
            for k, part in enumerate(parts):
                if not isinstance(part, dict) or set(part) != {'duration', 'input'}:
                    raise ValueError(f'input.parts[{k}] must be a mapping with exactly the keys duration and input')
                duration = part['duration']
                if not isinstance(duration, (int, float)) or not (np.isfinite(duration) and duration > 0):
                    raise ValueError(f'input.parts[{k}].duration must be a time > 0 (s), got {duration!r}')
                if isinstance(part['input'], dict) and part['input'].get('type') == 'sequence':
                    raise ValueError(f'input.parts[{k}].input: a sequence cannot hold a sequence')
                try:
                    parsed.append((start, cls.from_mapping(part['input'])))
                except ValueError as exc:
                    raise ValueError(f'input.parts[{k}]: {exc}') from None
                start += float(duration)
            kw['parts'] = tuple(parsed)
        if kind == 'steps':
            steps = spec.get('steps')
            if not isinstance(steps, list) or not steps:
                raise ValueError('a steps input needs input.steps, a list of {at, u}')
            times, values = [], []
            for k, step in enumerate(steps):
                if not isinstance(step, dict) or set(step) != {'at', 'u'}:
                    raise ValueError(f'input.steps[{k}] must be a mapping with exactly the keys at and u')
                at = float(step['at'])
                if not np.isfinite(at) or at < 0:
                    raise ValueError(f'input.steps[{k}].at must be a time >= 0, got {step["at"]!r}')
                times.append(at)
                values.append(_vector({'u': step['u']}, 'u', None))
            if np.any(np.diff(times) < 0):
                raise ValueError('input.steps must be in increasing order of at')
            kw.update(step_times=np.array(times), step_values=np.array(values))
        program = cls(**kw)
        for name in ('amplitude', 'offset'):
            if np.any(np.abs(getattr(program, name)) > 1):
                raise ValueError(f'input.{name} must lie in [-1, 1] (units of u)')
        return program

    @classmethod
    def from_document(cls, doc) -> 'InputProgram':
        """From a parsed YAML document holding a top-level ``input:`` mapping."""
        if not isinstance(doc, dict) or 'input' not in doc:
            raise ValueError('an input program needs a top-level "input:" mapping')
        return cls.from_mapping(doc['input'])

    @classmethod
    def from_yaml(cls, path) -> 'InputProgram':
        """From a YAML file holding a top-level ``input:`` mapping."""
        return cls.from_document(load_yaml(path))

    def __call__(self, t: float) -> np.ndarray:
        """u(t) (3,), clipped to [-1, 1]."""
        if self.type == 'sequence':
            start, part = next((p for p in reversed(self.parts) if p[0] <= t), self.parts[0])
            return part(t - start)
        if self.type == 'constant':
            u = self.offset
        elif self.type == 'sine':
            u = self.offset + self.amplitude * np.sin(2 * np.pi * t / self.period + self.phase)
        elif self.type == 'sines':
            u = self.offset + sum(a * np.sin(2 * np.pi * t / period + phase) for a, period, phase in self.terms)
        elif self.type == 'chirp':
            f0, f1, T = 1 / self.period, 1 / self.period_end, self.sweep_time
            tt = min(t, T)
            cycles = f0 * tt + (f1 - f0) * tt * tt / (2 * T) + f1 * max(0.0, t - T)
            u = self.offset + self.amplitude * np.sin(self.phase + 2 * np.pi * cycles)
        else:
            k = np.searchsorted(self.step_times, t, side='right') - 1
            u = self.offset if k < 0 else self.step_values[k]
        return np.clip(u, -1.0, 1.0)


def load_yaml(path) -> object:
    """Parse a YAML file; ValueError (naming the file) if it is missing or not valid YAML."""
    from pathlib import Path
    try:
        return yaml.safe_load(Path(path).read_text())
    except FileNotFoundError:
        raise ValueError(f'{path}: no such file') from None
    except yaml.YAMLError as exc:
        raise ValueError(f'{path} is not valid YAML: {exc}') from None
