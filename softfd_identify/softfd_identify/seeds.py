"""The seed registry: disjoint ranges of random seeds, one per use, so nothing reported was tuned on.

Every bench and the demo draw their mocap seeds, task draws, onsets, segments and magnitudes from a named
range: ``training`` (data a model learns from), ``calibration`` (healthy runs thresholds are set on),
``validation`` (anything chosen by trying: parameters, rules, margins) and ``test`` (anything reported).
A figure published from a run whose seed lies outside ``test`` is a defect (`check_reported`).
"""

from __future__ import annotations

RANGES = {
    'training': range(0, 100),
    'calibration': range(100, 200),
    'validation': range(200, 1000),
    'test': range(1000, 100000),
}


def take(use: str, count: int, start: int = 0) -> list[int]:
    """``count`` seeds of the range for ``use``, from its ``start``-th on."""
    if use not in RANGES:
        raise ValueError(f'seed use must be one of {", ".join(RANGES)}, got {use!r}')
    seeds = RANGES[use]
    if not (0 <= start and start + count <= len(seeds)):
        raise ValueError(f'the {use} range holds {len(seeds)} seeds; asked for {count} from the {start}-th')
    return list(seeds[start:start + count])


def use_of(seed: int) -> str:
    """The range a seed belongs to."""
    for use, seeds in RANGES.items():
        if seed in seeds:
            return use
    raise ValueError(f'seed {seed} lies in no range of the registry')


def check_reported(seed_list) -> None:
    """ValueError unless every seed is a test seed (what a reported figure may rest on)."""
    wrong = sorted({s for s in seed_list if use_of(s) != 'test'})
    if wrong:
        raise ValueError(f'seeds {wrong} are not test seeds ({", ".join(f"{s}: {use_of(s)}" for s in wrong)})')
