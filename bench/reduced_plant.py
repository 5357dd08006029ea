"""The hyper-reduced trunk (`softfd_sim.reduced_model`) against the full FEM: accuracy on an input the fit
did not see, and speed side by side (issue #14 items 5-6).

    python3 bench/reduced_plant.py --modes 20 30 45 --json bench/results/reduced_plant.json \
        --plot bench/results/reduced_plant.png [--order 2] [--save-model trunk.reduced.npz]

Training snapshots: the full model (prototype plant) under programs unlike the demo's (``--programs``,
`PROGRAMS`: sums of sines at other periods and phases, sequences of steps, held inflations), every second
step kept. Held out: the demo's own input (`softfd_monitor.demo.Plan`), from rest, for ``--check`` s: the
tip's error against the full model, max and rms, beside the tip's range. The trunk's extremes: each of
`INFLATIONS` held from rest for its `DURATIONS`, the tip's displacement, full and reduced (issue #14 item
4's lift and sideways motion). Speed: the full and each reduced model on the demo's input from rest, in
this process, alternately (``--rounds``), steps/s and the ratio.

The full quadratic plant takes 2-9 s per step (its walls buckle under vacuum): ``--cache DIR`` keeps each
full-model run (a training program or the held-out check) in DIR, named for the plant, mesh, order, program
and duration, and reads it back instead of running it again; ``--full-only PROGRAM ...|check`` fills the cache
with those runs and stops, so that separate processes can run them side by side, e.g.

    python3 bench/reduced_plant.py --order 2 --cache /var/tmp/rp --full-only sines &
    python3 bench/reduced_plant.py --order 2 --cache /var/tmp/rp --full-only sines-reverse &
    python3 bench/reduced_plant.py --order 2 --cache /var/tmp/rp --full-only check
    python3 bench/reduced_plant.py --order 2 --cache /var/tmp/rp --programs sines sines-reverse \
        --speed-seconds 0.5 --json ...
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np

from softfd_monitor.demo import Plan
from softfd_sim import reduced_model
from softfd_sim.input_program import InputProgram
from softfd_sim.mesh import build_trunk_mesh
from softfd_sim.progress import sim_time_bar
from softfd_sim.sim_bench import write_results
from softfd_sim.threads import single_threaded_blas
from softfd_sim.reduced_trunk import ReducedTrunk
from softfd_sim.trunk import TrunkSimulator, prototype_plant

SINES = {'type': 'sines', 'offset': 0.1, 'terms': [
    {'amplitude': 0.5, 'period': 6.0, 'phase': [0.0, 2.0944, 4.1888]},
    {'amplitude': 0.4, 'period': 10.0, 'phase': [0.0, 1.0, 2.0]}]}
# the tip circling the other way from the demo's, at other periods, over an extension common to the chambers
SINES_REVERSE = {'type': 'sines', 'offset': 0.25, 'terms': [
    {'amplitude': 0.45, 'period': 5.0, 'phase': [0.0, 4.1888, 2.0944]},
    {'amplitude': 0.35, 'period': 9.0}]}
STEPS = {   # 2 s each; 'mixed': chambers against each other from the start; 'vacuum-last': one chamber at a time,
            # then all, vacuum only at 8 s (the full quadratic plant is slowest under vacuum, where its walls
            # buckle: held vacuum costs it 15-20 min per simulated second, the sines about 1 min)
    'mixed': [[1, 0, 0], [-1, 1, 0], [0, -1, 1], [1, 1, 1], [-1, -1, -1], [1, -1, 1]],
    'vacuum-last': [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [-1, -1, -1], [1, -1, 1]],
}
# held inflation from rest (never a vacuum: the full quadratic plant computes them at the sines' pace): the
# trunk's extremes, which the sines never reach (full inflation of every chamber, one chamber alone)
INFLATIONS = {'all': [1.0, 1.0, 1.0], '0': [1.0, 0.0, 0.0], '1': [0.0, 1.0, 0.0], '2': [0.0, 0.0, 1.0]}
PROGRAMS = {'sines': SINES, 'sines-reverse': SINES_REVERSE} | {
    f'steps-{name}': {'type': 'steps', 'steps': [{'at': 2.0 * k, 'u': u} for k, u in enumerate(steps)]}
    for name, steps in STEPS.items()} | {
    f'inflate-{name}': {'type': 'constant', 'offset': u} for name, u in INFLATIONS.items()}
DURATIONS = {f'inflate-{name}': 3.0 for name in INFLATIONS}     # s (the trunk settles within 2 s); others: --train


def run(sim, program, duration, keep_every=0, desc=None):
    """From rest: (kept positions (S, N, 3), tip (T, 3), wall s)."""
    sim.reset()
    n = int(round(duration / sim.dt))
    X, Y = [], np.empty((n, 3))
    bar = sim_time_bar(n, desc, sim.dt, disable=desc is None)
    start = time.perf_counter()
    for k in range(n):
        sim.step(program(sim.time))
        Y[k] = sim.end_effector()[:3]
        if keep_every and k % keep_every == keep_every - 1:
            X.append(sim.x.copy())
        bar.update(1)
    wall = time.perf_counter() - start
    bar.close()
    return np.array(X), Y, wall


def cached_run(cache, sim, name, program: dict, duration, keep_every=0):
    """`run` of the full model from rest, or its result read from the directory ``cache`` (None: no cache).
    The file's name holds the program's CRC-32, so a changed program or plant is never read as another."""
    if cache is None:
        return run(sim, InputProgram.from_mapping(program), duration, keep_every, desc=name)[:2]
    key = json.dumps([program, duration, keep_every, sim.dt, repr(sim.material), repr(sim.pneumatics),
                      sim.mesh.nodes.shape], sort_keys=True)
    path = Path(cache) / f'{name.replace(" ", "_")}-{duration:g}s-{zlib.crc32(key.encode()):08x}.npz'
    if path.exists():
        with np.load(path) as f:
            print(f'{name}: read from {path}', flush=True)
            return f['X'], f['Y']
    X, Y, _ = run(sim, InputProgram.from_mapping(program), duration, keep_every, desc=name)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path.with_suffix('.part.npz'), X=X, Y=Y)
    path.with_suffix('.part.npz').replace(path)
    return X, Y


def sample_springs(mesh, material, pneumatics, source: str, target: str, max_snapshots: int = 200) -> int:
    """The model in ``source`` with its ring springs sampled (`reduced_model.with_spring_sample`, at the model's
    ECSW tolerance) over the states its own reduced trunk visits under its training programs (every spring
    summed, the tangent made every step: the equations it was checked with), every second step, at most
    ``max_snapshots`` evenly spaced as `reduced_model.fit` keeps; written to ``target``."""
    model = reduced_model.load(source)
    red = ReducedTrunk(mesh, material, pneumatics, model=replace(model, springs=None, spring_xi=None),
                       tangent_every=1)
    Q = []
    for name in model.info['training']:
        program = InputProgram.from_mapping(PROGRAMS[name])
        red.reset()
        for k in range(int(round(DURATIONS.get(name, model.info['train_s']) / red.dt))):
            red.step(program(red.time))
            if k % 2 == 1:
                Q.append(red.q.copy())
    pick = np.unique(np.linspace(0, len(Q) - 1, min(max_snapshots, len(Q))).round().astype(int))
    sampled = reduced_model.with_spring_sample(model, red.elasticity.rings, np.array(Q)[pick], model.info['tol'])
    sampled.info['spring_source'] = ("the reduced trunk's own runs of its training programs "
                                     "(bench/reduced_plant.py --sample-springs)")
    reduced_model.save(target, sampled)
    print(f'{sampled.info["springs"]} of {sampled.info["springs_total"]} springs over '
          f'{sampled.info["spring_snapshots"]} snapshots; written to {target}')
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--mesh', default='default')
    parser.add_argument('--order', type=int, default=1, choices=(1, 2))
    parser.add_argument('--train', type=float, default=12.0, help='s of each training program (but DURATIONS)')
    parser.add_argument('--check', type=float, default=16.0, help='s of the held-out demo input')
    parser.add_argument('--modes', type=int, nargs='+', default=[20, 30, 45])
    parser.add_argument('--programs', nargs='+', choices=sorted(PROGRAMS), default=['sines', 'steps-mixed'],
                        help='the training programs (PROGRAMS)')
    parser.add_argument('--tol', type=float, default=1e-2, help='ECSW tolerance')
    parser.add_argument('--rounds', type=int, default=2)
    parser.add_argument('--speed-seconds', type=float, default=8.0, help='s of the demo input per speed run')
    parser.add_argument('--json')
    parser.add_argument('--plot')
    parser.add_argument('--save-model', help='write the reduced model of the last --modes here')
    parser.add_argument('--cache', help='a directory keeping the full model\'s runs (see above)')
    parser.add_argument('--sample-springs', metavar='FILE',
                        help="sample FILE's ring springs (ECSW at its own tolerance) on the reduced trunk's own runs "
                             "of its training programs (every spring, the tangent every step), write --save-model, stop")
    parser.add_argument('--full-only', nargs='+', choices=sorted(PROGRAMS) + ['check'],
                        help='fill --cache with these runs of the full model and stop')
    args = parser.parse_args(argv)
    if args.full_only and not args.cache:
        parser.error('--full-only needs --cache (where its runs go)')
    single_threaded_blas()
    material, pneumatics = prototype_plant()
    mesh = build_trunk_mesh(resolution=args.mesh, order=args.order)
    if args.sample_springs:
        if not args.save_model:
            parser.error('--sample-springs needs --save-model (where the sampled model goes)')
        return sample_springs(mesh, material, pneumatics, args.sample_springs, args.save_model)
    full = TrunkSimulator(mesh, material, pneumatics)
    demo_program = Plan().program()
    demo = InputProgram.from_mapping(demo_program)
    tag = f'{args.mesh} order {args.order}'
    def full_run(name):                         # (kept positions, tip) of a training program
        return cached_run(args.cache, full, f'{tag} training {name}', PROGRAMS[name], DURATIONS.get(name, args.train),
                          keep_every=2)

    runs = args.full_only or args.programs + ['check']
    trained = {name: full_run(name) for name in runs if name != 'check'}
    if 'check' in runs:
        Y_full = cached_run(args.cache, full, f'{tag} demo input', demo_program, args.check)[1]
    if args.full_only:
        return 0
    snapshots = np.concatenate([X for X, _ in trained.values()])
    # the trunk's extremes (issue #14 item 4): each held inflation's tip displacement from rest after DURATIONS s
    rest_tip = full.rest_shape[full.mesh.cap_top].mean(axis=0)
    extremes = {name: (trained[name] if name in trained else full_run(name))[1][-1] - rest_tip
                for name in DURATIONS}
    span = np.ptp(Y_full, axis=0)
    print(f'{len(snapshots)} snapshots; the tip ranges {span[0] * 1e3:.1f} x {span[1] * 1e3:.1f} x '
          f'{span[2] * 1e3:.1f} mm under the demo input', flush=True)
    results, curves, models = [], {}, {}
    for r in args.modes:
        start = time.perf_counter()
        model = reduced_model.fit(full, snapshots, r=r, tol=args.tol,
                                  info={'plant': 'prototype', 'mesh': args.mesh, 'order': args.order})
        fit_time = time.perf_counter() - start
        red = ReducedTrunk(mesh, material, pneumatics, model=model)
        _, Y_red, _ = run(red, demo, args.check)
        err = np.linalg.norm(Y_red - Y_full, axis=1)
        curves[r], models[r] = Y_red, (model, red)
        reached = {name: run(red, InputProgram.from_mapping(PROGRAMS[name]), seconds)[1][-1] - rest_tip
                   for name, seconds in DURATIONS.items()}
        results.append({'r': r, 'cells': len(model.cells), 'cells_total': len(full.elasticity.cells),
                        'fit_s': round(fit_time, 1), 'tip_error_max_mm': float(err.max() * 1e3),
                        'tip_error_rms_mm': float(np.sqrt(np.mean(err ** 2)) * 1e3),
                        'newton_per_step': red.solver.stats.total_newton / red.solver.stats.steps,
                        'extremes_mm': {name: {'full': (extremes[name] * 1e3).round(2).tolist(),
                                               'reduced': (d * 1e3).round(2).tolist()} for name, d in reached.items()}})
        print(f'r = {r}: {len(model.cells)} of {len(full.elasticity.cells)} cells (fit {fit_time:.0f} s); tip error '
              f'max {err.max() * 1e3:.2f} mm, rms {results[-1]["tip_error_rms_mm"]:.2f} mm; held inflation, tip '
              f'moved (mm), full / reduced: ' + ', '.join(
                  f'{name} {np.round(extremes[name] * 1e3, 1).tolist()} / {np.round(d * 1e3, 1).tolist()}'
                  for name, d in reached.items()), flush=True)
    # speed, side by side: the full model and each reduced one in turn, on the same input from rest
    steps = int(round(args.speed_seconds / full.dt))
    speed = {'full': []} | {r: [] for r in args.modes}
    for _ in range(args.rounds):
        speed['full'].append(steps / run(full, demo, steps * full.dt)[2])
        for r in args.modes:
            speed[r].append(steps / run(models[r][1], demo, steps * full.dt)[2])
    for row in results:
        row['steps_per_s'] = [round(s, 1) for s in speed[row['r']]]
        row['speedup'] = [round(s / f, 2) for s, f in zip(speed[row['r']], speed['full'])]
        print(f'r = {row["r"]}: {row["steps_per_s"]} steps/s, {row["speedup"]} x the full model '
              f'({[round(s, 1) for s in speed["full"]]} steps/s)', flush=True)
    if args.save_model:
        model = models[args.modes[-1]][0]
        reduced_model.save(args.save_model, model, {'tip_error_max_mm': results[-1]['tip_error_max_mm'],
                                                     'held_out': 'the demo input', 'check_s': args.check,
                                                     'training': args.programs, 'train_s': args.train,
                                                     'source': 'bench/reduced_plant.py'})
    if args.json:
        write_results(args.json, 'reduced_plant', results, mesh=args.mesh, order=args.order, tol=args.tol,
                      snapshots=len(snapshots), programs=args.programs, train_s=args.train, check_s=args.check,
                      speed_s=args.speed_seconds, full_steps_per_s=speed['full'],
                      tip_range_mm=(span * 1e3).tolist())
    if args.plot:
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        t = np.arange(1, len(Y_full) + 1) * full.dt
        fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for i, (ax, name) in enumerate(zip(axes, 'xyz')):
            ax.plot(t, Y_full[:, i] * 1e3, 'k', lw=2, label='full FEM')
            for r in args.modes:
                ax.plot(t, curves[r][:, i] * 1e3, lw=1, label=f'reduced, r = {r}')
            ax.set_ylabel(f'tip {name}, mm')
        axes[0].legend(loc='upper right', fontsize=8)
        axes[0].set_title(f'Held-out input (the demo\'s): the full FEM ({args.mesh} mesh, order {args.order}) '
                          'and its hyper-reduced models', fontsize=10)
        axes[-1].set_xlabel('t, s')
        fig.tight_layout()
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.plot, dpi=110)
    return 0


if __name__ == '__main__':
    sys.exit(main())
