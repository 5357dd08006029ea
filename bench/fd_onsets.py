"""Detection delay against the fault's onset over one input period: the detector, and an exact model.

    ./softfd exec python bench/fd_onsets.py --demo demo_output [--seed 1] [--step 0.5] [--gains 2 4 8] \
        --json bench/results/fd_onsets.json

A fault's detection delay depends on where in the input's cycle it begins: a blocked tube changes
nothing while its pump would have moved little air. This runs a demo's plan (its ``demo.json``) in
one process on the nodes' own cores (`SimDriver`: fem_sim's simulator and mocap; `EndEffectorEstimator`:
mocap_state; `FaultDetector`: fd_monitor), one healthy run, and off it one run per fault mode and
onset, every ``--step`` s over one input period after the warm-up's end plus a period
(`softfd_monitor.plant_runs.branches`: forked at each onset, the child injects the fault and runs
``--after`` s). For each observer gain, the demo's model gets
thresholds calibrated as the demo does (rate rule, the demo's calibration runs), and each run gives

- the detector's delay (the live node's code, replayed with the commands by stamp);
- the exact model's delay: the first time the FD signal of the true outputs, ||y_fault - y_healthy||_1
  over T, exceeds a threshold. That is a detector whose model is exact, run open loop on noise-free
  measurements, at the same thresholds: a reference for how much of a delay is the fault's own
  slowness to change the output rather than the model's error (not a strict bound: the observer's
  output injection reacts to how fast y departs from the model and can be a little faster).

Writes the benchmark JSON and a PNG (delay against onset per mode, the faulty segment's command beside).
"""

from __future__ import annotations

import os

os.environ.setdefault('NUMBA_THREADING_LAYER', 'workqueue')   # fork() is unsafe after GNU OpenMP started

import argparse
import json
import sys
import tempfile
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from softfd_identify.training_data import Samples
from softfd_identify.model import ConstantModel
from softfd_monitor.calibrate import calibrate
from softfd_monitor.demo import PAPER_DELAY, Plan, calibration_samples
from softfd_monitor.fault_detector import FAULT, DetectorConfig, FaultDetector
from softfd_monitor.l1_window import SlidingL1Norm
from softfd_monitor.plant_runs import branches, joined
from softfd_sim.faults import SEGMENT_ALL, Fault, FaultType
from softfd_sim.sim_bench import write_results
from softfd_sim.sim_driver import DriverConfig

def simulate(plan: Plan, seed: int, onsets: np.ndarray, after: float, folder: Path) -> tuple[dict, dict]:
    """The healthy run and {(mode, onset): the faulty run's series from its onset on}."""
    keys = [(kind, float(onset), segment) for onset in onsets for kind, segment in plan.faults]
    faults = [Fault(FaultType.parse(kind), SEGMENT_ALL if segment == 'all' else int(segment), 0.0, onset)
              for kind, onset, segment in keys]
    healthy, runs = branches(plan, seed, faults, after, folder, log=lambda line: print(line, flush=True))
    return healthy, {(kind, onset): run for (kind, onset, _), run in zip(keys, runs)}


def replay(model, config: DetectorConfig, s: dict, dt: float) -> tuple[float | None, np.ndarray]:
    """(stamp of the first alarm or None, the largest FD signal / threshold per channel while monitoring).

    `FaultDetector.run`, the offline replay calibration uses; u_applied over the step that ended at t is
    the command stamped at the step's start, as fem_sim applies it."""
    det = FaultDetector(model, config)
    statuses = det.run(Samples(s['t'] - dt, s['u']), Samples(s['t_y'], s['y']))
    peak = np.zeros(len(det.thresholds))
    for status in statuses:
        if status.state == FAULT:
            return status.t, peak
        if status.t >= config.warmup:
            peak = np.maximum(peak, status.residual / det.thresholds)
    return None, peak


def exact_model_delay(healthy: dict, branch: dict, onset: float, thresholds: np.ndarray, T: float,
                      dt: float) -> float | None:
    """First time after the onset that the FD signal of y_true fault - y_true healthy (the detector's own
    `SlidingL1Norm` over T; zero before the branch starts) exceeds a threshold."""
    i = np.searchsorted(healthy['t'], branch['t'][0] - 1e-9)
    n = min(len(branch['t']), len(healthy['t']) - i)
    norm = SlidingL1Norm(T, len(thresholds))
    norm.update(branch['t'][0] - dt, np.zeros(len(thresholds)))
    for t, r in zip(branch['t'][:n], branch['y_true'][:n] - healthy['y_true'][i:i + n]):
        if np.any(norm.update(t, r) > thresholds):
            return float(t - onset)
    return None


