"""Fault detection as a lab meets it: long healthy runs and many fault runs through the real nodes.

    ./softfd exec python bench/fd_soak.py --demo demo_output --output soak [--healthy 600 300 300 300 300] \
        [--seeds 5] --json bench/results/fd_soak.json

Uses a demo's model and thresholds (``demo --output demo_output`` first) and the plan that demo ran (its
``demo.json``: plant, input, mocap noise, velocity window, warm-up). Every run goes through
`ros_scenario.run_scenario` (fem_sim, mocap_state, fd_monitor, excitation as processes over DDS, sim time
as fast as the machine allows):

- healthy runs of the given durations, each with its own seed: false alarms, gaps and samples lost;
- ``--seeds`` runs of each fault mode, with seeds, onsets (anywhere from the warm-up's end + one period to
  8 s before the end) and magnitudes (tube 70-100 % blocked, overvoltage x1.3-1.5, segments drawn) varied:
  detection delays, median and worst, against the paper's.

Reported beside them: the false-alarm rate the thresholds predict (calibration.json) against the one
observed (alarms per healthy hour, with its 95 % upper bound when none was seen: 3 / hours). Writes the
benchmark JSON and a PNG of the delays.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from softfd_monitor.demo import PAPER_DELAY, Demo, Plan
from softfd_monitor.ros_scenario import interruptible
from softfd_sim.sim_bench import write_results

MAGNITUDES = {'tube_blocked': (0.7, 1.0), 'segment_stuck': (1.0, 1.0), 'supply_overvoltage': (1.3, 1.5)}


def fault_cases(plan: Plan, seeds: int, duration: float, rng) -> list[dict]:
    cases = []
    for kind, (lo, hi) in MAGNITUDES.items():
        for k in range(seeds):
            segment = 'all' if kind == 'supply_overvoltage' else int(rng.integers(3))
            onset = float(np.round(rng.uniform(plan.warmup + plan.period, duration - 8.0), 2))
            cases.append({'type': kind, 'segment': segment, 'magnitude': float(np.round(rng.uniform(lo, hi), 3)),
                          'at': onset, 'seed': 100 + len(cases)})
    return cases


def plot(path: Path, faults: list[dict]) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    kinds = list(MAGNITUDES)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for i, kind in enumerate(kinds):
        delays = [f['delay'] for f in faults if f['type'] == kind and f['delay'] is not None]
        ax.plot(np.full(len(delays), i) + np.linspace(-0.15, 0.15, len(delays)), delays, 'o', color='C0')
        ax.plot([i - 0.3, i + 0.3], [PAPER_DELAY[kind]] * 2, '-', color='C3', label='paper' if i == 0 else None)
    ax.set_xticks(range(len(kinds)), [k.replace('_', ' ') for k in kinds])
    ax.set_ylabel('detection delay (s)')
    ax.set_title('fault detection through the nodes: each run, and the paper')
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='fd_soak', description=__doc__.splitlines()[0])
    ap.add_argument('--demo', required=True, help='a demo output folder (model.npz, thresholds.yaml, calibration.json)')
    ap.add_argument('--output', required=True, help='folder for the runs')
    ap.add_argument('--healthy', type=float, nargs='*', default=[600.0, 300.0, 300.0, 300.0, 300.0],
                    help='durations of the healthy runs, s of sim time')
    ap.add_argument('--seeds', type=int, default=5, help='runs per fault mode')
    ap.add_argument('--fault-duration', type=float, default=30.0)
    ap.add_argument('--json', help='benchmark JSON to write')
    args = ap.parse_args(argv)
    interruptible()
    demo_folder = Path(args.demo).resolve()
    model, thresholds = demo_folder / 'model.npz', demo_folder / 'thresholds.yaml'
    for f in (model, thresholds, demo_folder / 'demo.json'):
        if not f.exists():
            print(f'fd_soak: {f} missing: run the demo first', file=sys.stderr)
            return 2
    calibration = json.loads((demo_folder / 'calibration.json').read_text())
    plan = Plan.from_dict(json.loads((demo_folder / 'demo.json').read_text())['plan'])
    runner = Demo(plan, Path(args.output))
    start = time.monotonic()
    healthy = []
    for k, duration in enumerate(args.healthy):
        r = runner.run(f'healthy_{k + 1}', plan.scenario(200 + k, duration, str(model), thresholds=str(thresholds)))
        healthy.append({'seed': 200 + k, 'duration': duration, 'false_alarms': r['false_alarms'],
                        'gaps': r['gaps'], 'samples_lost': r['samples_lost'], 'wall_time': r['wall_time']})
        print(f'healthy {duration:g} s: false alarms {r["false_alarms"]}, samples lost {r["samples_lost"]}', flush=True)
    faults = []
    for case in fault_cases(plan, args.seeds, args.fault_duration, np.random.default_rng(0)):
        doc = plan.scenario(case['seed'], args.fault_duration, str(model), thresholds=str(thresholds))
        doc['faults'] = [{k: case[k] for k in ('type', 'segment', 'magnitude', 'at')}]
        r = runner.run(f'{case["type"]}_{case["seed"]}', doc)
        f = r['faults'][0]
        faults.append({**case, 'delay': f['delay'], 'false_alarms': r['false_alarms'], 'samples_lost': r['samples_lost']})
        print(f'{case["type"]} seg {case["segment"]} x{case["magnitude"]} at {case["at"]} s: delay {f["delay"]}', flush=True)
    hours = sum(h['duration'] for h in healthy) / 3600.0
    alarms = sum(len(h['false_alarms']) for h in healthy) + sum(len(f['false_alarms']) for f in faults)
    monitored_hours = hours + sum(f['at'] - plan.warmup for f in faults) / 3600.0
    summary = {'healthy_hours': hours, 'monitored_hours': monitored_hours, 'false_alarms': alarms,
               'observed_rate_per_hour': alarms / monitored_hours,
               'observed_rate_upper_95': (3.0 if alarms == 0 else np.nan) / monitored_hours,
               'predicted_rate_per_hour': calibration['predicted_rate_per_hour'],
               'samples_lost': sum(sum(v or 0 for v in h['samples_lost'].values()) for h in healthy + faults),
               'delays': {}}
    for kind in MAGNITUDES:
        d = [f['delay'] for f in faults if f['type'] == kind]
        found = [x for x in d if x is not None]
        summary['delays'][kind] = {'runs': len(d), 'detected': len(found), 'paper': PAPER_DELAY[kind],
                                   'median': float(np.median(found)) if found else None,
                                   'worst': max(found) if found else None}
    summary['wall_time'] = time.monotonic() - start
    print(json.dumps(summary, indent=1))
    plot(Path(args.output) / 'delays.png', faults)
    if args.json:
        write_results(args.json, 'fd_soak', [{'case': 'healthy', **h} for h in healthy]
                      + [{'case': 'fault', **f} for f in faults], summary=summary, demo=str(demo_folder),
                      thresholds_note=calibration.get('thresholds_note') or '')
    return 0


if __name__ == '__main__':
    sys.exit(main())
