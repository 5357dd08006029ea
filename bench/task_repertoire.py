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

Runs are cached in ``--cache`` (one .npz per task and seed), so a re-run only re-trains and re-judges.
Writes the JSON (`softfd_sim.sim_bench.write_results`) and a PNG per held-out task (FD signal / threshold
against time, the judged stretches shaded).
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

WARMUP_PERIODS = 1.0          # of each task's input skipped in training (the start from rest)
HOLD_TIME = 30.0              # s a hold task runs


def task_duration(task, periods: float) -> float:
    """Sim s a task runs: ``periods`` input periods after the first, at least 40 s; a hold HOLD_TIME."""
    if not np.isfinite(task.period):
        return HOLD_TIME
    return float(max(40.0, task.period * (1 + periods)))


def simulate(task_dict: dict, duration: float, seed: int, every: int, path: str) -> str:
    """One healthy run of a task (in a worker process): PlantRun's series, and q, v every ``every`` steps."""
    from softfd_monitor.demo import Plan
    from softfd_monitor.plant_runs import PlantRun
    from softfd_sim.threads import single_threaded_blas
    single_threaded_blas()
    run = PlantRun(Plan(), seed, task_dict['program'])
    sim = run.driver.sim
    q, v, k = [], [], 0
    start = time.monotonic()
    while run.time < duration - 1e-9:
        run.step()
        k += 1
        if every and k % every == 0:
            q.append(sim.x.reshape(-1).copy())
            v.append(sim.v.reshape(-1).copy())
    arrays = run.arrays()
    if every:
        arrays.update(q=np.asarray(q), v=np.asarray(v), q_rest=sim.q_rest.reshape(-1),
                      ee_nodes=sim.mesh.cap_top)
    np.savez(path, **arrays)
    print(f'[task_repertoire] {task_dict["name"]} seed {seed}: {duration:g} s in {time.monotonic() - start:.0f} s',
          flush=True)
    return path


def run_all(jobs: list, cache: Path, workers: int) -> dict:
    """jobs: (key, task, duration, seed, every); the cached or freshly simulated arrays per key."""
    cache.mkdir(parents=True, exist_ok=True)
    todo = [(key, task, d, s, e) for key, task, d, s, e in jobs if not (cache / f'{key}.npz').exists()]
    if todo:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context('spawn')) as pool:
            for f in [pool.submit(simulate, task.as_dict(), d, s, e, str(cache / f'{key}.npz'))
                      for key, task, d, s, e in todo]:
                f.result()
    return {key: dict(np.load(cache / f'{key}.npz')) for key, *_ in jobs}


def samples(run: dict):
    from softfd_identify.training_data import Samples
    return Samples(run['t'], run['u']), Samples(run['t_y'], run['y'])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--envelope', help='task envelope YAML (default: softfd_identify/config/task_envelope.yaml)')
    ap.add_argument('--cache', required=True, help='folder for the simulated runs (reused)')
    ap.add_argument('--held-out', type=int, default=8, help='tasks drawn from the envelope to judge on')
    ap.add_argument('--periods', type=float, default=3.0, help='input periods per run after the first')
    ap.add_argument('--passes', type=int, default=20)
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--json', help='results JSON')
    ap.add_argument('--plot', help='PNG of the held-out runs')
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
    jobs = [(f'train_{t.name}', t, task_duration(t, args.periods), train_seed, 10) for t in training]
    jobs += [(f'cal_{t.name}', t, task_duration(t, args.periods), cal_seed, 0) for t in training]
    jobs += [(f'test_{t.name}', t, task_duration(t, args.periods), test_seed, 0) for t in held_out + outside]
    start = time.monotonic()
    runs = run_all(jobs, cache, args.workers)
    sim_wall = time.monotonic() - start
    print(f'[task_repertoire] {len(jobs)} runs ready ({sim_wall:.0f} s)', flush=True)
    result = judge(envelope, training, held_out, outside, runs, args)
    result['simulation_wall_time'] = sim_wall
    print(json.dumps(result['summary'], indent=1))
    if args.json:
        from softfd_sim.sim_bench import write_results
        write_results(args.json, 'task_repertoire', result['cases'], **{k: v for k, v in result.items() if k != 'cases'})
    return 0


def judge(envelope, training, held_out, outside, runs, args) -> dict:
    from softfd_identify.coverage import Coverage
    from softfd_identify.evaluate import open_loop_errors
    from softfd_identify.fd_observer import FDObserver
    from softfd_identify.pod import PODBasis
    from softfd_identify.trainer import TrainConfig, Trainer
    from softfd_identify.training_data import resample, skip_start
    from softfd_monitor.calibrate import calibrate
    from softfd_monitor.demo import Plan
    from softfd_monitor.fault_detector import DetectorConfig, FaultDetector, MONITORING, UNTRAINED
    from dataclasses import replace

    plan = Plan()
    train_runs = [runs[f'train_{t.name}'] for t in training]
    q = np.vstack([r['q'] for r in train_runs])
    v = np.vstack([r['v'] for r in train_runs])
    basis = PODBasis.fit(q, v, train_runs[0]['q_rest'], train_runs[0]['ee_nodes'])
    series = []
    for task, r in zip(training, train_runs):
        u, y = samples(r)
        skip = task.period * WARMUP_PERIODS if np.isfinite(task.period) else 5.0
        series += skip_start(resample(u, y, None, 0.01, 0.1, task.name), skip)
    t0 = time.monotonic()
    config = TrainConfig(passes=args.passes)
    trainer = Trainer(basis, config).fit(series)
    model = trainer.model({'sources': [t.name for t in training]})
    model.coverage = Coverage.fit(trainer)
    train_wall = time.monotonic() - t0
    print(f'[task_repertoire] trained on {len(series)} series in {train_wall:.0f} s', flush=True)

    det = DetectorConfig(warmup=plan.warmup)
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
            cases.append({'group': group, 'task': task.as_dict(), 'inside_envelope': envelope.contains(task),
                          'duration': float(t[-1]), 'judged_share': float(judged[monitored].mean()),
                          'untrained_share': float((state == UNTRAINED)[monitored].mean()),
                          'max_ratio_judged': float(ratio[judged].max()) if judged.any() else None,
                          'max_ratio_all': float(ratio[monitored].max()),
                          'first_alarm': alarms[0] if alarms else None,
                          'open_loop_nrmse': (np.sqrt((err ** 2).mean(axis=0)) / spread).tolist(),
                          'persistence_nrmse': (np.sqrt((persistence ** 2).mean(axis=0)) / spread).tolist()})
            print(f'[task_repertoire] {task.name} ({task.kind}): judged {cases[-1]["judged_share"]:.2f}, '
                  f'max ratio judged {cases[-1]["max_ratio_judged"]}, all {cases[-1]["max_ratio_all"]:.2f}, '
                  f'alarm {cases[-1]["first_alarm"]}', flush=True)
    inside = [c for c in cases if c['group'] == 'held_out']
    return {'cases': cases, 'thresholds': thresholds.tolist(), 'calibration': report,
            'training_wall_time': train_wall, 'summary': {
                'held_out_tasks': len(inside),
                'false_alarms_held_out': sum(c['first_alarm'] is not None for c in inside),
                'judged_share_held_out': float(np.mean([c['judged_share'] for c in inside])),
                'false_alarms_outside': sum(c['first_alarm'] is not None for c in cases if c['group'] == 'outside')}}


if __name__ == '__main__':
    sys.exit(main())
