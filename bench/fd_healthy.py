"""False alarms over long healthy monitoring: the demo's plant simulated once, many mocap noise draws.

    ./softfd exec python bench/fd_healthy.py --demo demo_output --duration 1800 --seeds 1 2 3 4 \
        --plant-cache /tmp/plant_1800.npz --json bench/results/fd_healthy.json

The simulated trunk is deterministic: a healthy run's truth depends on the input alone, and what
differs from one run to the next is the mocap's noise and hidden markers. So this simulates the
demo's plan once for ``--duration`` s (`SimDriver`, fem_sim's simulator and watchdog, with the true
markers of every step kept; cached in ``--plant-cache``), then per seed draws the mocap
(`MocapModel`, the plan's noise and dropout rate), estimates y (`EndEffectorEstimator`, mocap_state's
code, the plan's velocity window) and replays the detector (`FaultDetector.run`, the offline replay
calibration uses, commands by stamp) with the demo's model and the thresholds file's ``thresholds``,
``window_length``, ``observer_gain`` and ``warmup``. What the nodes add, the transport (samples lost,
gaps, arrival order), is measured through them (`bench/fd_soak.py`, docs/fault_detection.md section 1).

Per seed: the monitored time; every false alarm, i.e. every rising crossing of a threshold by an FD
signal after the warm-up (the live node latches the first and is re-armed by hand: the count here is
what re-arming at once would have shown), with its time, channel and ratio; the largest FD signal /
threshold per channel; the blocks (the thresholds file's block length) whose maximum crossed a
threshold, the observed rate beside the rate the thresholds file predicts. And the plant's own
repeatability: per input period, the largest distance of the true tip from where it was one period
before. Writes the JSON and a PNG (the largest ratio per block against time,
per seed; the plant's departure per period beside).

With ``--split S`` it also does what a lab does before it trusts a detector for hours: thresholds
recalibrated by the rate rule (the plan's target and block) on the FD signals of other draws
(``--calibration-seeds``) before S, judged on the ``--seeds`` after S, plant periods the calibration
never saw (the detector runs on from 0 s: a monitor that has been running).
"""

from __future__ import annotations

import os

os.environ.setdefault('NUMBA_THREADING_LAYER', 'workqueue')   # fork() is unsafe after GNU OpenMP started

import argparse
import json
import multiprocessing
import sys
import time
from pathlib import Path

import numpy as np

from softfd_identify.model import ConstantModel
from softfd_identify.training_data import Samples
from softfd_monitor.calibrate import GumbelTail, block_maxima, healthy_signals, read_thresholds, thresholds_by
from softfd_monitor.demo import Plan
from softfd_monitor.end_effector import EndEffectorEstimator, EstimatorConfig
from softfd_monitor.fault_detector import DetectorConfig
from softfd_sim.input_program import InputProgram
from softfd_sim.mocap_model import MocapModel
from softfd_sim.sim_bench import write_results
from softfd_sim.progress import sim_time_bar
from softfd_sim.sim_driver import MARKER_LABELS, DriverConfig, SimDriver
from softfd_sim.trunk import DEFAULT_MARKERS


def simulate_plant(plan: Plan, duration: float, cache: Path | None) -> dict:
    """t (k,), u_applied (k, 3) over the step ending at t, y_true (k, 6), markers (k, K, 3): noise-free;
    solver (k, 4): each step's CG iterations, Newton iterations, final relative residual, refreshes so far."""
    if cache is not None and cache.exists():
        data = dict(np.load(cache))
        if data['t'][-1] >= duration - 1e-6 and str(data['plan']) == json.dumps(plan.__dict__, sort_keys=True):
            k = np.searchsorted(data['t'], duration + 1e-9)
            print(f'[fd_healthy] plant from {cache} ({data["t"][-1]:.0f} s cached)', flush=True)
            return {key: v[:k] for key, v in data.items() if key != 'plan'}
    driver = SimDriver(DriverConfig(mesh=plan.mesh, plant=plan.plant, mocap_noise_std=0.0,
                                    mocap_dropout_rate=0.0, mocap_latency=0.0))
    program = InputProgram.from_mapping(plan.program())
    n = int(round(duration / driver.config.dt))
    out = {'t': np.empty(n), 'u': np.empty((n, 3)), 'y_true': np.empty((n, 6)),
           'markers': np.empty((n, len(DEFAULT_MARKERS), 3)), 'solver': np.empty((n, 4))}
    sim = driver.sim
    stats = sim.solver.stats
    for k in sim_time_bar(n, 'plant', driver.config.dt, iterable=range(n)):
        driver.command(program(sim.time))
        r = driver.step()
        out['t'][k], out['u'][k], out['y_true'][k] = r.time, r.u_applied, r.y
        out['markers'][k] = sim.markers(sim.cap_pose())
        out['solver'][k] = stats.iterations, stats.newton, stats.newton_residual, stats.refreshes
    if cache is not None:
        np.savez(cache, plan=json.dumps(plan.__dict__, sort_keys=True), **out)
    return out


