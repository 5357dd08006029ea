"""What carries over between tasks: the tip predicted from the chambers' true pressures, on tasks never trained on.

    ./softfd exec python bench/pressure_oracle.py --cache /tmp/repertoire --json bench/results/pressure_oracle.json

The question behind the choice of task patterns (docs/fault_detection.md section 10): a model that holds on
motions it never saw needs an input that determines the trunk's motion whatever the task. The chambers' air is
the candidate (the reduced state of the tip hides it). This bench gives models the simulator's *true* chamber
pressures, which no sensor of the prototype measures (an upper bound on what any estimate of them can do), and
asks how well they predict the tip on the held-out tasks, after fitting on the envelope's nine training tasks
(the runs `bench/task_repertoire.py` caches: ``train_<task>.npz``, ``test_<task>.npz``, with the true tip
``y_true`` and the pressures ``p``):

1. **linear dynamics** y_{k+1} = A y_k + B w_k + c (least squares on the training runs after SETTLE), run open loop
   over 1 s windows from the true state on each held-out task: NRMSE per channel (rms error / the channel's
   standard deviation on that task), with w the commands u, the true pressures p, or both;
2. **a static map** from the true pressures, lagged by tau, to the tip's position (a polynomial of degree 3):
   its rms error in mm;
3. **the pressures from the commands**: the air estimate the monitor's recall runs on the commands
   (`softfd_identify.air_estimate`: the pump law on compliant chambers, the shipped `config/air.yaml`, which is
   the plant's), against the true pressures: rms error over the rms pressure.
"""

from __future__ import annotations

import argparse
import sys
from itertools import combinations_with_replacement
from pathlib import Path

import numpy as np

DT = 0.01
WINDOW = 100                    # samples of an open-loop window (1 s)


def linear_fit(runs: list, inputs, skip: int) -> np.ndarray:
    """theta ((6 + m + 1), 6) of y_{k+1} = [y_k, w_k, 1] theta over the runs' samples from ``skip`` on."""
    X, Y = [], []
    for r in runs:
        y, w = r['y_true'], inputs(r)
        X.append(np.hstack([y[skip - 1:-1], w[skip:], np.ones((len(y) - skip, 1))]))
        Y.append(y[skip:])
    return np.linalg.lstsq(np.vstack(X), np.vstack(Y), rcond=None)[0]


def open_loop_nrmse(theta: np.ndarray, run: dict, inputs, skip: int) -> np.ndarray:
    """(6,) NRMSE of 1 s open-loop windows (every 0.5 s from ``skip`` on) from the true state."""
    y, w, errors = run['y_true'], inputs(run), []
    for k0 in range(skip, len(y) - WINDOW, WINDOW // 2):
        state = y[k0 - 1].copy()
        for k in range(k0, k0 + WINDOW):
            state = np.concatenate([state, w[k], [1.0]]) @ theta
            errors.append(state - y[k])
    return np.sqrt(np.mean(np.square(errors), axis=0)) / y[skip:].std(axis=0)


def polynomial(P: np.ndarray, degree: int) -> np.ndarray:
    cols = [np.ones(len(P))]
    for d in range(1, degree + 1):
        cols += [np.prod(P[:, c], axis=1) for c in combinations_with_replacement(range(P.shape[1]), d)]
    return np.column_stack(cols)


def lagged(x: np.ndarray, tau: float) -> np.ndarray:
    out, s = np.empty_like(x), x[0].copy()
    a = DT / tau if tau else 1.0
    for k in range(len(x)):
        s += a * (x[k] - s)
        out[k] = s
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--cache', required=True, help="bench/task_repertoire.py's folder of runs")
    ap.add_argument('--held-out', type=int, default=8)
    ap.add_argument('--json')
    args = ap.parse_args(argv)
    from softfd_identify import seeds
    from softfd_identify.tasks import TaskEnvelope, default_envelope_path
    from softfd_identify.air_estimate import AirEstimate, default_air_path
    from softfd_monitor.repertoire import SETTLE
    envelope = TaskEnvelope.from_yaml(default_envelope_path())
    cache = Path(args.cache)
    train = [dict(np.load(cache / f'train_{t.name}.npz')) for t in envelope.training()]
    names = [f'test_{s}' for s in seeds.take('test', args.held_out)]
    held = [dict(np.load(cache / f'test_{n}.npz')) for n in names]
    skip = int(SETTLE / DT)
    inputs = {'commands u': lambda r: r['u'], 'true pressures p': lambda r: r['p'] / 1e4,
              'u and p': lambda r: np.hstack([r['u'], r['p'] / 1e4])}
    results = {'linear_open_loop_nrmse': {}, 'static_map_mm': {}, 'pump_estimate': {}}
    for label, w in inputs.items():
        theta = linear_fit(train, w, skip)
        nrmse = np.array([open_loop_nrmse(theta, r, w, skip) for r in held])
        results['linear_open_loop_nrmse'][label] = {'median': np.median(nrmse, axis=0).tolist(),
                                                    'worst': nrmse.max(axis=0).tolist()}
        print(f'[pressure_oracle] linear, input {label}: NRMSE (1 s) median x, y, z '
              f'{np.round(np.median(nrmse, axis=0)[:3], 3)}, worst {np.round(nrmse.max(axis=0)[:3], 2)}', flush=True)
    for tau in (0.0, 0.1, 0.2):
        X = np.vstack([polynomial(lagged(r['p'] / 1e4, tau), 3)[skip:] for r in train])
        c = np.linalg.lstsq(X, np.vstack([r['y_true'][skip:, :3] for r in train]), rcond=None)[0]
        mm = np.array([1e3 * np.sqrt(np.mean((polynomial(lagged(r['p'] / 1e4, tau), 3)[skip:] @ c
                                              - r['y_true'][skip:, :3]) ** 2, axis=0)) for r in held])
        results['static_map_mm'][f'tau {tau:g} s'] = {'median': np.median(mm, axis=0).tolist(),
                                                      'worst': mm.max(axis=0).tolist()}
        print(f'[pressure_oracle] static map (degree 3) of the pressures lagged {tau:g} s: rms x, y, z median '
              f'{np.round(np.median(mm, axis=0), 2)} mm, worst {np.round(mm.max(axis=0), 2)} mm', flush=True)
    air = AirEstimate.from_yaml(default_air_path())
    ratio = []
    for name, r in zip(names, held):
        estimate = air.run(r['u'], DT)[1:]          # row k + 1: after command k, as the run's p[k]
        ratio.append(float(np.sqrt(np.mean((estimate - r['p'][:-1]) ** 2)) / np.sqrt(np.mean(r['p'] ** 2))))
    results['pump_estimate'] = {'error_over_rms_pressure': dict(zip(names, ratio)), 'median': float(np.median(ratio))}
    print(f'[pressure_oracle] air estimate from the commands: rms error / rms pressure median {np.median(ratio):.2f}, '
          f'range {min(ratio):.2f}-{max(ratio):.2f}', flush=True)
    if args.json:
        from softfd_sim.sim_bench import write_results
        write_results(args.json, 'pressure_oracle', [results], held_out=names, seeds=seeds.take('test', args.held_out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
