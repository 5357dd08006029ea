"""``calibrate_thresholds``: FD thresholds rho_bar_i from healthy runs, for a stated false-alarm rate.

    calibrate_thresholds model.npz bags/healthy1 bags/healthy2 ... --output thresholds.yaml \
        [--rule rate --false-alarm-rate 0.01 --block 10 | --rule margin --margin 1.5]

Each bag is replayed through the fault detector (`fault_detector`, the
node's own code) with no thresholds; the FD signals ||y_bar_i - y_i||_1 after
the warm-up are what a healthy robot produces. The paper sets rho_bar "by
trial and error" (Remark 2); two rules are offered:

- ``rate`` (default): the largest FD signal of each channel over blocks of
  ``block`` s of healthy monitoring is fitted with a Gumbel law (the limit law
  of maxima of many weakly dependent values; scipy.stats.gumbel_r, maximum
  likelihood), F_i(x) = exp(-exp(-(x - mu_i) / beta_i)). A false alarm in a
  block is a maximum over its threshold on any channel, so the rate is

      R = (3600 / block) sum_i (1 - F_i(rho_i))   per hour,

  and rho_i = F_i^-1(1 - R_target block / (3600 p_used)) shares the target
  rate (default 0.01 per hour: one per 100 h) equally among the used
  channels. It needs at least `MIN_BLOCKS` blocks; no threshold is set
  below the largest healthy value seen.
- ``margin``: ``margin`` x the largest healthy FD signal (the rule of the
  first versions, kept for comparison).

The report gives both rules' thresholds and the rate each is predicted to
give (where enough blocks exist), the largest healthy FD signal, the data
(runs, monitored time, blocks) and, with two or more bags, leave-one-out:
thresholds from all bags but one against the one left out, the margin a
healthy run not seen in calibration gets (< 1 would have been a false
alarm). The output is a ROS parameter file for fd_monitor (``--params-file``)
whose ``thresholds_note`` and header say the rule, the data and the
predicted rate, and whose ``thresholds_block_length`` and
``thresholds_predicted_rate`` give those two numbers as numbers.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy import stats

from softfd_identify import training_data
from softfd_identify.model import ConstantModel
from softfd_identify.task_patterns import TaskPatterns
from softfd_monitor.fault_detector import MONITORING, DetectorConfig, FaultDetector
from softfd_monitor.parameter_file import read_parameters, write_parameters
from softfd_sim.npz_io import FileFormatError

RULES = ('rate', 'margin')
MIN_BLOCKS = 10


def healthy_signals(model, runs: list, config: DetectorConfig) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per healthy run ((u, y) Samples): the stamps (k,) and FD signals (k, p) while monitoring."""
    p = model.C_r.shape[0]
    unlimited = replace(config, thresholds=(np.inf,) * p)
    out = []
    for u, y in runs:
        statuses = [s for s in FaultDetector(model, unlimited).run(u, y) if s.state == MONITORING]
        if not statuses:
            raise ValueError('a healthy run is no longer than the warm-up: nothing to calibrate on')
        out.append((np.array([s.t for s in statuses]), np.array([s.residual for s in statuses])))
    return out


