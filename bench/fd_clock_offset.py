"""What a clock offset between hosts does to fault detection (issue #18): the mocap host stamps y, the
commanding host stamps u, and fd_monitor applies the command in force at each sample's stamp.

    ./softfd exec python bench/fd_clock_offset.py --demo demo_output --duration 150 \
        --json bench/results/fd_clock_offset.json

The demo's plant in one process (`softfd_monitor.plant_runs`): a healthy run of ``--duration`` s and, forked
off it, each of the demo's three fault modes at three onsets one and a half periods apart. Every run is
replayed through the detector with the demo's model and thresholds, the y stamps shifted by each offset
(positive: the mocap host's clock ahead of the commanding host's). Reported per offset: the healthy run's
largest FD signal over its threshold after the warm-up, its alarms, and each fault's detection delay.
Writes the JSON and a PNG (the healthy peak ratio and the delays against the offset).
"""

from __future__ import annotations

import os

os.environ.setdefault('NUMBA_THREADING_LAYER', 'workqueue')   # fork() is unsafe after GNU OpenMP started

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from softfd_identify.training_data import Samples
from softfd_monitor.demo import outputs
from softfd_monitor.fault_detector import DetectorConfig, FaultDetector
from softfd_monitor.fault_recordings import fault_of
from softfd_monitor.plant_runs import PlantRun, branches, joined
from softfd_sim.progress import sim_time_bar
from softfd_sim.sim_bench import write_results
from softfd_sim.sim_driver import DriverConfig

OFFSETS = (-0.05, -0.005, 0.0, 0.005, 0.05)   # s


def replay(model, config: DetectorConfig, s: dict, offset: float, dt: float) -> tuple[list[float], float]:
    """(alarm times, the largest residual / threshold after the warm-up) with y stamped ``offset`` s late."""
    det = FaultDetector(model, config)
    statuses = det.run(Samples(s['t'] - dt, s['u']), Samples(s['t_y'] + offset, s['y']))
    ratios = [np.max(np.asarray(st.residual) / np.asarray(config.thresholds)) for st in statuses
              if st.t >= config.warmup and np.all(np.isfinite(st.residual))]
    return [a.t_d for a in det.alarms], float(max(ratios, default=np.nan))


def plot(path: Path, rows: list) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    offsets = np.array([r['offset'] for r in rows]) * 1e3
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    a.plot(offsets, [r['healthy_peak_ratio'] for r in rows], 'o-')
    a.axhline(1.0, color='r', lw=0.8)
    a.set(xlabel='y stamps late against u (ms)', ylabel='healthy max R / threshold', title='healthy run')
    for kind in rows[0]['delays']:
        worst = [max((d for d in r['delays'][kind] if d is not None), default=np.nan) for r in rows]
        b.plot(offsets, worst, 'o-', label=kind)
    b.set(xlabel='y stamps late against u (ms)', ylabel='worst detection delay (s)', title='faults')
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='fd_clock_offset', description=__doc__.splitlines()[0])
    ap.add_argument('--demo', type=Path, required=True, help='a demo folder (demo.json, model.npz, thresholds.yaml)')
    ap.add_argument('--duration', type=float, default=150.0, help='s of the healthy run')
    ap.add_argument('--seed', type=int, default=41, help='mocap noise seed')
    ap.add_argument('--after', type=float, default=6.0, help='s simulated after each fault onset')
    ap.add_argument('--offsets', type=float, nargs='+', default=list(OFFSETS), help='s')
    ap.add_argument('--json', type=Path, required=True, help='benchmark JSON to write (a PNG beside it)')
    args = ap.parse_args(argv)
    plan, model, config = outputs(args.demo)
    dt, start = DriverConfig().dt, time.monotonic()
    run = PlantRun(plan, args.seed)
    with sim_time_bar(round(args.duration / dt), 'healthy', dt) as bar:
        while run.time < args.duration - 1e-9:
            run.step()
            bar.update(1)
    healthy = run.arrays()
    onsets = [plan.onset + k * 1.5 * plan.period for k in range(3)]
    modes = [(kind, None if segment == 'all' else segment) for kind, segment in plan.faults]
    keys = [(m, onset) for m in modes for onset in onsets]
    with tempfile.TemporaryDirectory() as tmp:
        base, runs = branches(plan, args.seed + 1, [fault_of(m, onset) for m, onset in keys], args.after, Path(tmp),
                              log=lambda s: print(s, flush=True))
    rows = []
    for offset in args.offsets:
        alarms, peak = replay(model, config, healthy, offset, dt)
        delays = {m[0]: [] for m in modes}
        for (m, onset), branch in zip(keys, runs):
            times, _ = replay(model, config, joined(base, branch), offset, dt)
            after = [t for t in times if t >= onset]
            early = [t for t in times if t < onset]                  # a false alarm before the onset: no delay
            delays[m[0]].append(None if not after or early else round(float(after[0] - onset), 3))
        rows.append({'offset': offset, 'healthy_alarms': len(alarms), 'healthy_peak_ratio': round(peak, 3),
                     'delays': delays})
        print(f'offset {offset * 1e3:+6.1f} ms: healthy peak {peak:.3f} of a threshold, {len(alarms)} alarm(s); '
              + '; '.join(f'{k} {v}' for k, v in delays.items()), flush=True)
    write_results(args.json, 'fd_clock_offset', rows, demo=str(args.demo), healthy_duration=args.duration,
                  seed=args.seed, onsets=onsets, thresholds=list(config.thresholds),
                  wall_time=round(time.monotonic() - start, 1))
    plot(args.json.with_suffix('.png'), rows)
    print(f'wrote {args.json} and {args.json.with_suffix(".png")}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
