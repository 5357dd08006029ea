"""The monitor on a lab's repertoire by task patterns: one model per task, recalled by the commands.

    ./softfd exec python bench/task_patterns.py --cache /tmp/repertoire --sessions 4 --calibration-sessions 3 \
        --json bench/results/task_patterns.json --plot bench/results/task_patterns.png

What a lab that trains each task of its repertoire meets (`softfd_identify.task_patterns`). On the demo's plant
(its `Plan`), each run in a process of its own (`repertoire`: the nodes' code, without ROS):

1. the envelope's training tasks (`TaskEnvelope.training`), each from rest with a training seed (the runs
   `bench/task_repertoire.py` caches: ``train_<task>.npz``);
2. one POD basis of their union (the lab's one `pod` basis), and one model per task, trained on its own run
   (`Trainer`, the demo's passes; the task's first SETTLE s skipped): the task patterns;
3. thresholds per pattern (`calibrate.calibrate` on the patterns: each from the healthy stretches it judged), by
   the demo's rate rule, on each task run ``--calibration`` s with a calibration seed, and on
   ``--calibration-sessions`` healthy sessions (below) with calibration seeds: what a pattern judges after a change
   of task, as a lab calibrates on its normal operation;
4. **sessions**: ``--sessions`` healthy runs with test seeds, each the training tasks one after another in an order
   its seed draws, each for its `repertoire.duration` from its own start (input type ``sequence``), as a lab's
   trunk works through its tasks: false alarms, the share of the time judged, and whether the pattern judging
   is the task running;
5. **faults**: every bank mode on every training task (onsets over one input period after the warm-up, a test
   seed, `fault_recordings.fault_runs`): detected or not, and the delay; a fault whose true tip never leaves the
   healthy run's by the mocap noise (`FaultRun.observable`: a blocked tube while the valves hold the air) is
   counted apart, as unobservable, not as missed;
6. **tasks no pattern knows**: the held-out tasks drawn from the envelope and the two outside it (the test runs
   `bench/task_repertoire.py` caches): the share judged and false alarms.

Runs and models are cached in ``--cache``. Writes the JSON (`softfd_sim.sim_bench.write_results`) and with
``--plot`` a PNG: per task the largest healthy FD signal / threshold in the sessions, and the delay per fault.
"""

from __future__ import annotations

import os

os.environ.setdefault('NUMBA_THREADING_LAYER', 'workqueue')

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

PAPER_DELAYS = {'tube_blocked': 1.09, 'segment_stuck': 2.89, 'supply_overvoltage': 3.72}   # s, paper Figs. 12-14
POD_EVERY = 5                 # of the cached snapshots (every 10th step) kept for the POD


def session(tasks: list, rng: np.random.Generator, periods: float) -> tuple[dict, list]:
    """A session's input program (the tasks in an order drawn by ``rng``, each for its duration) and its parts
    ((start s, task), ...)."""
    from softfd_monitor.repertoire import duration
    order = [tasks[k] for k in rng.permutation(len(tasks))]
    parts, start = [], 0.0
    for task in order:
        parts.append((start, task))
        start += duration(task, periods)
    program = {'type': 'sequence', 'parts': [{'duration': duration(t, periods), 'input': t.program} for t in order]}
    return program, parts


def train_patterns(training: list, runs: dict, folder: Path, passes: int, dt: float, air=None):
    """The task patterns (cached in ``folder``): one basis of the training runs' union, one model per task,
    its coverage's command histories holding the ``air`` estimate if given."""
    from softfd_identify.pod import PODBasis
    from softfd_identify.task_patterns import TaskPatterns
    from softfd_identify.trainer import TrainConfig, Trainer
    from softfd_identify.training_data import resample
    from softfd_monitor.demo import Plan
    from softfd_monitor.repertoire import SETTLE, samples
    if folder.is_dir() and any(folder.glob('*.npz')):
        return TaskPatterns.load(folder)
    train = [runs[f'train_{t.name}'] for t in training]
    basis = PODBasis.fit(np.vstack([r['q'][::POD_EVERY] for r in train]), np.vstack([r['v'][::POD_EVERY] for r in train]),
                         train[0]['q_rest'], train[0]['ee_nodes'])
    entries = []
    for task, run in zip(training, train):
        start = time.monotonic()
        series = resample(*samples(run, dt), None, dt, 0.1, task.name)
        trainer = Trainer(basis, TrainConfig(passes=passes, skip=SETTLE)).fit(series)
        entries.append((task.name, trainer.model({'sources': [task.name], 'plant': Plan().plant_model()}, air=air)))
        print(f'[task_patterns] {task.name}: trained in {time.monotonic() - start:.0f} s', flush=True)
    patterns = TaskPatterns(entries)
    patterns.save(folder)
    return TaskPatterns.load(folder)        # with the model ids of the files


