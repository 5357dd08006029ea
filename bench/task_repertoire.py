"""The monitor on a lab's repertoire: a model trained on the envelope's tasks, judged on tasks it never saw.

    ./softfd exec python bench/task_repertoire.py --cache /tmp/repertoire --held-out 8 \
        --json bench/results/task_repertoire.json

What a lab meets when its trunk does many motions. On the demo's plant (its `Plan`: the converged trunk,
the mocap at 0.1 mm, 1 % hidden markers, 10 ms latency), in one process per run (`plant_runs.PlantRun`:
fem_sim's simulator and mocap, mocap_state's estimator, the nodes' code):

1. the training repertoire of the envelope (`softfd_identify.tasks`, `TaskEnvelope.training`), each task
   simulated from rest (mocap seed from the training range, `softfd_identify.seeds`), the full state kept
   every 10th step for the POD;
2. POD (r = 3 + 3) on the union of their snapshots, the identifier trained on the union of their
   measured runs (the first period of each skipped), the coverage of the lattice the training excited and
   the command-driven state predictor (`softfd_identify.coverage`);
3. thresholds calibrated (the rate rule at the demo's target) on the training tasks re-run with mocap seeds
   of the calibration range;
4. held-out tasks drawn from the envelope with seeds of the test range (`TaskEnvelope.draw`) and the two
   tasks outside it (`TaskEnvelope.outside`), each healthy: the largest FD signal / threshold while judged,
   false alarms, the share of the monitored time judged, and the model's open-loop NRMSE (1 s) beside
   persistence.

Options for what was tried beside: ``--per-task-thresholds`` (the thresholds of the training task whose
command history is nearest), ``--baselines FILE`` (instead of judging: the model against the linear, SINDy
and persistence baselines fitted on the same training runs, on every held-out task).

Runs are cached in ``--cache`` (one .npz per task and seed, and the model), so a re-run only re-judges.
Writes the JSON (`softfd_sim.sim_bench.write_results`) and with ``--plot`` a PNG (per task the largest
healthy FD signal / threshold and the largest after a fault's onset, with the share judged).
"""

from __future__ import annotations

import os

os.environ.setdefault('NUMBA_THREADING_LAYER', 'workqueue')

import argparse
import json
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from softfd_monitor.fault_detector import DetectorConfig

POD_EVERY = 5                 # of the cached snapshots (every 10th step) kept for the POD: about 1100


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--envelope', help='task envelope YAML (default: softfd_identify/config/task_envelope.yaml)')
    ap.add_argument('--cache', required=True, help='folder for the simulated runs (reused)')
    ap.add_argument('--held-out', type=int, default=8, help='tasks drawn from the envelope to judge on')
    ap.add_argument('--periods', type=float, default=3.0, help='input periods per run after the first')
    ap.add_argument('--passes', type=int, default=20)
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--after', type=float, default=6.0, help='s simulated after each fault onset')
    ap.add_argument('--max-command-distance', type=float, default=DetectorConfig().max_command_distance,
                    help="fd_monitor's max_command_distance (units of u; inf: judge on the state coverage alone)")
    ap.add_argument('--per-task-thresholds', action='store_true',
                    help='also judge with the thresholds of the training task whose lagged commands are nearest '
                         '(each calibrated by the margin rule on its own calibration run): an experiment')
    ap.add_argument('--baselines', help='instead of judging: the model against the baselines (linear, SINDy, '
                    'persistence) fitted on the same training runs, open loop on every held-out task; JSON path')
    ap.add_argument('--json', help='results JSON')
    ap.add_argument('--plot', help='PNG: per task the largest healthy and faulty FD signal / threshold')
    args = ap.parse_args(argv)

    from softfd_identify import seeds
    from softfd_identify.tasks import TaskEnvelope, default_envelope_path
    envelope = TaskEnvelope.from_yaml(args.envelope or default_envelope_path())
    cache = Path(args.cache)
    training = envelope.training()
    held_out = [envelope.draw(np.random.default_rng(s), f'test_{s}') for s in seeds.take('test', args.held_out)]
    outside = envelope.outside()
    train_seed, cal_seed, test_seed = seeds.take('training', 1)[0], seeds.take('calibration', 1)[0], \
        seeds.take('test', 1)[0]
    from softfd_monitor import repertoire
    from softfd_monitor.fault_recordings import fault_runs
    from softfd_monitor.demo import Plan
    keys = [f'train_{t.name}' for t in training] + [f'cal_{t.name}' for t in training] + \
        [f'test_{t.name}' for t in held_out + outside]
    jobs = [repertoire.Job(t, train_seed, repertoire.duration(t, args.periods), cache / f'train_{t.name}.npz', 10)
            for t in training]
    jobs += [repertoire.Job(t, cal_seed, repertoire.duration(t, args.periods), cache / f'cal_{t.name}.npz')
             for t in training]
    jobs += [repertoire.Job(t, test_seed, repertoire.duration(t, args.periods), cache / f'test_{t.name}.npz')
             for t in held_out + outside]
    start = time.monotonic()
    runs = dict(zip(keys, repertoire.run_all(Plan(), jobs, args.workers)))
    sim_wall = time.monotonic() - start
    print(f'[task_repertoire] {len(jobs)} runs ready ({time.monotonic() - start:.0f} s)', flush=True)
    plan_warmup, window = 10.0, 1.5
    faults = fault_runs(Plan(), held_out + outside, cache, args.after, test_seed, plan_warmup + window)
    sim_wall = time.monotonic() - start
    if args.baselines:
        return compare_baselines(training, held_out, runs, args)
    result = judge(envelope, training, held_out, outside, runs, faults, args)
    result['simulation_wall_time'] = sim_wall
    print(json.dumps(result['summary'], indent=1))
    if args.plot:
        figure(result['cases'], args.plot)
        print(f'wrote {args.plot}')
    if args.json:
        from softfd_sim.sim_bench import write_results
        write_results(args.json, 'task_repertoire', result['cases'], **{k: v for k, v in result.items() if k != 'cases'})
    return 0


