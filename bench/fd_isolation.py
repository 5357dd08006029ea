"""Fault isolation by the model bank on held-out runs: the confusion matrix of mode and segment.

    ./softfd exec python bench/fd_isolation.py --demo demo_output --bank demo_output/bank --seeds 21 22 \
        --draws 3 --json bench/results/fd_isolation.json

For every mocap seed (a healthy run of the demo's plan in one process, `softfd_monitor.plant_runs`), each
of the bank's seven fault modes is forked off at ``--draws`` random onsets (uniform after the warm-up)
with a random magnitude (a tube 70-100 % blocked, the supply x1.3-1.5, a segment held fully), none of
them the bank's training runs (other seeds, onsets and magnitudes). Each run is replayed through the
detector with the demo's model and thresholds and the bank's `FaultIsolator` (the offline replay the
monitor's code gives, commands by stamp); also ``--unknown`` runs of a mode the bank was not trained on
(a half-blocked tube, magnitude 0.5), and the healthy runs themselves (no alarm may be given a
diagnosis). Each run is replayed with the bank alone (the prototype has no pressure sensors), and with
the chamber pressures the simulator reports (`held_segment`: a stuck segment's segment), exact or with a
sensor's noise (``--pressure-noise``). Writes the JSON and a PNG of the confusion matrices (true mode
against the answer), one per evidence set.
"""

from __future__ import annotations

import os

os.environ.setdefault('NUMBA_THREADING_LAYER', 'workqueue')   # fork() is unsafe after GNU OpenMP started

import argparse
import json
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from softfd_identify.model_bank import SEGMENTED, ModelBank, mode_name
from softfd_identify.training_data import Samples
from softfd_monitor.demo import Plan, outputs
from softfd_monitor.fault_detector import DetectorConfig, FaultDetector
from softfd_monitor.fault_isolator import FaultIsolator, IsolatorConfig
from softfd_monitor.fault_recordings import BANK_MODES, fault_of
from softfd_monitor.plant_runs import branches, joined
from softfd_sim.sim_bench import write_results
from softfd_sim.sim_driver import DriverConfig

MAGNITUDE = {'tube_blocked': (0.7, 1.0), 'segment_stuck': (1.0, 1.0), 'supply_overvoltage': (1.3, 1.5)}
UNKNOWN_MODE = ('tube_blocked', 0)


def replay(model, config: DetectorConfig, bank: ModelBank, iso: IsolatorConfig, s: dict, dt: float,
           pressure_noise: float | None = None, seed: int = 0):
    """(the first alarm's t_d or None, its diagnosis or None, the detector) over the series ``s``; with a
    ``pressure_noise`` (Pa, standard deviation: a sensor's; 0 the simulator's exact values) the chamber
    pressures ``s['p']`` too, stamped at the step ends as fem_sim's actuator_state."""
    isolator = FaultIsolator(bank.entries, config.thresholds, config.observer_gain, iso)
    det = FaultDetector(model, config, isolator)
    p = None if pressure_noise is None else \
        Samples(s['t'], s['p'] + np.random.default_rng(seed).normal(0.0, pressure_noise, s['p'].shape))
    det.run(Samples(s['t'] - dt, s['u']), Samples(s['t_y'], s['y']), p)
    alarm = det.alarms[0] if det.alarms else None
    diagnosis = next((d for d in isolator.diagnoses if alarm and d.alarm_id == alarm.alarm_id), None)
    return (alarm.t_d if alarm else None), diagnosis, det


def simulated(plan: Plan, seed: int, faults: list, after: float, cache: Path | None):
    """The healthy run and the faulty branches of one seed, from ``cache``/seed_<seed>.npz when it holds the
    same faults (then no simulation: the decision's parameters can be studied on the same runs)."""
    path = None if cache is None else cache / f'seed_{seed}.npz'
    key = np.array([[f.type, f.segment, f.magnitude, f.onset] for f in faults] + [[after, 0, 0, 0]])
    if path is not None and path.exists():
        data = np.load(path)
        if data['key'].shape == key.shape and np.allclose(data['key'], key) and 'healthy/p' in data.files:
            unpack = lambda prefix: {k[len(prefix):]: data[k] for k in data.files if k.startswith(prefix)}  # noqa: E731
            return unpack('healthy/'), [unpack(f'run{i}/') for i in range(len(faults))]
    with tempfile.TemporaryDirectory() as tmp:
        healthy, runs = branches(plan, seed, faults, after, Path(tmp), log=lambda s: print(s, flush=True))
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, key=key, **{f'healthy/{k}': v for k, v in healthy.items()},
                 **{f'run{i}/{k}': v for i, run in enumerate(runs) for k, v in run.items()})
    return healthy, runs


