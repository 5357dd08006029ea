"""``calibrate_thresholds``: FD thresholds rho_bar_i from healthy runs (paper Section V-B).

    calibrate_thresholds model.npz bags/healthy1 bags/healthy2 ... --margin 1.5 --output thresholds.yaml

Each bag is replayed through the fault detector (`fault_detector`, the
node's own code) with no thresholds; the largest FD signal of each channel
after the warm-up (the observer's start-up transient) over all bags, times
``margin``, is that channel's threshold. Reported: the largest healthy
residual, the threshold and the margin per channel, and, with two or more
bags, leave-one-out: thresholds from all bags but one against the one left
out, the margin a healthy run not seen in calibration actually gets. The
output is a ROS parameter file for fd_monitor (``--params-file``).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace

import numpy as np
import yaml

from softfd_identify import training_data
from softfd_identify.model import ConstantModel
from softfd_monitor.fault_detector import MONITORING, DetectorConfig, FaultDetector
from softfd_sim.npz_io import FileFormatError


def healthy_peaks(model, runs: list, config: DetectorConfig) -> np.ndarray:
    """(runs, p): the largest FD signal per channel after the warm-up in each healthy run ((u, y) Samples)."""
    p = model.C_r.shape[0]
    unlimited = replace(config, thresholds=(np.inf,) * p)
    peaks = []
    for u, y in runs:
        statuses = [s for s in FaultDetector(model, unlimited).run(u, y) if s.state == MONITORING]
        if not statuses:
            raise ValueError('a healthy run is no longer than the warm-up: nothing to calibrate on')
        peaks.append(np.max([s.residual for s in statuses], axis=0))
    return np.asarray(peaks)


def calibrate(model, runs: list, config: DetectorConfig, margin: float = 1.5) -> dict:
    """Thresholds = margin x the largest healthy FD signal; with leave-one-out margins (see the docstring)."""
    if not margin > 1:
        raise ValueError(f'margin must be > 1, got {margin}')
    peaks = healthy_peaks(model, runs, config)
    worst = peaks.max(axis=0)
    # a channel whose healthy FD signal is exactly 0 (it never moved) cannot be thresholded: not used
    thresholds = np.where(worst > 0, margin * worst, np.inf)
    result = {'thresholds': thresholds.tolist(), 'healthy_peak': worst.tolist(), 'margin': margin,
              'runs': len(runs), 'model_id': model.model_id, 'window_length': config.window_length,
              'warmup': config.warmup, 'observer_gain': config.observer_gain}
    if len(runs) >= 2:
        with np.errstate(divide='ignore', invalid='ignore'):
            held_out = [margin * np.delete(peaks, k, axis=0).max(axis=0) / peaks[k] for k in range(len(runs))]
        loo = np.nanmin(np.where(np.isnan(held_out), np.inf, held_out), axis=0)
        result['leave_one_out_margin'] = loo.tolist()       # < 1 would have been a false alarm
    return result


def main(argv=None) -> int:
    d = DetectorConfig()
    ap = argparse.ArgumentParser(prog='calibrate_thresholds', description=__doc__.splitlines()[0])
    ap.add_argument('model')
    ap.add_argument('bags', nargs='+', help='healthy-run bags (actuator_cmd, end_effector)')
    ap.add_argument('--margin', type=float, default=1.5, help='threshold / largest healthy FD signal (> 1)')
    ap.add_argument('--window-length', type=float, default=d.window_length, help='T, s')
    ap.add_argument('--observer-gain', type=float, default=d.observer_gain)
    ap.add_argument('--warmup', type=float, default=d.warmup, help='s excluded at the start of each run')
    ap.add_argument('--output', required=True, help='fd_monitor parameter YAML to write')
    ap.add_argument('--json', help='also write the report as JSON')
    args = ap.parse_args(argv)
    config = DetectorConfig(window_length=args.window_length, observer_gain=args.observer_gain, warmup=args.warmup)
    try:
        model = ConstantModel.load(args.model)
        runs = []
        for bag in args.bags:
            samples = training_data.read_bag(bag)
            runs.append((samples['u'], samples['y']))
        report = calibrate(model, runs, config, args.margin)
    except (ValueError, FileNotFoundError, FileFormatError) as exc:
        print(f'calibrate_thresholds: {exc}', file=sys.stderr)
        return 2
    report['bags'] = [str(b) for b in args.bags]
    params = {'fd_monitor': {'ros__parameters': {
        'thresholds': [float(x) for x in report['thresholds']], 'window_length': config.window_length,
        'observer_gain': config.observer_gain, 'warmup': config.warmup}}}
    header = (f'# fd_monitor thresholds from {len(args.bags)} healthy run(s), margin {args.margin:g} over the largest\n'
              f'# healthy FD signal, model {model.model_id[:12]}; written by calibrate_thresholds\n')
    with open(args.output, 'w') as f:
        f.write(header + yaml.safe_dump(params, sort_keys=False))
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(report, f, indent=1)
    print('channel   healthy peak     threshold    leave-one-out margin')
    for i, name in enumerate(('x', 'y', 'z', 'vx', 'vy', 'vz')[:len(report['thresholds'])]):
        loo = report.get('leave_one_out_margin')
        print(f'{name:7s} {report["healthy_peak"][i]:13.4g} {report["thresholds"][i]:13.4g}'
              + (f' {loo[i]:12.2f}' if loo else '            -'))
    unused = [i for i, x in enumerate(report['thresholds']) if np.isinf(x)]
    if unused:
        print(f'warning: channel(s) {unused} had no healthy residual at all: not used for detection')
    print(f'wrote {args.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
