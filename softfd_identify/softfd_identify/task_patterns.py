"""Task patterns: one constant model per task of a lab's repertoire, recalled by the commands.

Deterministic learning makes a constant model (eq. 16) accurate along the recurrent orbit it was trained on
and nowhere else (paper Section IV-B). One model over the union of a repertoire's orbits is accurate on
none of them: the reduced state r = 6 of the end effector does not hold the chambers' air (it follows the
commands' history: `softfd_identify.coverage`), so orbits of different tasks cross in the lattice with
different dynamics, and the thresholds that model needs (5.9 mm on x, BENCHMARKS.md "Monitoring a repertoire
of tasks") let no fault through within 6 s. Deterministic learning's answer is a library of patterns
(dynamical pattern recognition): each task of the repertoire learned on its own, stored as its own model, and
the pattern in force recalled at run time.

**Recall by the commands, never by the residual.** The literature recalls the pattern whose model
synchronises best with the measurement (the smallest residual); a fault changes the measurement, so a
faulty trunk would be "recognised" as the pattern that fits its fault best. Here the pattern in force is the
one whose training saw the present command history: the distance from the history h (the lagged commands,
their rate and the chambers' air the pump law gives from them: `softfd_identify.coverage`) to the nearest of its
training (`Coverage.command_distance`), which no fault of the plant changes. `recall` keeps the pattern in force while
its distance stays within the limit (a pattern does not flicker to a neighbour that happens to be nearer) and
otherwise takes the nearest within it; beyond the limit of every pattern, none: the monitor cannot judge.

Files. A set of task patterns is a folder of model files (kind ``model``, docs/file_formats.md), one per
task, each with its task's name in its metadata (``task``, `train --task`) and its coverage (model format
version 3), all on one POD basis (the lab's one `pod` basis of the repertoire: one output map C_r, so an
observer can keep its state through a change of pattern). `TaskPatterns.load` reads every ``.npz`` in the
folder in the order of their task names, the order in which the thresholds list them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from softfd_identify.model import ConstantModel
from softfd_sim.npz_io import FileFormatError


def recall(distances, limit: float, current: int | None = None) -> int | None:
    """The pattern in force, given each pattern's command ``distances`` (K,): ``current`` while its distance is
    within ``limit``, else the nearest within it, else None (module docstring)."""
    d = np.asarray(distances, float)
    if current is not None and d[current] <= limit:
        return current
    k = int(np.argmin(d))
    return k if d[k] <= limit else None


@dataclass
class TaskPatterns:
    """(task name, ConstantModel) pairs in the order of their names."""

    entries: list

    def __post_init__(self):
        self.entries = sorted(self.entries, key=lambda e: e[0])
        names = self.names
        if not names:
            raise ValueError('task patterns: none given')
        if len(set(names)) != len(names):
            raise ValueError(f'task patterns: one model per task, got {names}')
        for name, model in self.entries:
            if model.coverage is None or model.coverage.histories is None:
                raise ValueError(f'task pattern {name!r}: its model has no coverage (the command history its '
                                 'training saw): train it with this softfd (model format version 3)')
            if tuple(model.coverage.taus) != tuple(self.models[0].coverage.taus):
                raise ValueError(f'task pattern {name!r}: its command lags {list(model.coverage.taus)} differ '
                                 f'from {self.names[0]!r}\'s {list(self.models[0].coverage.taus)}')
            if (model.coverage.air, model.coverage.rate_span) != (self.models[0].coverage.air,
                                                                  self.models[0].coverage.rate_span):
                raise ValueError(f'task pattern {name!r}: its command history (air estimate, rate) differs from '
                                 f'{self.names[0]!r}\'s (train every task with this softfd and one --air)')
        bases = {model.basis_id for model in self.models}
        if len(bases) != 1:
            raise ValueError(f'task patterns on different POD bases: {sorted(bases)} (train every task on one '
                             'basis of the repertoire)')
        shapes = {(model.C_r.shape, model.m) for model in self.models}
        if len(shapes) != 1:
            raise ValueError(f'task patterns with different outputs or inputs: {sorted(shapes)}')

    @property
    def names(self) -> list[str]:
        return [name for name, _ in self.entries]

    @property
    def models(self) -> list[ConstantModel]:
        return [model for _, model in self.entries]

    def distances(self, h) -> np.ndarray:
        """(K,) the distance of the command history h (`coverage.CommandState.h`) to each pattern's training."""
        return np.array([model.coverage.command_distance(h) for model in self.models])

    def recall(self, h, limit: float, current: int | None = None) -> int | None:
        """The pattern in force at the command history h (`recall`); the other patterns' distances are taken
        only when ``current`` is out of reach (a ninth of the queries on a nine-task repertoire, the monitor's
        every sample)."""
        if current is not None and self.models[current].coverage.command_distance(h) <= limit:
            return current
        return recall(self.distances(h), limit)

    def save(self, folder) -> dict[str, str]:
        """One model file per task into ``folder`` (created), named for it; {file name: model_id}."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        return {f'{name}.npz': model.save(folder / f'{name}.npz', {'task': name}) for name, model in self.entries}

    @classmethod
    def load(cls, folder) -> 'TaskPatterns':
        """Every model file of ``folder``; FileFormatError naming what is wrong (a model without a task name,
        two of one task, without coverage, on different bases)."""
        folder = Path(folder)
        if not folder.is_dir():
            raise FileNotFoundError(f'{folder}: no such folder (task patterns are a folder of model files)')
        files = sorted(folder.glob('*.npz'))
        if not files:
            raise FileFormatError(f'{folder}: no model files (task patterns are a folder of them)')
        entries = []
        for path in files:
            model = ConstantModel.load(path)
            name = model.metadata.get('task')
            if not isinstance(name, str) or not name:
                raise FileFormatError(f'{path}: a model without a task name in its metadata (train --task)')
            entries.append((name, model))
        try:
            return cls(entries)
        except ValueError as exc:
            raise FileFormatError(f'{folder}: {exc}') from None