def replay(patterns, config, run, dt, rearm: bool = False):
    """The detector's statuses over a run's (u, y), the detector, and the stamps of its alarms; with ``rearm`` the
    latch is released after each alarm (`FaultDetector.run`), so a long healthy run counts them all."""
    from softfd_monitor.fault_detector import FaultDetector
    from softfd_monitor.repertoire import samples
    detector = FaultDetector(patterns, config)
    statuses = detector.run(*samples(run, dt), rearm=rearm)
    return statuses, detector, [a.t_d for a in detector.alarms]


def judge_session(patterns, config, run, parts, dt, warmup) -> dict:
    """A healthy session: false alarms, the share judged, the time judged by another pattern than the task running,
    the largest FD signal / threshold per pattern while it judged."""
    from softfd_monitor.fault_detector import FAULT, MONITORING
    statuses, detector, alarms = replay(patterns, config, run, dt, rearm=True)
    starts = np.array([start for start, _ in parts])
    running = [parts[int(np.searchsorted(starts, s.t - 1e-9, side='right')) - 1][1].name for s in statuses]
    judged = [s.state in (MONITORING, FAULT) and bool(s.pattern) for s in statuses]
    monitored = [s.t >= warmup for s in statuses]
    wrong = sum(j and s.pattern != task for s, j, task in zip(statuses, judged, running))
    th = {name: np.asarray(config.thresholds).reshape(len(patterns.names), -1)[k]
          for k, name in enumerate(patterns.names)}
    peak = {}
    for s, j in zip(statuses, judged):
        if j:
            peak[s.pattern] = max(peak.get(s.pattern, 0.0), float(np.max(s.residual / th[s.pattern])))
    share = {name: float(np.mean([j for j, task, m in zip(judged, running, monitored) if task == name and m]))
             for name in patterns.names}
    part = [int(np.searchsorted(starts, a - 1e-9, side='right')) - 1 for a in alarms]
    return {'duration': float(statuses[-1].t), 'false_alarms': alarms,
            'false_alarm_tasks': [running[int(np.searchsorted([x.t for x in statuses], a))] for a in alarms],
            'false_alarm_after_change': [float(a - starts[k]) for a, k in zip(alarms, part)],
            'false_alarm_previous_tasks': [parts[k - 1][1].name if k > 0 else '' for k in part],
            'judged_share': float(np.mean([j for j, m in zip(judged, monitored) if m])),
            'judged_share_per_task': share, 'judged_by_another_pattern': int(wrong),
            'pattern_changes': detector.counters.pattern_changes, 'max_ratio_per_pattern': peak,
            'order': [task.name for _, task in parts]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--envelope', help='task envelope YAML (default: softfd_identify/config/task_envelope.yaml)')
    ap.add_argument('--cache', required=True, help='folder for the simulated runs and the patterns (reused)')
    ap.add_argument('--sessions', type=int, default=4, help='healthy sessions through every training task')
    ap.add_argument('--sweep', action='store_true',
                    help='instead: sessions with validation seeds, judged for a grid of max_command_distance and '
                         'pattern_settle (the choice of fd_monitor\'s defaults; nothing reported rests on it)')
    ap.add_argument('--distances', type=float, nargs='+', default=(0.1, 0.2),
                    help='--sweep: the max_command_distance values')
    ap.add_argument('--settles', type=float, nargs='+', default=(0.0, 5.0, 10.0),
                    help='--sweep: the pattern_settle values (s)')
    ap.add_argument('--calibration', type=float, default=130.0,
                    help='s each task runs for the thresholds (at least its duration in a session)')
    ap.add_argument('--calibration-sessions', type=int, default=0,
                    help='healthy sessions (calibration seeds) the thresholds are also set on: what each pattern '
                         'judges after a change of task, as a lab calibrates on its normal operation')
    ap.add_argument('--held-out', type=int, default=8, help='tasks drawn from the envelope, no pattern of them')
    ap.add_argument('--periods', type=float, default=3.0, help='input periods per task after the first')
    ap.add_argument('--after', type=float, default=6.0, help='s simulated after each fault onset')
    ap.add_argument('--air', action=argparse.BooleanOptionalAction, default=True,
                    help="the chambers' air estimate in the command histories (config/air.yaml; --no-air: the "
                         'lags alone, as before model version 4)')
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--json', help='results JSON')
    ap.add_argument('--plot', help='PNG')
    args = ap.parse_args(argv)

    from softfd_identify import seeds
    from softfd_identify.tasks import Task, TaskEnvelope, default_envelope_path
    from softfd_monitor import repertoire
    from softfd_monitor.fault_recordings import fault_runs
    from softfd_monitor.calibrate import calibrate
    from softfd_monitor.demo import Plan
    from softfd_monitor.fault_detector import DetectorConfig, MONITORING
    envelope = TaskEnvelope.from_yaml(args.envelope or default_envelope_path())
    cache, plan = Path(args.cache), Plan()
    dt = plan.driver_config().dt
    training = envelope.training()
    held_out = [envelope.draw(np.random.default_rng(s), f'test_{s}') for s in seeds.take('test', args.held_out)]
    untrained = held_out + envelope.outside()
    train_seed, cal_seed = seeds.take('training', 1)[0], seeds.take('calibration', 2)[1]
    test_seed = seeds.take('test', 1)[0]
    if args.sweep:
        session_seeds = seeds.take('validation', args.sessions)
    else:                   # test seeds 1010-1015 were looked at while the recall's rule was chosen (1012-1015: where
        session_seeds = seeds.take('test', args.sessions, 16)      # their false alarms came): not reported again
        seeds.check_reported([test_seed, *session_seeds])
    start = time.monotonic()
    jobs = [repertoire.Job(t, train_seed, repertoire.duration(t, args.periods), cache / f'train_{t.name}.npz', 10)
            for t in training]
    jobs += [repertoire.Job(t, cal_seed, max(args.calibration, repertoire.duration(t, args.periods)),
                            cache / f'patcal_{t.name}_{cal_seed}.npz') for t in training]
    jobs += [repertoire.Job(t, test_seed, repertoire.duration(t, args.periods), cache / f'test_{t.name}.npz')
             for t in untrained]
    sessions, cal_sessions = [], seeds.take('calibration', args.calibration_sessions, 10)
    for s in cal_sessions + session_seeds:
        program, parts = session(training, np.random.default_rng(s), args.periods)
        if s in session_seeds:
            sessions.append((s, parts))
        total = parts[-1][0] + repertoire.duration(parts[-1][1], args.periods)
        task = Task(f'session_{s}', 'sequence', {}, program, np.inf)
        jobs.append(repertoire.Job(task, s, total, cache / f'session_{s}.npz'))
    runs = repertoire.run_all(plan, jobs, args.workers)
    keys = ([f'train_{t.name}' for t in training] + [f'patcal_{t.name}' for t in training]
            + [f'test_{t.name}' for t in untrained] + [f'session_{s}' for s in cal_sessions + session_seeds])
    runs = dict(zip(keys, runs))
    faults = {} if args.sweep else fault_runs(plan, training, cache, args.after, test_seed, plan.warmup + 1.5)
    sim_wall = time.monotonic() - start
    print(f'[task_patterns] runs ready in {sim_wall:.0f} s', flush=True)

    from softfd_identify.air_estimate import AirEstimate, default_air_path
    air = AirEstimate.from_yaml(default_air_path()) if args.air else None
    from softfd_identify.model import VERSION
    patterns = train_patterns(training, runs, cache / f'patterns_v{VERSION}{"" if args.air else "_no_air"}',
                              plan.passes, dt, air)
    det = DetectorConfig(warmup=plan.warmup)
    cal = [repertoire.samples(runs[f'patcal_{t.name}'], dt) for t in training] + \
        [repertoire.samples(runs[f'session_{s}'], dt) for s in cal_sessions]
    report = calibrate(patterns, cal, replace(det, thresholds=(np.inf,) * (6 * len(training))), margin=plan.margin,
                       rule='rate', rate=plan.false_alarm_rate, block=8.0)
    config = replace(det, thresholds=tuple(report['thresholds']))
    for name, r in report['patterns'].items():
        print(f'[task_patterns] {name}: thresholds x, y, z {np.round(np.array(r["thresholds"][:3]) * 1e3, 3)} mm, '
              f'{r["monitored_time"]:.0f} s judged in calibration', flush=True)

    if args.sweep:
        return sweep(patterns, config, sessions, runs, dt, plan.warmup, args.json, args.distances, args.settles)
    session_results = []
    for s, parts in sessions:
        result = judge_session(patterns, config, runs[f'session_{s}'], parts, dt, plan.warmup)
        result['seed'] = s
        session_results.append(result)
        print(f'[task_patterns] session {s}: {result["duration"]:.0f} s, judged {result["judged_share"]:.0%}, '
              f'false alarms {result["false_alarms"]} (tasks {result["false_alarm_tasks"]}), pattern changes {result["pattern_changes"]}, '
              f'judged by another pattern {result["judged_by_another_pattern"]} samples', flush=True)
    detections = []
    for task in training:
        for fault in faults[task.name]:
            mode, onset = fault.mode, fault.onset
            statuses, detector, _ = replay(patterns, config, fault.series, dt)
            at_onset = next((x for x in statuses if x.t >= onset), None)
            alarm = detector.alarms[0] if detector.alarms else None
            detections.append({'task': task.name, 'mode': list(mode), 'onset': onset,
                               'tip_effect': fault.tip_effect, 'observable': fault.observable,
                               'judged_at_onset': bool(at_onset is not None and at_onset.state == MONITORING),
                               'pattern_at_onset': at_onset.pattern if at_onset is not None else '',
                               'detected_at': None if alarm is None else alarm.t_d,
                               'delay': None if alarm is None or alarm.t_d < onset else alarm.t_d - onset,
                               'before_onset': bool(alarm is not None and alarm.t_d < onset)})
        print(f'[task_patterns] {task.name}: delays ' + ', '.join(
            ('-' if d['observable'] else 'unseen') if d['delay'] is None else f'{d["delay"]:.2f}'
            for d in detections[-len(faults[task.name]):]), flush=True)
    unknown = []
    for task in untrained:
        statuses, detector, alarms = replay(patterns, config, runs[f'test_{task.name}'], dt, rearm=True)
        monitored = [x for x in statuses if x.t >= plan.warmup]
        unknown.append({'task': task.as_dict(), 'inside_envelope': bool(envelope.contains(task)),
                        'judged_share': float(np.mean([x.state == MONITORING for x in monitored])),
                        'false_alarms': alarms, 'duration': float(statuses[-1].t)})
        print(f'[task_patterns] {task.name} (no pattern): judged {unknown[-1]["judged_share"]:.0%}, '
              f'false alarms {unknown[-1]["false_alarms"]}', flush=True)

    by_mode = {}
    for d in detections:
        by_mode.setdefault(d['mode'][0], []).append(d)
    summary = {
        'patterns': len(patterns.names), 'sessions': len(sessions),
        'healthy_session_time': sum(r['duration'] for r in session_results),
        'false_alarms_sessions': sum(len(r['false_alarms']) for r in session_results),
        'judged_share_sessions': float(np.mean([r['judged_share'] for r in session_results])),
        'judged_by_another_pattern': sum(r['judged_by_another_pattern'] for r in session_results),
        'faults': {mode: {'of': len(ds), 'detected': sum(d['delay'] is not None for d in ds),
                          'observable': sum(d['observable'] for d in ds),
                          'observable_detected': sum(d['observable'] and d['delay'] is not None for d in ds),
                          'before_onset': sum(d['before_onset'] for d in ds),
                          'judged_at_onset': sum(d['judged_at_onset'] for d in ds),
                          'median_delay': float(np.median([d['delay'] for d in ds if d['delay'] is not None]))
                          if any(d['delay'] is not None for d in ds) else None,
                          'worst_delay': max((d['delay'] for d in ds if d['delay'] is not None), default=None),
                          'paper_delay': PAPER_DELAYS[mode]} for mode, ds in by_mode.items()},
        'untrained_tasks_false_alarms': sum(len(u['false_alarms']) for u in unknown),
        'untrained_tasks_judged_share': float(np.mean([u['judged_share'] for u in unknown]))}
    print(json.dumps(summary, indent=1))
    if args.plot:
        figure(patterns.names, session_results, detections, args.plot)
        print(f'wrote {args.plot}')
    if args.json:
        from softfd_sim.sim_bench import write_results
        write_results(args.json, 'task_patterns', detections, summary=summary, sessions=session_results,
                      untrained_tasks=unknown, calibration=report, simulation_wall_time=sim_wall,
                      seeds={'training': train_seed, 'calibration': [cal_seed, *cal_sessions], 'test': test_seed,
                             'sessions': session_seeds})
    return 0


def sweep(patterns, config, sessions, runs, dt, warmup, path, distances, settles) -> int:
    """False alarms (and where they came) and the share judged in the validation sessions for a grid of the
    recall's parameters."""
    rows = []
    for distance in distances:
        for settle in settles:
            c = replace(config, max_command_distance=distance, pattern_settle=settle)
            results = [judge_session(patterns, c, runs[f'session_{s}'], parts, dt, warmup) for s, parts in sessions]
            rows.append({'max_command_distance': distance, 'pattern_settle': settle,
                         'false_alarms': sum(len(r['false_alarms']) for r in results),
                         'false_alarm_where': [(task, previous, round(after, 2)) for r in results for task, previous, after
                                               in zip(r['false_alarm_tasks'], r['false_alarm_previous_tasks'],
                                                      r['false_alarm_after_change'])],
                         'judged_share': float(np.mean([r['judged_share'] for r in results])),
                         'healthy_time': sum(r['duration'] for r in results)})
            print(f'[task_patterns] sweep: max_command_distance {distance:g}, pattern_settle {settle:g} s: '
                  f'{rows[-1]["false_alarms"]} false alarms in {rows[-1]["healthy_time"]:.0f} s, judged '
                  f'{rows[-1]["judged_share"]:.0%}; (task, previous task, s after the change): '
                  f'{rows[-1]["false_alarm_where"]}', flush=True)
    if path:
        from softfd_sim.sim_bench import write_results
        write_results(path, 'task_patterns_sweep', rows, seeds=[s for s, _ in sessions])
    return 0


def figure(names: list, sessions: list, detections: list, path) -> None:
    """Left: per pattern the largest healthy FD signal / threshold over the sessions (1: an alarm). Right: per
    task and fault mode the detection delay, beside the paper's."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.5))
    x = np.arange(len(names))
    peaks = [max(r['max_ratio_per_pattern'].get(n, 0.0) for r in sessions) for n in names]
    a.bar(x, peaks)
    a.axhline(1.0, color='k', lw=1, ls='--')
    a.set_xticks(x, names, rotation=45, ha='right', fontsize=7)
    a.set_ylabel('largest healthy FD signal / threshold')
    a.set_title(f'{len(sessions)} healthy sessions through every task')
    modes = sorted(PAPER_DELAYS)
    for j, mode in enumerate(modes):
        ds = [d for d in detections if d['mode'][0] == mode]
        xs = [names.index(d['task']) + 0.25 * (j - 1) for d in ds]
        ys = [d['delay'] if d['delay'] is not None else np.nan for d in ds]
        line = b.scatter(xs, ys, s=14, label=mode)
        b.axhline(PAPER_DELAYS[mode], color=line.get_facecolor()[0], lw=1, ls='--')
        missed = [xx for xx, d in zip(xs, ds) if d['delay'] is None and d['observable']]
        b.scatter(missed, [0.0] * len(missed), marker='x', color=line.get_facecolor()[0])
        unseen = [xx for xx, d in zip(xs, ds) if d['delay'] is None and not d['observable']]
        b.scatter(unseen, [0.0] * len(unseen), marker='o', facecolors='none', color=line.get_facecolor()[0])
    b.set_xticks(x, names, rotation=45, ha='right', fontsize=7)
    b.set_ylabel('detection delay, s')
    b.set_title('every fault mode on every task (x: missed; o: unseen by the tip; dashed: the paper)', fontsize=9)
    b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == '__main__':
    sys.exit(main())
