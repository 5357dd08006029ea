"""``evaluate``: a model's prediction error on held-out data, per output, as JSON.

    evaluate model.npz bags/heldout [more bags or snapshot .npz] --json eval.json [--plot eval.png] \
        [--train bags/training]

Two measures, on every output channel (x, y, z in m; vx, vy, vz in m/s):

- observer-driven: the FD observer of eq. (19) (`fd_observer`, K_y = -gain C_r^-1)
  run along the data; the error y_bar - y at each sample before it is used;
- open-loop: from a start every ``horizon`` s, x_bar = C_r^-1 (y - y_ref) and
  the model alone (gain 0) predicts the next ``horizon`` s from u.

Reported: RMS and maximum of the error, and the RMS normalised by the
channel's standard deviation in the data (NRMSE; 1 = no better than the mean).
With ``--train``, the baselines of `baselines` (linear least squares, SINDy
with control, persistence) are fitted on those bags and measured the same
way, beside the model (issue #15: what the learned model must beat).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from softfd_identify import baselines as baseline_models
from softfd_identify import training_data
from softfd_identify.fd_observer import FDObserver
from softfd_identify.model import ConstantModel
from softfd_sim.npz_io import FileFormatError


def observer_errors(observer, series) -> tuple[np.ndarray, np.ndarray]:
    """(y_bar (k, p), error y_bar - y (k, p)) of an observer (`FDObserver`, `baselines.OutputObserver`) along
    one series: y_bar at each sample before the sample is used."""
    observer.reset(series.y[0])
    y_bar = np.empty_like(series.y)
    for k in range(len(series.t)):
        y_bar[k] = observer.y_bar
        if k + 1 < len(series.t):
            observer.step(series.y[k], series.u[k], series.t[k + 1] - series.t[k])
    return y_bar, y_bar - series.y


def open_loop_errors(predictor, series, horizon: float) -> np.ndarray:
    """Errors (j, p) of open-loop predictions (an observer of gain 0) over windows of ``horizon`` s (all
    steps of every window)."""
    errors = []
    start = 0
    while start < len(series.t) - 1:
        stop = int(np.searchsorted(series.t, series.t[start] + horizon + 1e-9, side='right'))
        predictor.reset(series.y[start])
        for k in range(start, min(stop, len(series.t)) - 1):
            predictor.step(series.y[k], series.u[k], series.t[k + 1] - series.t[k])
            errors.append(predictor.y_bar - series.y[k + 1])
        start = stop - 1 if stop - 1 > start else start + 1
    return np.asarray(errors)


def _stats(errors: np.ndarray, spread: np.ndarray) -> dict:
    """RMS, max and NRMSE per channel; None on a channel where a prediction diverged (not finite)."""
    with np.errstate(over='ignore', invalid='ignore'):
        rms = np.sqrt(np.mean(errors ** 2, axis=0))
        peak = np.abs(errors).max(axis=0)
    finite = np.isfinite(rms)
    listed = lambda v: [float(x) if ok else None for x, ok in zip(v, finite)]
    return {'rms': listed(rms), 'max': listed(peak), 'nrmse': listed(rms / np.maximum(spread, 1e-12)),
            'diverged': bool(not finite.all())}


def measures(observer, series: list, gain: float, horizon: float, spread: np.ndarray) -> dict:
    """Both measures of one model; ``observer(gain)`` makes its observer."""
    with np.errstate(over='ignore', invalid='ignore'):       # a baseline's prediction may diverge: reported
        observed = np.vstack([observer_errors(observer(gain), s)[1] for s in series])
        open_loop = np.vstack([open_loop_errors(observer(0.0), s, horizon) for s in series])
    return {'observer': {'gain': gain, **_stats(observed, spread)},
            'open_loop': {'horizon': horizon, **_stats(open_loop, spread)}}


def evaluate(model: ConstantModel, series: list, gain: float = 2.0, horizon: float = 1.0,
             skip: float = 0.0, baselines: dict | None = None) -> dict:
    """The measures of the module docstring over all ``series`` (a list of `training_data.Series`), for the
    model and for each of ``baselines`` ({name: f(y, u)}, `baselines.fit`) under ``'baselines'``."""
    series = training_data.skip_start(series, skip)
    if not series:
        raise ValueError(f'no data left after skipping {skip:g} s')
    p = model.C_r.shape[0]
    for s in series:
        if s.y.shape[1] != p or s.u.shape[1] != model.m:
            raise ValueError(f'{s.source}: data has {s.y.shape[1]} outputs and {s.u.shape[1]} inputs; the model '
                             f'{p} and {model.m}')
    spread = np.vstack([s.y for s in series]).std(axis=0)
    result = {'model_id': model.model_id, 'basis_id': model.basis_id, 'data': [s.source for s in series],
              'samples': int(sum(len(s.t) for s in series)), 'channels': ['x', 'y', 'z', 'vx', 'vy', 'vz'][:p],
              **measures(lambda g: FDObserver(model, g), series, gain, horizon, spread)}
    if baselines:
        result['baselines'] = {name: measures(lambda g, f=f: baseline_models.OutputObserver(f, g), series, gain,
                                              horizon, spread)
                               for name, f in baselines.items()}
    return result


def table(result: dict) -> str:
    """The NRMSE per channel of the model and every baseline, open loop and observer-driven (Markdown)."""
    names = result['channels']
    rows = [('softfd identifier', result)] + list(result.get('baselines', {}).items())
    lines = []
    for kind, title in (('open_loop', f'open loop, {result["open_loop"]["horizon"]:g} s windows'),
                        ('observer', f'observer-driven, gain {result["observer"]["gain"]:g}')):
        lines += [f'NRMSE, {title}:', '', '| model | ' + ' | '.join(names) + ' |',
                  '| --- |' + ' ---: |' * len(names)]
        lines += [f'| {name} | ' + ' | '.join('diverged' if v is None else f'{v:.3f}' for v in r[kind]['nrmse'])
                  + ' |' for name, r in rows]
        lines.append('')
    return '\n'.join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='evaluate', description=__doc__.splitlines()[0])
    ap.add_argument('model')
    ap.add_argument('data', nargs='+', help='bag folders or snapshot .npz files')
    ap.add_argument('--json', required=True, help='result file to write')
    ap.add_argument('--gain', type=float, default=2.0, help='FD observer gain: K_y = -gain C_r^-1 (1/s)')
    ap.add_argument('--horizon', type=float, default=1.0, help='open-loop prediction horizon, s')
    ap.add_argument('--skip', type=float, default=0.0, help='s dropped at the start of each record')
    ap.add_argument('--plot', help='PNG of y against the observer output y_bar (first record)')
    ap.add_argument('--train', nargs='+', default=[], help='training bags or snapshot .npz files: fit the '
                    f'baselines ({", ".join(baseline_models.NAMES)}) on them and measure them beside the model')
    ap.add_argument('--baselines', nargs='+', default=list(baseline_models.NAMES), help='which (with --train)')
    args = ap.parse_args(argv)
    try:
        model = ConstantModel.load(args.model)
        dt = model.metadata.get('training', {}).get('identifier', {}).get('dt', 0.01)
        series = training_data.load(args.data, dt=dt, use_state=False)
        fitted = baseline_models.fit(training_data.skip_start(training_data.load(args.train, dt=dt, use_state=False),
                                                              args.skip), args.baselines) if args.train else None
        result = evaluate(model, series, args.gain, args.horizon, args.skip, fitted)
    except (ValueError, FileNotFoundError, FileFormatError) as exc:
        print(f'evaluate: {exc}', file=sys.stderr)
        return 2
    with open(args.json, 'w') as f:
        json.dump(result, f, indent=1)
    if args.plot:
        from softfd_identify import figures
        s = training_data.skip_start(series, args.skip)[0]
        figures.outputs(s.t, s.y, observer_errors(FDObserver(model, args.gain), s)[0], args.plot,
                        f'FD observer (19), gain {args.gain:g}: {s.source}')
    print(table(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