def block_maxima(signals: list, block: float) -> np.ndarray:
    """(b, p): the largest FD signal in each whole block of ``block`` s of each run (a partial last one dropped)."""
    maxima = []
    for t, r in signals:
        index = np.floor((t - t[0]) / block).astype(int)
        for k in range(int((t[-1] - t[0]) // block)):
            maxima.append(r[index == k].max(axis=0))
    return np.asarray(maxima).reshape(-1, signals[0][1].shape[1])


class GumbelTail:
    """Per channel Gumbel fits of block maxima (b, p) of ``block`` s; channels that never moved are unused."""

    def __init__(self, maxima: np.ndarray, block: float):
        if len(maxima) < MIN_BLOCKS:
            raise ValueError(f'the rate rule needs at least {MIN_BLOCKS} blocks of {block:g} s of healthy '
                             f'monitoring, got {len(maxima)}: record more or longer healthy runs, or a shorter --block')
        self.block = block
        self.used = maxima.max(axis=0) > 0
        fits = [stats.gumbel_r.fit(maxima[:, i]) if self.used[i] else (0.0, 0.0) for i in range(maxima.shape[1])]
        self.loc, self.scale = np.array(fits).T

    def rate(self, thresholds) -> float:
        """Predicted false alarms per hour with these thresholds (a block over threshold on any channel)."""
        th = np.asarray(thresholds, float)
        sf = [stats.gumbel_r.sf(th[i], self.loc[i], self.scale[i]) if self.used[i] and np.isfinite(th[i]) else 0.0
              for i in range(len(th))]
        return float(np.sum(sf) * 3600.0 / self.block)

    def thresholds(self, rate: float) -> np.ndarray:
        """rho_i for a total of ``rate`` false alarms per hour, shared equally by the used channels."""
        q = rate * self.block / 3600.0 / max(int(self.used.sum()), 1)
        th = np.full(len(self.used), np.inf)
        th[self.used] = stats.gumbel_r.isf(q, self.loc[self.used], self.scale[self.used])
        return th


def thresholds_by(rule: str, signals: list, margin: float, rate: float, block: float,
                  tail: GumbelTail | None = None) -> np.ndarray:
    """The thresholds (p,) one rule sets on these healthy FD signals; never below the largest one seen.

    ``tail``: the rate rule's Gumbel fit of these signals' block maxima, if already made.
    """
    peak = np.max([r.max(axis=0) for _, r in signals], axis=0)
    if rule == 'margin':
        th = margin * peak
    else:
        tail = tail or GumbelTail(block_maxima(signals, block), block)
        th = np.maximum(tail.thresholds(rate), peak)
    # a channel whose healthy FD signal is exactly 0 (it never moved) cannot be thresholded: not used
    return np.where(peak > 0, th, np.inf)


def pattern_signals(patterns: TaskPatterns, runs: list, config: DetectorConfig) -> dict[str, list]:
    """Per task pattern, the stretches of healthy monitoring (stamps (k,), FD signals (k, p)) it judged in the runs
    ((u, y) Samples): the detector recalls the pattern from the commands, as live."""
    p = patterns.models[0].C_r.shape[0]
    unlimited = replace(config, thresholds=(np.inf,) * (p * len(patterns.names)))
    out: dict[str, list] = {}
    for u, y in runs:
        stretch, task = [], None
        for s in list(FaultDetector(patterns, unlimited).run(u, y)) + [None]:
            judged = s is not None and s.state == MONITORING
            if stretch and (not judged or s.pattern != task):
                out.setdefault(task, []).append((np.array([x.t for x in stretch]),
                                                 np.array([x.residual for x in stretch])))
                stretch = []
            if judged:
                stretch.append(s)
                task = s.pattern
    return out


def calibrate(model, runs: list, config: DetectorConfig, margin: float = 1.5, rule: str = 'rate',
              rate: float = 0.01, block: float = 10.0) -> dict:
    """Thresholds by ``rule`` (see the module docstring), both rules' predicted rates and leave-one-out margins.

    ``model``: a ConstantModel, or TaskPatterns: then each pattern's thresholds from what it judged of the runs
    (`pattern_signals`), its report under ``patterns`` (by task name), the thresholds p per pattern in their
    order, the predicted rate the largest of the patterns' (the rate while the worst of them is in force)."""
    if rule not in RULES:
        raise ValueError(f'rule must be one of {", ".join(RULES)}, got {rule!r}')
    if not margin > 1:
        raise ValueError(f'margin must be > 1, got {margin}')
    if not (np.isfinite(rate) and rate > 0 and np.isfinite(block) and block > 0):
        raise ValueError(f'false-alarm rate and block must be > 0, got {rate} per hour and {block} s')
    if isinstance(model, TaskPatterns):
        signals = pattern_signals(model, runs, config)
        missing = [name for name in model.names if name not in signals]
        if missing:
            raise ValueError(f'task pattern(s) {", ".join(missing)}: no healthy run judged by them (record runs of '
                             'their tasks, longer than the warm-up)')
        reports = {}
        for name, m in zip(model.names, model.models):
            try:
                reports[name] = _report(signals[name], m, config, margin, rule, rate, block)
            except ValueError as exc:
                raise ValueError(f'task pattern {name}: {exc}') from None
        rates = [r['predicted_rate_per_hour'] for r in reports.values()]
        return {'rule': rule, 'thresholds': [x for r in reports.values() for x in r['thresholds']],
                'task_patterns': model.names, 'patterns': reports, 'runs': len(runs),
                'predicted_rate_per_hour': None if None in rates else max(rates),
                'target_rate_per_hour': rate if rule == 'rate' else None, 'margin': margin, 'block_length': block,
                'blocks': sum(r['blocks'] for r in reports.values()),
                'monitored_time': sum(r['monitored_time'] for r in reports.values()),
                'window_length': config.window_length, 'warmup': config.warmup, 'observer_gain': config.observer_gain}
    result = _report(healthy_signals(model, runs, config), model, config, margin, rule, rate, block)
    result['runs'] = len(runs)
    return result


def _report(signals: list, model, config: DetectorConfig, margin: float, rule: str, rate: float, block: float) -> dict:
    """`calibrate`'s report of one model's healthy FD signals (stretches of stamps and signals)."""
    peak = np.max([r.max(axis=0) for _, r in signals], axis=0)
    maxima = block_maxima(signals, block)
    # one fit for both the rate rule's thresholds and every rule's predicted rate (the rate rule
    # refuses too few blocks with GumbelTail's message; the margin rule then predicts no rate)
    tail = GumbelTail(maxima, block) if rule == 'rate' or len(maxima) >= MIN_BLOCKS else None
    by_rule = {name: thresholds_by(name, signals, margin, rate, block, tail)
               for name in RULES if name == 'margin' or tail is not None}
    thresholds = by_rule[rule]
    rules = {name: {'thresholds': th.tolist(), 'predicted_rate_per_hour': tail.rate(th) if tail else None}
             for name, th in by_rule.items()}
    result = {'rule': rule, 'thresholds': thresholds.tolist(), 'healthy_peak': peak.tolist(),
              'predicted_rate_per_hour': tail.rate(thresholds) if tail else None,
              'target_rate_per_hour': rate if rule == 'rate' else None, 'margin': margin, 'block_length': block,
              'blocks': len(maxima), 'stretches': len(signals),
              'monitored_time': float(sum(t[-1] - t[0] for t, _ in signals)),
              'gumbel': {'loc': tail.loc.tolist(), 'scale': tail.scale.tolist()} if tail else None,
              'rules': rules, 'model_id': model.model_id, 'window_length': config.window_length,
              'warmup': config.warmup, 'observer_gain': config.observer_gain}
    if len(signals) >= 2:
        held_out = []
        for k in range(len(signals)):
            try:
                th = thresholds_by(rule, signals[:k] + signals[k + 1:], margin, rate, block)
            except ValueError:                  # too few blocks without run k
                continue
            with np.errstate(divide='ignore', invalid='ignore'):
                held_out.append(th / signals[k][1].max(axis=0))
        if held_out:
            loo = np.nanmin(np.where(np.isnan(held_out), np.inf, held_out), axis=0)
            result['leave_one_out_margin'] = loo.tolist()       # < 1 would have been a false alarm
    return result


def note(report: dict) -> str:
    """One line for the thresholds file and fd_monitor's diagnostics: the rule, the data, the predicted rate."""
    rate = report['predicted_rate_per_hour']
    rule = (f'{report["target_rate_per_hour"]:g} false alarms/h targeted' if report['rule'] == 'rate'
            else f'{report["margin"]:g} x the largest healthy FD signal')
    which = (f'; {len(report["task_patterns"])} task patterns, each on what it judged' if 'task_patterns' in report
             else f'; model {report["model_id"][:12]}')
    return (f'{report["rule"]} rule ({rule}) on {report["runs"]} healthy run(s), {report["monitored_time"]:.0f} s '
            f'monitored, {report["blocks"]} blocks of {report["block_length"]:g} s; predicted '
            + ('rate not estimated (too few blocks)' if rate is None else
               f'{"at most " if "task_patterns" in report else ""}{rate:.3g} false alarms/h') + which)


def write_thresholds(path, report: dict, config: DetectorConfig) -> None:
    """The thresholds file: fd_monitor's parameters (``--params-file``) with the detector settings the
    thresholds hold for, the block length (s) and false-alarm rate (per hour; NaN: not estimated) the rule
    gives them, and the `note`; its header names the bags."""
    rate, line = report['predicted_rate_per_hour'], note(report)
    write_parameters(path, 'fd_monitor', {
        'thresholds': [float(x) for x in report['thresholds']], 'window_length': config.window_length,
        'observer_gain': config.observer_gain, 'warmup': config.warmup,
        'thresholds_block_length': float(report['block_length']),
        'thresholds_predicted_rate': float('nan') if rate is None else float(rate), 'thresholds_note': line,
        **({'task_patterns': list(report['task_patterns'])} if 'task_patterns' in report else {})},
        header=f'fd_monitor thresholds, written by calibrate_thresholds: {line}\n'
               f'bags: {", ".join(report["bags"])}')


@dataclass(frozen=True)
class ThresholdsInfo:
    """What a thresholds file says of its thresholds: the `note`, the block length (s) of the extreme-value
    fit and the false-alarm rate (per hour) predicted; None where the file does not say (the rate: where it
    was not estimated)."""

    note: str
    block_length: float | None
    predicted_rate_per_hour: float | None
    task_patterns: tuple = ()      # the tasks whose thresholds these are, in order (() for one model)


def read_thresholds(path) -> tuple[DetectorConfig, ThresholdsInfo]:
    """(the detector configuration, what the file says of its thresholds) of a thresholds file
    `write_thresholds` wrote: what the offline replays (the benches, the demo's report) run fd_monitor's
    detector with. ValueError if it is not one."""
    p = read_parameters(path, 'fd_monitor')
    missing = [k for k in ('thresholds', 'window_length', 'observer_gain', 'warmup') if k not in p]
    if missing:
        raise ValueError(f'{path}: not a thresholds file (no {", ".join(missing)} for fd_monitor)')
    config = DetectorConfig(thresholds=tuple(float(x) for x in p['thresholds']),
                            window_length=float(p['window_length']), observer_gain=float(p['observer_gain']),
                            warmup=float(p['warmup']))
    known = lambda key: float(p[key]) if key in p and np.isfinite(float(p[key])) else None   # noqa: E731
    return config, ThresholdsInfo(str(p.get('thresholds_note', '')), known('thresholds_block_length'),
                                  known('thresholds_predicted_rate'), tuple(p.get('task_patterns', ())))


def table(report: dict) -> str:
    """One model's report as a table: healthy peak, threshold and leave-one-out margin per channel, each rule's
    predicted rate, the channels not used."""
    lines = ['channel   healthy peak     threshold    leave-one-out margin']
    loo = report.get('leave_one_out_margin')
    for i, name in enumerate(('x', 'y', 'z', 'vx', 'vy', 'vz')[:len(report['thresholds'])]):
        lines.append(f'{name:7s} {report["healthy_peak"][i]:13.4g} {report["thresholds"][i]:13.4g}'
                     + (f' {loo[i]:12.2f}' if loo else '            -'))
    for name, r in report['rules'].items():
        rate = r['predicted_rate_per_hour']
        lines.append(f'{name} rule: predicted {"-" if rate is None else f"{rate:.3g}"} false alarms per hour')
    unused = [i for i, x in enumerate(report['thresholds']) if np.isinf(x)]
    if unused:
        lines.append(f'warning: channel(s) {unused} had no healthy residual at all: not used for detection')
    return '\n'.join(lines)


def main(argv=None) -> int:
    d = DetectorConfig()
    ap = argparse.ArgumentParser(prog='calibrate_thresholds', description=__doc__.splitlines()[0])
    ap.add_argument('model', help='model .npz (train), or a folder of task patterns (train --task)')
    ap.add_argument('bags', nargs='+', help='healthy-run bags (actuator_cmd, end_effector)')
    ap.add_argument('--rule', choices=RULES, default='rate', help='rate: Gumbel tail of block maxima (default); '
                    'margin: margin x the largest healthy FD signal')
    ap.add_argument('--false-alarm-rate', type=float, default=0.01, help='target false alarms per hour (rate rule)')
    ap.add_argument('--block', type=float, default=10.0, help='block length for the maxima, s (rate rule)')
    ap.add_argument('--margin', type=float, default=1.5, help='threshold / largest healthy FD signal (> 1)')
    ap.add_argument('--window-length', type=float, default=d.window_length, help='T, s')
    ap.add_argument('--observer-gain', type=float, default=d.observer_gain)
    ap.add_argument('--warmup', type=float, default=d.warmup, help='s excluded at the start of each run')
    ap.add_argument('--output', required=True, help='fd_monitor parameter YAML to write')
    ap.add_argument('--json', help='also write the report as JSON')
    args = ap.parse_args(argv)
    config = DetectorConfig(window_length=args.window_length, observer_gain=args.observer_gain, warmup=args.warmup)
    try:
        model = TaskPatterns.load(args.model) if Path(args.model).is_dir() else ConstantModel.load(args.model)
        runs = []
        for bag in args.bags:
            samples = training_data.read_bag(bag)
            runs.append((samples['u'], samples['y']))
        report = calibrate(model, runs, config, args.margin, args.rule, args.false_alarm_rate, args.block)
    except (ValueError, FileNotFoundError, FileFormatError) as exc:
        print(f'calibrate_thresholds: {exc}', file=sys.stderr)
        return 2
    report['bags'] = [str(b) for b in args.bags]
    write_thresholds(args.output, report, config)
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(report, f, indent=1)
    for name, r in (report['patterns'].items() if 'patterns' in report else [('', report)]):
        print((f'task pattern {name}:\n' if name else '') + table(r))
    if 'patterns' in report:
        rate = report['predicted_rate_per_hour']
        print(f'predicted: at most {"-" if rate is None else f"{rate:.3g}"} false alarms per hour (the worst pattern)')
    print(f'wrote {args.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