def measured(plan: Plan, plant: dict, seed: int) -> Samples:
    """The end-effector samples mocap_state would publish from one draw of the mocap."""
    mocap = MocapModel(plan.mocap_noise, plan.mocap_dropout, 0.0, seed)
    est = EndEffectorEstimator(EstimatorConfig(template=DEFAULT_MARKERS, velocity_window=plan.velocity_window))
    out = []
    for t, markers in zip(plant['t'], plant['markers']):
        mocap.capture(t, markers)
        out += est.outputs(mocap.deliver(t), MARKER_LABELS)
    t_y, y = zip(*out)
    return Samples(np.asarray(t_y), np.asarray(y))


def crossings(t: np.ndarray, ratio: np.ndarray) -> list[dict]:
    """Every rising crossing of 1 by any channel's ratio (k, p): time, channel (1-based) and ratio."""
    over = ratio > 1.0
    rising = over & ~np.vstack([np.zeros((1, over.shape[1]), bool), over[:-1]])
    return [{'t': float(t[k]), 'channel': f'y{i + 1}', 'ratio': float(ratio[k, i])}
            for k, i in zip(*np.nonzero(rising))]


def plant_departure(plan: Plan, plant: dict) -> np.ndarray:
    """Per whole input period after the warm-up but the first: max over it of |tip(t) - tip(t - period)|, m."""
    dt = plant['t'][1] - plant['t'][0]
    n = int(round(plan.period / dt))
    first = int(np.ceil(plan.warmup / plan.period)) * n
    p = plant['y_true'][first:, :3]
    periods = p[:len(p) // n * n].reshape(-1, n, 3)
    return np.linalg.norm(np.diff(periods, axis=0), axis=2).max(axis=1)


def fd_signals(model, config: DetectorConfig, plan: Plan, plant: dict, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """One mocap draw's monitoring: the stamps (k,) and FD signals (k, p) after the warm-up."""
    u = Samples(plant['t'] - (plant['t'][1] - plant['t'][0]), plant['u'])
    [(t, signal)] = healthy_signals(model, [(u, measured(plan, plant, seed))], config)
    return t, signal


SHARED = {}


def shared_fd_signals(seed: int) -> tuple[np.ndarray, np.ndarray]:
    return fd_signals(seed=seed, **SHARED)


def judged(seed: int, t: np.ndarray, signal: np.ndarray, thresholds: np.ndarray, block: float) -> dict:
    """One run's false alarms, peaks and block maxima against ``thresholds``."""
    ratio = signal / thresholds
    block_max = block_maxima([(t, ratio)], block).max(axis=1)        # any channel's, per whole block
    n_blocks = len(block_max)
    alarms = crossings(t, ratio)
    return {'seed': seed, 'from': float(t[0]), 'monitored_s': float(t[-1] - t[0]), 'samples': len(t),
            'false_alarms': len(alarms), 'alarms': alarms, 'peak_ratio': ratio.max(axis=0).tolist(),
            'blocks': n_blocks, 'blocks_over': int(np.sum(block_max > 1.0)),
            'block_start': (t[0] + block * np.arange(n_blocks)).tolist(), 'block_max_ratio': block_max.tolist()}


def summarised(name: str, runs: list, thresholds: np.ndarray, predicted: float | None, block: float) -> dict:
    hours = sum(r['monitored_s'] for r in runs) / 3600.0
    over = sum(r['blocks_over'] for r in runs)
    out = {'thresholds': thresholds.tolist(), 'monitored_h': hours, 'longest_run_s': max(r['monitored_s'] for r in runs),
           'false_alarms': sum(r['false_alarms'] for r in runs), 'blocks_over': over,
           'observed_rate_per_h': over / hours, 'predicted_rate_per_h': predicted, 'block_s': block, 'runs': runs}
    for r in runs:
        first = f', first at {r["alarms"][0]["t"]:.2f} s on {r["alarms"][0]["channel"]}' if r['alarms'] else ''
        print(f'[fd_healthy] {name}, seed {r["seed"]}: {r["monitored_s"]:.0f} s monitored from {r["from"]:.0f} s, '
              f'{r["false_alarms"]} false alarm(s){first}; peak ratio {max(r["peak_ratio"]):.2f}; '
              f'{r["blocks_over"]}/{r["blocks"]} blocks over', flush=True)
    print(f'[fd_healthy] {name}: {hours:.2f} h monitored, {out["false_alarms"]} false alarm(s), {over} block(s) over '
          f'a threshold: {over / hours:.2f}/h observed against {predicted:.3g}/h predicted', flush=True)
    return out


def plot(path: Path, plan: Plan, sets: dict, departure: np.ndarray) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(sets) + 1, 1, figsize=(10, 3 + 2.2 * len(sets)), sharex=True)
    for a, (name, s) in zip(axes, sets.items()):
        for r in s['runs']:
            a.plot(np.asarray(r['block_start']) + s['block_s'] / 2, r['block_max_ratio'], '.-', lw=0.8, ms=3,
                   label=f'seed {r["seed"]}')
        a.axhline(1.0, color='k', lw=1)
        a.set_ylabel('largest FD signal /\nthreshold per block')
        a.set_title(f'{name}: {s["false_alarms"]} false alarm(s) in {s["monitored_h"]:.2f} h', fontsize=9)
        a.legend(fontsize=8, ncol=6)
    start = np.ceil(plan.warmup / plan.period) * plan.period
    axes[-1].plot(start + plan.period * (np.arange(len(departure)) + 1.5), departure * 1e3, '.-')
    axes[-1].set_ylabel('plant: tip vs one\nperiod before (mm)')
    axes[-1].set_xlabel('sim time (s)')
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--demo', type=Path, required=True, help='a demo folder (demo.json, model.npz, thresholds.yaml)')
    ap.add_argument('--thresholds', type=Path, help='thresholds file (default: the demo\'s thresholds.yaml)')
    ap.add_argument('--duration', type=float, default=1800.0, help='simulated time per run, s')
    ap.add_argument('--seeds', type=int, nargs='+', default=[1, 2, 3, 4], help='mocap draws monitored')
    ap.add_argument('--split', type=float, help='also recalibrate (rate rule, the plan\'s target and block) on the '
                    '--calibration-seeds before this sim time, and judge --seeds after it')
    ap.add_argument('--calibration-seeds', type=int, nargs='+', default=[11, 12])
    ap.add_argument('--jobs', type=int, default=2, help='mocap draws replayed at once (processes)')
    ap.add_argument('--plant-cache', type=Path, help='npz of the simulated plant, made once and reused')
    ap.add_argument('--json', type=Path, default=Path('bench/results/fd_healthy.json'))
    args = ap.parse_args(argv)
    plan = Plan.from_dict(json.loads((args.demo / 'demo.json').read_text())['plan'])
    if args.duration < plan.warmup + 2 * plan.period:
        ap.error(f'--duration must be at least the warm-up and two input periods, {plan.warmup + 2 * plan.period:g} s')
    if args.split is not None and not plan.warmup < args.split < args.duration:
        ap.error('--split must lie between the warm-up and --duration')
    thresholds_file = args.thresholds or args.demo / 'thresholds.yaml'
    config, info = read_thresholds(thresholds_file)
    block, predicted = info.block_length or plan.block, info.predicted_rate_per_hour
    model = ConstantModel.load(args.demo / 'model.npz')
    start = time.monotonic()
    plant = simulate_plant(plan, args.duration, args.plant_cache)
    plant_wall = time.monotonic() - start
    seeds = list(dict.fromkeys(args.seeds + (args.calibration_seeds if args.split is not None else [])))
    SHARED.update(model=model, config=config, plan=plan, plant=plant)   # to the workers by fork, not pickled
    with multiprocessing.get_context('fork').Pool(args.jobs) as pool:
        signals = dict(zip(seeds, pool.map(shared_fd_signals, seeds)))
    sets = {'demo thresholds': summarised('demo thresholds', [judged(s, *signals[s], np.asarray(config.thresholds),
                                                                      block) for s in args.seeds],
                                          np.asarray(config.thresholds), predicted, block)}
    if args.split is not None:
        before = [(t[t < args.split], r[t < args.split]) for t, r in (signals[s] for s in args.calibration_seeds)]
        tail = GumbelTail(block_maxima(before, block), block)
        th = thresholds_by('rate', before, plan.margin, plan.false_alarm_rate, block, tail)
        after = [judged(s, t[t >= args.split], r[t >= args.split], th, block)
                 for s, (t, r) in ((s, signals[s]) for s in args.seeds)]
        name = f'recalibrated on seeds {args.calibration_seeds} before {args.split:g} s, judged after'
        sets['held out'] = {**summarised(name, after, th, tail.rate(th), block), 'name': name,
                            'calibration': {'seeds': args.calibration_seeds, 'until': args.split,
                                            'blocks': int(sum(int((t[-1] - t[0]) // block) for t, _ in before))}}
    departure = plant_departure(plan, plant)
    solver = plant['solver']
    plant_summary = {'departure_mm': {'median': float(np.median(departure) * 1e3), 'max': float(departure.max() * 1e3),
                                      'periods_over_0.5mm': int(np.sum(departure > 5e-4)), 'periods': len(departure)},
                     'newton_steps': int(np.sum(solver[:, 1] > 0)), 'refreshes': int(solver[-1, 3]),
                     'residual_max': float(solver[:, 2].max())}
    print(f'[fd_healthy] plant: departs from its previous period by {departure.max() * 1e3:.2f} mm at most '
          f'({plant_summary["departure_mm"]["periods_over_0.5mm"]} of {len(departure)} periods over 0.5 mm)', flush=True)
    write_results(args.json, 'fd_healthy', [], demo=str(args.demo), thresholds_file=str(thresholds_file),
                  thresholds_note=info.note, plan=plan.__dict__, detector=config.__dict__, duration=args.duration,
                  plant_wall_time=plant_wall, plant=plant_summary, plant_departure_mm=(departure * 1e3).tolist(),
                  sets=sets)
    plot(args.json.with_suffix('.png'), plan, sets, departure)
    return 0


if __name__ == '__main__':
    sys.exit(main())