def figure(cases: list, path) -> None:
    """Per task: the largest healthy FD signal / threshold while monitored, and per fault mode the largest after
    its onset (1: the threshold), with the share of the time judged."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    names = [c['task']['name'] for c in cases]
    x = np.arange(len(cases))
    fig, ax = plt.subplots(figsize=(10, 4.5))
    ax.bar(x - 0.2, [c['max_ratio_all'] for c in cases], 0.35, label='healthy: largest FD signal / threshold')
    ax.bar(x + 0.2, [max(f['max_ratio_after'] for f in c['faults']) for c in cases], 0.35,
           label='faulty: largest after the onset (any mode)')
    ax.axhline(1.0, color='k', lw=1, ls='--')
    for k, c in enumerate(cases):
        ax.text(k, 0.02, f'judged\n{c["judged_share"]:.0%}', ha='center', fontsize=7)
    ax.set_xticks(x, [f'{n}\n({c["task"]["kind"]})' for n, c in zip(names, cases)], fontsize=7)
    ax.set_ylabel('FD signal / threshold')
    ax.set_title('one model over the repertoire, judged on tasks it never saw (bench/task_repertoire.py)')
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def compare_baselines(training, held_out, runs, args) -> int:
    """The cached model (`judge` trains it) and the baselines fitted on the same training runs (after SETTLE),
    open loop over 1 s windows and observer-driven (gain 2) on each held-out task after the warm-up
    (`evaluate.evaluate`); writes --baselines."""
    from softfd_identify import baselines, evaluate
    from softfd_identify.model import ConstantModel
    from softfd_identify.training_data import resample, skip_start
    from softfd_monitor.repertoire import SETTLE, samples
    from softfd_sim.sim_bench import write_results
    model = ConstantModel.load(Path(args.cache) / 'model.npz')
    dt = 0.01
    train = []
    for task in training:
        train += skip_start(resample(*samples(runs[f'train_{task.name}'], dt), None, dt, 0.1, task.name), SETTLE)
    fitted = baselines.fit(train, baselines.NAMES)
    cases = []
    for task in held_out:
        series = resample(*samples(runs[f'test_{task.name}'], dt), None, dt, 0.1, task.name)
        result = evaluate.evaluate(model, series, skip=10.0, baselines=fitted)
        cases.append({'task': task.as_dict(), 'open_loop_nrmse': result['open_loop']['nrmse'],
                      'observer_nrmse': result['observer']['nrmse'],
                      'baselines': {name: {'open_loop_nrmse': r['open_loop']['nrmse'],
                                           'observer_nrmse': r['observer']['nrmse']}
                                    for name, r in result['baselines'].items()}})
        print(f'[task_repertoire] {task.name}:\n' + evaluate.table(result), flush=True)
    write_results(args.baselines, 'task_repertoire_baselines', cases, model_id=model.model_id)
    return 0


def per_task(model, det, training, runs, tasks, faults, cases, margin, samples) -> None:
    """The experiment of ``--per-task-thresholds``: thresholds that depend on the kind of motion. Each training
    task's thresholds are margin x its calibration run's largest FD signal; at every sample the thresholds used
    are those of the training task whose lagged commands (`coverage.lags`, at the sample's stamp) are nearest,
    so they follow the commands, never the measurement. Adds ``per_task`` to each case: the first alarm of
    the healthy run, and per fault the detection time and delay."""
    from dataclasses import replace
    from scipy.spatial import cKDTree
    from softfd_identify.coverage import TAUS, lags
    from softfd_monitor.calibrate import healthy_signals, thresholds_by
    from softfd_monitor.fault_detector import FaultDetector, MONITORING
    dt = 0.01
    points, labels, table = [], [], []
    for k, task in enumerate(training):
        run = runs[f'cal_{task.name}']
        table.append(thresholds_by('margin', healthy_signals(model, [samples(run)], det), margin, 0.0, 8.0))
        L = lags(run['u'], dt, TAUS)[int(3 * max(TAUS) / dt)::10]
        points.append(L.reshape(len(L), -1))
        labels += [k] * len(L)
    tree, labels, table = cKDTree(np.vstack(points)), np.array(labels), np.array(table)
    unlimited = replace(det, thresholds=(np.inf,) * 6)

    def first_alarm(run):
        statuses = [x for x in FaultDetector(model, unlimited).run(*samples(run)) if x.state == MONITORING]
        t_grid, L = run['t'] - dt, lags(run['u'], dt, TAUS)
        for x in statuses:
            k = max(int(np.searchsorted(t_grid, x.t, side='right')) - 1, 0)
            nearest = labels[tree.query(L[k].reshape(-1))[1]]
            if np.any(x.residual > table[nearest]):
                return float(x.t)
        return None

    for task, case in zip(tasks, cases):
        detections = []
        for mode, onset, run, _ in faults[task.name]:
            alarm = first_alarm(run)
            detections.append({'mode': list(mode), 'onset': onset, 'detected_at': alarm,
                               'delay': None if alarm is None or alarm < onset else alarm - onset})
        case['per_task'] = {'first_alarm': first_alarm(runs[f'test_{task.name}']), 'faults': detections}
        print(f'[task_repertoire] per-task thresholds, {task.name}: healthy alarm {case["per_task"]["first_alarm"]}; '
              'delays ' + ', '.join(_delay_cell(x) for x in detections), flush=True)


def _delay_cell(x: dict) -> str:
    if x['detected_at'] is None:
        return '-'
    return 'before onset' if x['delay'] is None else f'{x["delay"]:.2f}'


def judge(envelope, training, held_out, outside, runs, faults, args) -> dict:
    from softfd_identify.evaluate import open_loop_errors
    from softfd_identify.fd_observer import FDObserver
    from softfd_identify.pod import PODBasis
    from softfd_identify.trainer import TrainConfig, Trainer
    from softfd_identify.training_data import resample, skip_start
    from softfd_identify.model import ConstantModel
    from softfd_monitor.calibrate import calibrate
    from softfd_monitor.demo import Plan
    from softfd_monitor.fault_detector import FaultDetector, MONITORING, UNTRAINED
    from softfd_monitor.repertoire import SETTLE, samples as run_samples
    from dataclasses import replace

    plan = Plan()
    dt = plan.driver_config().dt
    samples = lambda run: run_samples(run, dt)          # noqa: E731
    cache, t0 = Path(args.cache), time.monotonic()
    model_path = cache / 'model.npz'
    if model_path.exists():
        model = ConstantModel.load(model_path)
        print(f'[task_repertoire] model from {model_path}', flush=True)
    else:
        train_runs = [runs[f'train_{t.name}'] for t in training]
        q = np.vstack([r['q'][::POD_EVERY] for r in train_runs])
        v = np.vstack([r['v'][::POD_EVERY] for r in train_runs])
        basis = PODBasis.fit(q, v, train_runs[0]['q_rest'], train_runs[0]['ee_nodes'])
        series = []
        for task, r in zip(training, train_runs):
            u, y = samples(r)
            series += resample(u, y, None, dt, 0.1, task.name)
        config = TrainConfig(passes=args.passes, skip=SETTLE)
        trainer = Trainer(basis, config).fit(series)
        model = trainer.model({'sources': [t.name for t in training], 'plant': plan.plant_model()})
        model.save(model_path)
    train_wall = time.monotonic() - t0
    print(f'[task_repertoire] model ready in {train_wall:.0f} s', flush=True)

    det = DetectorConfig(warmup=plan.warmup, max_command_distance=args.max_command_distance)
    cal = [samples(runs[f'cal_{t.name}']) for t in training]
    report = calibrate(model, cal, det, margin=plan.margin, rule='rate', rate=plan.false_alarm_rate,
                       block=8.0)
    thresholds = np.asarray(report['thresholds'])
    cases = []
    for group, tasks in (('held_out', held_out), ('outside', outside)):
        for task in tasks:
            u, y = samples(runs[f'test_{task.name}'])
            detector = FaultDetector(model, replace(det, thresholds=tuple(thresholds)))
            statuses = detector.run(u, y)
            t = np.array([s.t for s in statuses])
            state = np.array([s.state for s in statuses])
            ratio = np.array([s.residual / thresholds for s in statuses])
            monitored = t >= plan.warmup
            judged = state == MONITORING
            alarms = [s.t for s in statuses if s.state == 2][:1]
            tested = skip_start(resample(u, y, None, 0.01, 0.1, task.name), plan.warmup)
            err = np.vstack([open_loop_errors(FDObserver(model, 0.0), s, 1.0) for s in tested])
            persistence = np.vstack([s.y[100:] - s.y[:-100] for s in tested if len(s.t) > 100])
            spread = np.vstack([s.y for s in tested]).std(axis=0)
            cases.append({'group': group, 'task': task.as_dict(),
                          'inside_envelope': bool(envelope.contains(task)),
                          'duration': float(t[-1]), 'judged_share': float(judged[monitored].mean()),
                          'untrained_share': float((state == UNTRAINED)[monitored].mean()),
                          'max_ratio_judged': float(ratio[judged].max()) if judged.any() else None,
                          'max_ratio_all': float(ratio[monitored].max()),
                          'first_alarm': alarms[0] if alarms else None,
                          'open_loop_nrmse': (np.sqrt((err ** 2).mean(axis=0)) / spread).tolist(),
                          'persistence_nrmse': (np.sqrt((persistence ** 2).mean(axis=0)) / spread).tolist()})
            detections = []
            for mode, onset, run, _ in faults[task.name]:
                d = FaultDetector(model, replace(det, thresholds=tuple(thresholds)))
                st = d.run(*samples(run))
                state_at = next((x.state for x in st if x.t >= onset), None)
                alarm = d.alarms[0].t_d if d.alarms else None
                detections.append({'mode': list(mode), 'onset': onset, 'detected_at': alarm,
                                   'delay': None if alarm is None or alarm < onset else alarm - onset,
                                   'before_onset': bool(alarm is not None and alarm < onset),
                                   'judged_at_onset': bool(state_at == MONITORING),
                                   'max_ratio_after': float(max((np.max(x.residual / thresholds) for x in st
                                                                 if x.t >= onset), default=0.0))})
            cases[-1]['faults'] = detections
            print(f'[task_repertoire] {task.name} ({task.kind}): judged {cases[-1]["judged_share"]:.2f}, '
                  f'max ratio judged {cases[-1]["max_ratio_judged"]}, all {cases[-1]["max_ratio_all"]:.2f}, '
                  f'alarm {cases[-1]["first_alarm"]}; delays '
                  + ', '.join('-' if x['delay'] is None else f'{x["delay"]:.2f}' for x in detections), flush=True)
    if args.per_task_thresholds:
        per_task(model, det, training, runs, held_out + outside, faults, cases, plan.margin, samples)
    inside = [c for c in cases if c['group'] == 'held_out']
    delays = {}
    for c in inside:
        for x in c['faults']:
            delays.setdefault(x['mode'][0], []).append(x['delay'])
    return {'cases': cases, 'thresholds': thresholds.tolist(), 'calibration': report,
            'training_wall_time': train_wall, 'summary': {
                'held_out_tasks': len(inside),
                'false_alarms_held_out': sum(c['first_alarm'] is not None for c in inside),
                'judged_share_held_out': float(np.mean([c['judged_share'] for c in inside])),
                'false_alarms_outside': sum(c['first_alarm'] is not None for c in cases if c['group'] == 'outside'),
                'delays_held_out': {k: {'detected': sum(v is not None for v in d), 'of': len(d),
                                        'median': float(np.median([v for v in d if v is not None])) if any(
                                            v is not None for v in d) else None,
                                        'worst': max((v for v in d if v is not None), default=None)}
                                    for k, d in delays.items()}}}


if __name__ == '__main__':
    sys.exit(main())
