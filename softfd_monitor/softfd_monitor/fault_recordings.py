"""``fault_recordings``: labelled bags of simulated fault runs, the data a model bank is trained on (issue #16).

    fault_recordings --demo demo_output --output demo_output/fault_bags --onsets 18 20 22 24 --after 8

Runs the demo's plan (its ``demo.json``: plant, input, mocap) healthy in one process and forks a faulty
run at every onset for every fault mode (`softfd_monitor.plant_runs.branches`): tube blocked and
segment stuck on each segment, supply overvoltage; each at the mode's full magnitude (``--magnitudes``
to change them). Every faulty run, from its onset for ``--after`` s, is written as a bag of
``actuator_cmd`` and ``end_effector`` (what `record` writes: mocap_state's estimate with the plan's
mocap noise and dropouts), and ``labels.yaml`` names each bag's mode (`softfd_identify.model_bank`; a
folder that has one already keeps its entries: runs at other onsets, e.g. on another seed, add to it;
a bag of the same mode and onset is refused before anything is simulated).
A lab records the same from its robot (a tube pinched, a segment held, the supply raised) and writes
the labels by hand. Progress: a line per branch with the simulator's rate.
"""

from __future__ import annotations

import os

os.environ.setdefault('NUMBA_THREADING_LAYER', 'workqueue')   # fork() is unsafe after GNU OpenMP started

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np
import yaml

from softfd_identify.model_bank import mode_name
from softfd_identify.training_data import write_bag
from softfd_monitor.demo import Plan
from softfd_monitor.plant_runs import branches, joined
from softfd_monitor.repertoire import samples
from softfd_sim.faults import DEFAULT_MAGNITUDE, SEGMENT_ALL, Fault, FaultType
from softfd_sim.sim_driver import DriverConfig

BANK_MODES = [('tube_blocked', s) for s in range(3)] + [('segment_stuck', s) for s in range(3)] + \
             [('supply_overvoltage', None)]


def fault_of(mode: tuple, onset: float, magnitude: float = 0.0) -> Fault:
    kind, segment = mode
    return Fault(FaultType.parse(kind), SEGMENT_ALL if segment is None else segment, magnitude, onset).validated()


UNSEEN = 1e-4        # m: a fault that moves the true tip less than the mocap noise's std (ARCHITECTURE.md) is unseen


class FaultRun(NamedTuple):
    """One faulty run of `fault_runs`: the bank ``mode``, its ``onset`` (sim s), the joined ``series`` (``t``,
    ``u``, ``t_y``, ``y``: healthy up to the onset) and ``tip_effect``, the largest distance (m) between the
    true tip of the faulty run and of the healthy run at the same instants after the onset: a fault the tip
    never shows (below UNSEEN: a blocked tube or an overvoltage while the valves hold the air and the pumps are
    off, a segment stuck where it rests) is not observable by any monitor of the tip."""

    mode: tuple
    onset: float
    series: dict
    tip_effect: float

    @property
    def observable(self) -> bool:
        return self.tip_effect >= UNSEEN


def tip_effect(healthy: dict, branch: dict) -> float:
    """The largest distance (m) between the branch's true tip positions and the healthy run's at its stamps."""
    k = np.clip(np.searchsorted(healthy['t'], branch['t'] - 1e-9), 0, len(healthy['t']) - 1)
    return float(np.max(np.linalg.norm(branch['y_true'][:, :3] - healthy['y_true'][k, :3], axis=1)))


def fault_runs(plan, tasks: list, cache: Path, after: float, seed: int, first_onset: float, log=print) -> dict:
    """Per task, every bank mode (tube blocked and segment stuck on each segment, supply overvoltage) at its full
    magnitude, each at an onset drawn uniformly over one input period (16 s at most) from ``first_onset`` on
    (rng of ``seed`` and the task's index), forked off the task's healthy run on the plan's plant
    (`plant_runs.branches`, mocap seed ``seed``), ``after`` s each: {task name: [`FaultRun`, ...]}, cached in
    ``cache`` (one file per task and seed; a file without the tip effects is simulated again)."""
    out = {}
    for k, task in enumerate(tasks):
        rng = np.random.default_rng([seed, k])
        span = min(task.period, 16.0) if np.isfinite(task.period) else 16.0
        onsets = [float(first_onset + rng.uniform(0, span)) for _ in BANK_MODES]
        path = Path(cache) / f'faults_{task.name}_{seed}.npz'
        if not path.exists() or 'tip_effect' not in np.load(path):
            faults = [fault_of(mode, onset) for mode, onset in zip(BANK_MODES, onsets)]
            healthy, runs = branches(plan, seed, faults, after, Path(cache), program=task.program)
            arrays = {'tip_effect': np.array([tip_effect(healthy, branch) for branch in runs])}
            for j, (branch, onset) in enumerate(zip(runs, onsets)):
                arrays.update({f'{j}_{key}': v for key, v in joined(healthy, branch).items()})
            np.savez(path, onsets=np.array(onsets), **arrays)
        data = dict(np.load(path))
        out[task.name] = [FaultRun(mode, float(data['onsets'][j]),
                                   {key: data[f'{j}_{key}'] for key in ('t', 'u', 't_y', 'y')},
                                   float(data['tip_effect'][j])) for j, mode in enumerate(BANK_MODES)]
        log(f'[fault_recordings] {task.name}: {len(BANK_MODES)} fault runs ready')
    return out


