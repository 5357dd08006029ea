"""A bank of constant RBF models, one per fault mode (issue #16), and the labelled bags it is trained on.

Each fault mode's dynamics is learned as the healthy one is (paper Section IV, eqs. 15-18 and the
averaging of eq. 16): the same `Trainer`, the same POD basis, on runs recorded with that fault active.
A mode is (type, segment): type ``none`` (healthy), ``tube_blocked``, ``segment_stuck`` or
``supply_overvoltage`` (softfd_msgs/Fault.msg's names), segment 0-2 for the first two and None for the
others (the supply acts on every segment).

Files. A bank is a folder of model files (kind ``model``, docs/file_formats.md), one per mode, each with
its mode in its metadata (``fault_mode``: {type, segment}); `ModelBank.load` takes every model file in
the folder, and refuses a folder without a healthy model, with two models of one mode, or with models on
different POD bases. The bags a bank is trained from sit in one folder with ``labels.yaml``:

    bags:
      tube_0_a: {type: tube_blocked, segment: 0}     # a bag folder name: the fault it recorded
      supply_a: {type: supply_overvoltage}
      healthy:  {type: none}

(each bag recorded with its fault active from its start: the recorder started at the fault's onset).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml

from softfd_identify.model import ConstantModel
from softfd_sim.npz_io import FileFormatError

TYPES = ('none', 'tube_blocked', 'segment_stuck', 'supply_overvoltage')
SEGMENTED = ('tube_blocked', 'segment_stuck')
HEALTHY = ('none', None)
LABELS = 'labels.yaml'


def mode(entry, where: str = 'mode') -> tuple:
    """(type, segment) from a mapping {type, segment}; ValueError naming ``where`` if it is not a mode."""
    if not isinstance(entry, dict) or 'type' not in entry or set(entry) - {'type', 'segment'}:
        raise ValueError(f'{where}: need a mapping with "type" (and "segment"), got {entry!r}')
    kind, segment = entry['type'], entry.get('segment')
    if kind not in TYPES:
        raise ValueError(f'{where}: unknown type {kind!r}; expected one of {", ".join(TYPES)}')
    if kind in SEGMENTED:
        if segment not in (0, 1, 2):
            raise ValueError(f'{where}: {kind} needs segment 0, 1 or 2, got {segment!r}')
        return kind, int(segment)
    if segment not in (None, 'all', 255):
        raise ValueError(f'{where}: {kind} acts on no single segment; leave segment out, got {segment!r}')
    return kind, None


def mode_name(m: tuple) -> str:
    """'tube_blocked_0', 'supply_overvoltage', 'none': the mode's file stem and printed name."""
    return m[0] if m[1] is None else f'{m[0]}_{m[1]}'


def read_labels(folder) -> dict[tuple, list[Path]]:
    """{mode: [bag folders]} from ``folder``/labels.yaml; ValueError for a bad file or a missing bag."""
    folder = Path(folder)
    path = folder / LABELS
    try:
        content = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ValueError(f'{path}: no labels file (which fault each bag recorded)') from None
    except yaml.YAMLError as exc:
        raise ValueError(f'{path}: not YAML: {exc}') from None
    if not isinstance(content, dict) or not isinstance(content.get('bags'), dict) or not content['bags']:
        raise ValueError(f'{path}: need a mapping "bags" of bag folder -> {{type, segment}}')
    out: dict[tuple, list[Path]] = {}
    for name, entry in content['bags'].items():
        bag = folder / str(name)
        if not bag.is_dir():
            raise ValueError(f'{path}: bag {name!r} is not a folder in {folder}')
        out.setdefault(mode(entry, f'{path}: {name}'), []).append(bag)
    return out


@dataclass
class ModelBank:
    """(mode, ConstantModel) pairs, the healthy model among them."""

    entries: list

    def __post_init__(self):
        modes = [m for m, _ in self.entries]
        if len(set(modes)) != len(modes):
            raise ValueError(f'a bank holds one model per mode; got {[mode_name(m) for m in modes]}')
        if HEALTHY not in modes:
            raise ValueError('a bank needs the healthy model (type none)')
        bases = {model.basis_id for _, model in self.entries}
        if len(bases) != 1:
            raise ValueError(f'the bank\'s models are on different POD bases: {sorted(bases)}')

    @property
    def modes(self) -> list[tuple]:
        return [m for m, _ in self.entries]

    @property
    def healthy(self) -> ConstantModel:
        return dict(self.entries)[HEALTHY]

    def save(self, folder) -> dict[str, str]:
        """One model file per mode into ``folder`` (created); {file name: model_id}."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        return {f'{mode_name(m)}.npz': model.save(folder / f'{mode_name(m)}.npz',
                                                  {'fault_mode': {'type': m[0], 'segment': m[1]}})
                for m, model in self.entries}

    @classmethod
    def load(cls, folder) -> 'ModelBank':
        folder = Path(folder)
        files = sorted(folder.glob('*.npz'))
        if not files:
            raise FileFormatError(f'{folder}: no model files (a bank is a folder of them)')
        entries = []
        for path in files:
            model = ConstantModel.load(path)
            if 'fault_mode' not in model.metadata:
                raise FileFormatError(f'{path}: a model without a fault_mode in its metadata is not a bank\'s')
            entries.append((mode(model.metadata['fault_mode'], str(path)), model))
        return cls(entries)