def plot(path: Path, labels: list, matrices: dict) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    rows, cols = labels[0], labels[1]
    width, height = 1.0 + 0.75 * len(cols), 1.0 + 0.6 * len(rows)
    fig, axes = plt.subplots(1, len(matrices), figsize=(len(matrices) * width, height), squeeze=False)
    for ax, (name, matrix) in zip(axes[0], matrices.items()):
        ax.imshow(matrix / np.maximum(matrix.sum(axis=1, keepdims=True), 1), cmap='Blues', vmin=0, vmax=1)
        for i in range(len(rows)):
            for j in range(len(cols)):
                if matrix[i, j]:
                    ax.text(j, i, str(matrix[i, j]), ha='center', va='center', fontsize=9)
        ax.set_xticks(range(len(cols)), cols, rotation=45, ha='right', fontsize=8)
        ax.set_yticks(range(len(rows)), rows, fontsize=8)
        ax.set_xlabel('isolated as')
        ax.set_ylabel('true fault')
        ax.set_title(f'held-out runs: {name}', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def summarised(cases: list, rows: list, cols: list) -> tuple[dict, np.ndarray]:
    """(the summary, the confusion matrix) of one evidence set's cases."""
    matrix = np.zeros((len(rows), len(cols)), int)
    for c in cases:
        col = 'no alarm' if c['t_d'] is None and c['true'] == 'none' else \
            'not detected' if c['t_d'] is None else (c['isolated'] or 'unknown')
        matrix[rows.index(c['true']), cols.index(col)] += 1
    known = [c for c in cases if c['true'] in cols[:7]]
    correct = [c for c in known if c['isolated'] == c['true']]
    in_time = [c for c in correct if c['after_detection'] <= 3.0]
    kind = lambda name: name.rsplit('_', 1)[0] if name[-1].isdigit() else name   # noqa: E731
    typed = [c for c in known if c['isolated'] and c['isolated'] != 'unknown' and kind(c['isolated']) == kind(c['true'])]
    stuck = [c for c in known if c['true'].startswith('segment_stuck')]
    summary = {'runs': len(known), 'correct': len(correct), 'correct_within_3_s': len(in_time),
               'type_correct': len(typed), 'type_only': sum(1 for c in typed if c['isolated'] in SEGMENTED),
               'wrong_segment': sum(1 for c in typed if c['isolated'] != c['true'] and c['isolated'] not in SEGMENTED),
               'wrong': sum(1 for c in known if c['isolated'] not in (None, 'unknown') and c not in typed),
               'accuracy': len(correct) / max(len(known), 1),
               'stuck_correct': sum(1 for c in stuck if c['isolated'] == c['true']), 'stuck_runs': len(stuck),
               'median_after_detection': float(np.median([c['after_detection'] for c in correct])) if correct else None,
               'worst_after_detection': max((c['after_detection'] for c in correct), default=None),
               'healthy_diagnosed': sum(1 for c in cases if c['true'] == 'none' and c['isolated'] is not None),
               'unknown_mode_answers': [c['isolated'] for c in cases if c['true'].startswith('half_')]}
    return summary, matrix


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='fd_isolation', description=__doc__.splitlines()[0])
    ap.add_argument('--demo', type=Path, required=True, help='a demo folder (demo.json, model.npz, thresholds.yaml)')
    ap.add_argument('--bank', type=Path, required=True, help='the model bank folder (train_bank)')
    ap.add_argument('--seeds', type=int, nargs='+', default=[21, 22], help='mocap seeds: one healthy run each')
    ap.add_argument('--draws', type=int, default=3, help='random onsets and magnitudes per mode and seed')
    ap.add_argument('--unknown', type=int, default=2, help='half-blocked tube runs per seed (not in the bank)')
    ap.add_argument('--after', type=float, default=5.0, help='s simulated after each onset')
    ap.add_argument('--json', type=Path, required=True, help='benchmark JSON to write (a PNG beside it)')
    ap.add_argument('--cache', type=Path, help='folder keeping the simulated runs per seed (reused when the same)')
    ap.add_argument('--pressure-noise', type=float, nargs='*', default=[0.0],
                    help='Pa: one evidence set with the chamber pressures per value (their sensor noise)')
    ap.add_argument('--no-bank-alone', action='store_true', help='no set with the bank alone')
    for name, value in asdict(IsolatorConfig()).items():
        ap.add_argument(f'--{name}', type=float, default=value, help=f'isolation {name} (default {value:g})')
    args = ap.parse_args(argv)
    plan, model, config = outputs(args.demo)
    iso = IsolatorConfig(**{name: getattr(args, name) for name in asdict(IsolatorConfig())})
    bank = ModelBank.load(args.bank)
    dt = DriverConfig().dt
    rng = np.random.default_rng(args.seeds[0])
    earliest, latest = plan.warmup + 1.0, plan.warmup + 2 * plan.period
    # what isolates: the bank's scores alone (the prototype: no pressure sensors), or with the chamber pressures
    evidence = ({} if args.no_bank_alone else {'the bank': None}) | \
        {f'the bank and the chamber pressures ({"exact" if n == 0 else f"{n:g} Pa noise"})': n
         for n in args.pressure_noise}
    cases, start = {name: [] for name in evidence}, time.monotonic()
    for seed in args.seeds:
        draws = [(m, float(rng.uniform(earliest, latest)), float(rng.uniform(*MAGNITUDE[m[0]])))
                 for m in BANK_MODES for _ in range(args.draws)]
        draws += [(UNKNOWN_MODE, float(rng.uniform(earliest, latest)), 0.5) for _ in range(args.unknown)]
        faults = [fault_of(m, onset, magnitude) for m, onset, magnitude in draws]
        healthy, runs = simulated(plan, seed, faults, args.after, args.cache)
        for name, noise in evidence.items():
            t_d, diagnosis, _ = replay(model, config, bank, iso, healthy, dt, noise, 1000 * seed)
            cases[name].append({'seed': seed, 'true': 'none', 'onset': None, 'magnitude': None,
                                't_d': t_d, 'isolated': None if diagnosis is None else
                                (mode_name(diagnosis.mode) if diagnosis.mode else 'unknown'), 'at': None})
        for k, ((m, onset, magnitude), fault, run) in enumerate(zip(draws, faults, runs), start=1):
            answers = []
            for name, noise in evidence.items():
                t_d, diagnosis, _ = replay(model, config, bank, iso, joined(healthy, run), dt, noise,
                                           1000 * seed + k)       # each run its own pressure-noise draw
                unseen = magnitude == 0.5 and m == UNKNOWN_MODE
                answer = None if diagnosis is None else (mode_name(diagnosis.mode) if diagnosis.mode else 'unknown')
                cases[name].append({
                    'seed': seed, 'true': ('half_' if unseen else '') + mode_name(m), 'onset': round(onset, 3),
                    'magnitude': round(fault.magnitude, 3), 't_d': t_d, 'isolated': answer,
                    'at': None if diagnosis is None else round(diagnosis.at, 3),
                    'after_detection': None if diagnosis is None else round(diagnosis.at - diagnosis.t_d, 3),
                    'ratio': None if diagnosis is None else round(diagnosis.ratio, 3),
                    'evidence': None if diagnosis is None else diagnosis.evidence,
                    'scores': None if diagnosis is None else np.round(diagnosis.scores, 3).tolist()})
                answers.append(f'{answer} {"" if diagnosis is None else f"at +{diagnosis.at - diagnosis.t_d:.2f} s"}')
            print(f'[fd_isolation] seed {seed} {cases[name][-1]["true"]:22s} onset {onset:6.2f} magnitude '
                  f'{fault.magnitude:.2f}: detected {"-" if t_d is None else f"{t_d - onset:.2f} s"}, isolated as '
                  + ' | '.join(answers), flush=True)
    # the confusion matrix over the bank's modes (the half-blocked tube and healthy rows beside)
    rows = [mode_name(m) for m in BANK_MODES] + [f'half_{mode_name(UNKNOWN_MODE)}', 'none']
    cols = [mode_name(m) for m in BANK_MODES] + ['tube_blocked', 'segment_stuck', 'unknown', 'not detected',
                                                 'no alarm']     # (the type alone: its segment not told apart)
    sets = {name: summarised(cases[name], rows, cols) for name in evidence}
    wall = time.monotonic() - start
    for name, (summary, _) in sets.items():
        print(name, json.dumps(summary, indent=1))
    write_results(args.json, 'fd_isolation', [{**c, 'set': name} for name in evidence for c in cases[name]],
                  demo=str(args.demo), bank=str(args.bank), isolator=asdict(iso), detector=config.__dict__, seeds=args.seeds,
                  draws=args.draws, wall_time=wall,
                  sets={name: {'pressure_noise': evidence[name], 'summary': summary,
                               'confusion': {'rows': rows, 'columns': cols, 'matrix': matrix.tolist()}}
                            for name, (summary, matrix) in sets.items()})
    plot(args.json.with_suffix('.png'), (rows, cols), {name: matrix for name, (_, matrix) in sets.items()})
    print(f'wrote {args.json} and {args.json.with_suffix(".png")}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