def record(plan: Plan, output: Path, onsets, after: float, seed: int, magnitudes: dict | None = None,
           modes=BANK_MODES, log=print) -> dict:
    """Write one bag per (mode, onset) into ``output`` and its labels.yaml; returns the labels."""
    magnitudes = magnitudes or {}
    keys = [(m, float(onset)) for onset in onsets for m in modes]
    names = [f'{mode_name(m)}_at_{onset:.2f}' for m, onset in keys]
    taken = sorted({n for n in names if (output / n).exists()} | {n for n in names if names.count(n) > 1})
    if taken:                                           # before simulating: a bag is never overwritten
        raise ValueError(f'{output}: a bag per mode and onset, and {", ".join(taken[:3])}'
                         f'{" ..." if len(taken) > 3 else ""} would be written twice: give other onsets '
                         '(e.g. another seed at other onsets) or another --output')
    faults = [fault_of(m, onset, magnitudes.get(m[0], 0.0)) for m, onset in keys]
    with tempfile.TemporaryDirectory() as tmp:
        _, runs = branches(plan, seed, faults, after, Path(tmp), log=log)
    output.mkdir(parents=True, exist_ok=True)
    dt = DriverConfig().dt
    labels = {}
    for (m, onset), name, fault, run in zip(keys, names, faults, runs):
        u, y = samples(run, dt)                 # each command stamped at the start of the step it acted over
        write_bag(output / name, u.t, u.values, y.t, y.values)
        labels[name] = {'type': m[0], **({} if m[1] is None else {'segment': m[1]})}
        log(f'[fault_recordings] wrote {name} (magnitude {fault.magnitude:g})')
    path = output / 'labels.yaml'
    if path.exists():                                   # more runs into a folder: its earlier bags stay labelled
        labels = {**yaml.safe_load(path.read_text())['bags'], **labels}
    path.write_text('# which fault each bag recorded (softfd_identify.model_bank; written by fault_recordings)\n'
                    + yaml.safe_dump({'bags': labels}, sort_keys=False))
    return labels


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='fault_recordings', description=__doc__.splitlines()[0])
    ap.add_argument('--demo', type=Path, required=True, help='a demo output folder (its demo.json: the plan)')
    ap.add_argument('--output', type=Path, required=True, help='folder for the bags and labels.yaml')
    ap.add_argument('--onsets', type=float, nargs='+', required=True, help='sim s at which each mode is forked')
    ap.add_argument('--after', type=float, default=8.0, help='s recorded after each onset')
    ap.add_argument('--seed', type=int, default=7, help='mocap noise seed')
    ap.add_argument('--magnitudes', type=json.loads, default={},
                    help='JSON {type: magnitude}, default each type\'s full fault '
                         f'({ {t.name.lower(): m for t, m in DEFAULT_MAGNITUDE.items()} })')
    args = ap.parse_args(argv)
    try:
        plan = Plan.from_dict(json.loads((args.demo / 'demo.json').read_text())['plan'])
        if not (args.after > 0 and min(args.onsets) > 0):
            raise ValueError('--after and every onset must be > 0')
        record(plan, args.output, args.onsets, args.after, args.seed, args.magnitudes,
               log=lambda line: print(line, flush=True))
    except (ValueError, FileNotFoundError, KeyError) as exc:
        print(f'fault_recordings: {exc}', file=sys.stderr)
        return 2
    print(f'wrote {args.output}/labels.yaml')
    return 0


if __name__ == '__main__':
    sys.exit(main())