def plot(path: Path, modes: list, onsets: np.ndarray, results: dict, healthy: dict, plan: Plan) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(modes), 1, figsize=(7, 2.6 * len(modes)), sharex=True, squeeze=False)
    for ax, (kind, segment) in zip(axes[:, 0], modes):
        for n, (gain, r) in enumerate(results.items()):
            d = [np.nan if x is None else x for x in r['delays'][kind]]
            e = [np.nan if x is None else x for x in r['exact_model_delays'][kind]]
            ax.plot(onsets, d, 'o-', color=f'C{n}', label=f'detector, gain {gain:g}')
            ax.plot(onsets, e, ':', color=f'C{n}', label=f'exact model, gain {gain:g} thresholds')
        ax.axhline(PAPER_DELAY[kind], color='k', lw=0.8, ls='--', label='paper')
        ax.set_ylabel('delay (s)')
        ax.set_title(f'{kind.replace("_", " ")} (segment {segment})', fontsize=9)
        if segment != 'all':
            twin = ax.twinx()
            twin.plot(healthy['t'], healthy['u'][:, int(segment)], color='0.7', lw=0.8)
            twin.set_ylabel(f'u{segment} (healthy run)', color='0.5')
            twin.set_ylim(-1.05, 1.05)
    axes[0, 0].legend(fontsize=7, ncol=2)
    axes[-1, 0].set_xlabel('onset (s of sim time)')
    axes[-1, 0].set_xlim(onsets[0] - 0.2, onsets[-1] + 0.2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='fd_onsets', description=__doc__.splitlines()[0])
    ap.add_argument('--demo', required=True, help='a demo output folder (demo.json, model.npz, runs/calibration/)')
    ap.add_argument('--seed', type=int, default=1, help='mocap noise seed of the runs')
    ap.add_argument('--step', type=float, default=0.5, help='s between onsets')
    ap.add_argument('--after', type=float, default=4.0, help='s simulated after each onset')
    ap.add_argument('--gains', type=float, nargs='+', default=[2.0], help='observer gains (1/s) to compare')
    ap.add_argument('--json', help='benchmark JSON to write (a PNG beside it)')
    args = ap.parse_args(argv)
    folder = Path(args.demo).resolve()
    plan = Plan.from_dict(json.loads((folder / 'demo.json').read_text())['plan'])
    model = ConstantModel.load(folder / 'model.npz')
    calibration = calibration_samples(folder)
    if not calibration:
        print(f'fd_onsets: no calibration runs in {folder / "runs" / "calibration"}', file=sys.stderr)
        return 2
    first = plan.warmup + plan.period
    onsets = np.round(np.arange(first, first + plan.period + 1e-9, args.step), 3)
    dt = DriverConfig().dt
    start = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        healthy, branches = simulate(plan, args.seed, onsets, args.after, Path(tmp))
    sim_wall = time.monotonic() - start
    results = {}
    for gain in args.gains:
        config = DetectorConfig(observer_gain=gain, warmup=plan.warmup)
        report = calibrate(model, calibration, config, rule='rate', rate=plan.false_alarm_rate, block=plan.block)
        config = replace(config, thresholds=tuple(report['thresholds']))
        th = np.asarray(report['thresholds'])
        _, peak = replay(model, config, healthy, dt)
        r = {'thresholds': th.tolist(), 'predicted_rate_per_hour': report['predicted_rate_per_hour'],
             'healthy_peak_ratio': peak.tolist(), 'delays': {}, 'exact_model_delays': {}, 'summary': {}}
        for kind, _ in plan.faults:
            delays, exact = [], []
            for onset in onsets:
                branch = branches[(kind, float(onset))]
                t_d, _ = replay(model, config, joined(healthy, branch), dt)
                delays.append(None if t_d is None else round(float(t_d - onset), 3))
                e = exact_model_delay(healthy, branch, onset, th, config.window_length, dt)
                exact.append(None if e is None else round(float(e), 3))
            r['delays'][kind], r['exact_model_delays'][kind] = delays, exact
            seen = [d for d in delays if d is not None]
            r['summary'][kind] = {'onsets': len(onsets), 'detected': len(seen),
                                  'early': int(sum(d < 0 for d in seen)),
                                  'median': float(np.median(seen)) if seen else None,
                                  'worst': max(seen) if len(seen) == len(onsets) else None,
                                  'exact_model_worst': max((e for e in exact if e is not None), default=None),
                                  'paper': PAPER_DELAY[kind]}
        results[gain] = r
        print(f'gain {gain:g}: thresholds {np.round(th * 1e3, 3).tolist()} mm, mm/s; largest healthy FD signal / '
              f'threshold {peak.max():.2f}', flush=True)
        for kind, s in r['summary'].items():
            print(f'  {kind:20s} detected {s["detected"]}/{s["onsets"]} (early {s["early"]}), median '
                  f'{s["median"]} s, worst {s["worst"]} s; exact model worst {s["exact_model_worst"]} s; '
                  f'paper {s["paper"]} s', flush=True)
    if args.json:
        out = Path(args.json)
        write_results(out, 'fd_onsets', [{'observer_gain': g, **r} for g, r in results.items()], demo=str(folder),
                      plan=asdict(plan), seed=args.seed, onsets=onsets.tolist(), after=args.after,
                      simulation_wall_time=sim_wall)
        plot(out.with_suffix('.png'), list(plan.faults), onsets, results, healthy, plan)
        print(f'wrote {out} and {out.with_suffix(".png")}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
