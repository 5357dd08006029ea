"""The reduced trunk's step, mesh-free (`softfd_sim.reduced_trunk`): speed side by side and
accuracy against the full FEM on inputs the model was not fitted on.

    ./softfd exec python bench/reduced_trunk.py --cache /var/tmp/rp --output bench/results \
        [--previous-tree DIR] [--rounds 3]

Variants, each timed in a fresh process (one numba and one BLAS thread, as fem_sim runs), in turn, over
``--rounds`` rounds, on the demo's training input from rest after a warm-up (the steps alone, idle and then
the same stretch beside a spinning process, so the busy slowdown is a ratio measured side by side):

- ``shipped``: the demo's plant as fem_sim runs it (the packaged model, its sampled springs, the tangent
  assembled at most 10 steps before and updated by its secants in between);
- ``lag-3``: the same model with the tangent at most 3 steps old and no secant updates (the policy of the
  reduced step before the secant, session 26);
- ``lag-free``: the same model with every ring spring and the tangent made every step (the equations of
  the reduced step on the full mesh, stepped mesh-free);
- ``previous``: with ``--previous-tree DIR`` (a checkout of the tree whose reduced step worked on the full mesh, e.g.
  ``git worktree add /tmp/prev 0e4cdf8``), that tree's reduced step on its packaged model;
- ``full``: the full quadratic FEM (``--full-steps`` steps only: it runs ~1 step/s).

Accuracy: each reduced variant's tip (end effector) from rest under the held-out inputs whose full-FEM runs
``bench/reduced_plant.py --order 2 --cache DIR --full-only check sines`` left in ``--cache``: the demo's
input (8 s) and ``sines`` (8 s; the model was fitted on ``sines-reverse`` and held inflations): the
error's max and rms, mm. Writes ``reduced_trunk.json`` and ``reduced_trunk.png`` (the tips, and the speeds).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
VARIANTS = ('shipped', 'lag-3', 'lag-free', 'previous', 'full')
COUNTS = ('total_newton', 'factorizations', 'backtracks')          # SolverStats' counters, per step
HELD_OUT = {'demo input': 'default_order_2_demo_input-8s-', 'sines': 'default_order_2_training_sines-8s-'}


def worker(variant: str, steps: int, tips_for: dict) -> dict:
    """In this process: the variant's steps/s from rest after a 20-step warm-up (numba compiled), idle and
    then again beside a spinning process, and its tips under each program of ``tips_for`` ({label:
    (program dict, seconds)}). Only `sim.step` is timed. Uses only what the previous tree has too."""
    import time
    from dataclasses import replace

    from softfd_monitor.demo import Plan
    from softfd_sim.input_program import InputProgram
    from softfd_sim.sim_driver import DriverConfig, simulator
    from softfd_sim.threads import single_threaded_blas
    single_threaded_blas()
    config = DriverConfig(element_order=2, reduced_model='' if variant == 'full' else 'packaged')
    program = InputProgram.from_mapping(Plan().program())

    def build():
        sim = simulator(config)
        if variant in ('lag-free', 'lag-3'):
            from softfd_sim.reduced_trunk import ReducedTrunk
            model = replace(sim.model, springs=None, spring_xi=None) if variant == 'lag-free' else sim.model
            sim = ReducedTrunk(sim.mesh, sim.material, sim.pneumatics, sim.dt, model=model,
                               tangent_every=1 if variant == 'lag-free' else 3)
            if variant == 'lag-3':
                sim.solver.secant = False
        return sim

    def timed(busy: bool):
        """(steps/s, per step (Newton iterations, tangents made, line-search halvings), the simulator)."""
        sim = build()
        for _ in range(20):
            sim.step(program(sim.time))
        hog = subprocess.Popen([sys.executable, '-c', 'while True: pass']) if busy else None
        try:
            time.sleep(0.5 if busy else 0.0)
            stats = sim.solver.stats
            before = np.array([getattr(stats, k, 0) for k in COUNTS], float)
            start = time.perf_counter()
            for _ in range(steps):
                sim.step(program(sim.time))
            wall = time.perf_counter() - start
        finally:
            if hog:
                hog.kill()
                hog.wait()
        counts = (np.array([getattr(stats, k, 0) for k in COUNTS], float) - before) / steps
        return steps / wall, counts, sim

    def cost(call, n) -> float:
        start = time.perf_counter()
        for _ in range(n):
            call()
        return (time.perf_counter() - start) / n * 1e6

    (idle, (newton, tangents, halvings), sim), (busy, _, _) = timed(False), timed(True)
    parts = {}
    if variant in ('shipped', 'lag-3', 'lag-free'):     # where a step's time goes: its calls at the last state
        q = sim.q.copy()
        parts = {'force_us': cost(lambda: sim.solver.forces(q), 2000),
                 'tangent_us': cost(lambda: sim.solver.tangent(q), 200),
                 'tangents_per_step': tangents, 'halvings_per_step': halvings}
    tips = {}
    for label, (spec, seconds) in tips_for.items():
        sim, p = build(), InputProgram.from_mapping(spec)
        tip = []
        for _ in range(int(round(seconds / sim.dt))):
            sim.step(p(sim.time))
            tip.append(sim.end_effector()[:3])
        tips[label] = np.array(tip).tolist()
    return {'variant': variant, 'steps_per_s': idle, 'busy_steps_per_s': busy, 'busy_slowdown': idle / busy,
            'newton_iterations_per_step': newton, **parts, 'tips': tips}


def held_out(cache: Path) -> dict:
    """{label: (program, seconds, full-FEM tip (T, 3))} of the cached full runs."""
    sys.path.insert(0, str(HERE))
    from reduced_plant import PROGRAMS

    from softfd_monitor.demo import Plan
    programs = {'demo input': Plan().program(), 'sines': PROGRAMS['sines']}
    out = {}
    for label, prefix in HELD_OUT.items():
        found = sorted(cache.glob(prefix + '*.npz'))
        if found:
            with np.load(found[0]) as f:
                out[label] = (programs[label], 8.0, f['Y'])
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--output', default='bench/results')
    parser.add_argument('--cache', required=True, help="bench/reduced_plant.py's cache of full-FEM runs")
    parser.add_argument('--previous-tree', help='a checkout of the tree at 0e4cdf8 (its reduced step on the full mesh)')
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--steps', type=int, default=1500, help='timed steps per stretch')
    parser.add_argument('--full-steps', type=int, default=10, help='timed steps of the full FEM')
    parser.add_argument('--worker', nargs=3, metavar=('VARIANT', 'STEPS', 'TIPS_JSON'), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        variant, steps, tips_json = args.worker
        tips_for = json.loads(Path(tips_json).read_text())
        print('RESULT ' + json.dumps(worker(variant, int(steps), tips_for)))
        return 0
    references = held_out(Path(args.cache))
    if not references:
        parser.error(f'no full-FEM runs in {args.cache}: run bench/reduced_plant.py --order 2 --cache '
                     f'{args.cache} --full-only check sines first')
    variants = [v for v in VARIANTS if v != 'previous' or args.previous_tree]
    runs = {v: [] for v in variants}
    with tempfile.TemporaryDirectory() as scratch:
        tips_path = Path(scratch) / 'tips.json'
        tips_path.write_text(json.dumps({k: (p, s) for k, (p, s, _) in references.items()}))
        for round_ in range(args.rounds):
            for variant in variants:
                env = dict(os.environ, NUMBA_NUM_THREADS='1')
                if variant == 'previous':
                    tree = Path(args.previous_tree).resolve()
                    env['PYTHONPATH'] = os.pathsep.join(
                        [str(tree / p) for p in ('softfd_sim', 'softfd_monitor', 'softfd_identify')]
                        + [env.get('PYTHONPATH', '')])
                steps = args.full_steps if variant == 'full' else args.steps
                tips = tips_path if (round_ == 0 and variant != 'full') else Path(scratch) / 'none.json'
                if not tips.exists():
                    tips.write_text('{}')
                done = subprocess.run([sys.executable, __file__, '--cache', args.cache, '--worker', variant,
                                       str(steps), str(tips)], env=env, capture_output=True, text=True)
                line = [x for x in done.stdout.splitlines() if x.startswith('RESULT ')]
                if done.returncode or not line:
                    raise RuntimeError(f'{variant}: the worker failed\n{done.stderr[-3000:]}')
                runs[variant].append(json.loads(line[0][len('RESULT '):]))
                print(f"round {round_ + 1} {variant:9s} {runs[variant][-1]['steps_per_s']:8.1f} steps/s idle, "
                      f"{runs[variant][-1]['busy_steps_per_s']:8.1f} beside a busy core", flush=True)
    results = []
    for variant in variants:
        rates = [r['steps_per_s'] for r in runs[variant]]
        row = {'variant': variant, 'steps_per_s': rates, 'median_steps_per_s': float(np.median(rates)),
               'real_time_factor': float(np.median(rates)) * 0.01,
               'busy_slowdown': [r['busy_slowdown'] for r in runs[variant]],
               'newton_iterations_per_step': runs[variant][0]['newton_iterations_per_step'],
               **{k: float(np.median([r[k] for r in runs[variant]])) for k in
                  ('force_us', 'tangent_us', 'tangents_per_step', 'halvings_per_step') if k in runs[variant][0]}}
        for label, (_, _, Y) in references.items():
            tip = np.array(runs[variant][0]['tips'].get(label, []))
            if len(tip):
                err = np.linalg.norm(tip[:len(Y)] - Y, axis=1)
                row[f'{label} tip error max mm'] = float(err.max() * 1e3)
                row[f'{label} tip error rms mm'] = float(np.sqrt(np.mean(err ** 2)) * 1e3)
        results.append(row)
    for row in results:       # ratios within each round: the variants ran one after another in it
        for other in ('full', 'previous', 'lag-3'):
            if other in runs:
                row[f'x_{other}'] = [a['steps_per_s'] / b['steps_per_s']
                                     for a, b in zip(runs[row['variant']], runs[other])]
    from softfd_sim.sim_bench import write_results
    out = Path(args.output)
    write_results(out / 'reduced_trunk.json', 'reduced_trunk', results, steps=args.steps, rounds=args.rounds,
                  held_out={k: {'seconds': s, 'program': p} for k, (p, s, _) in references.items()})
    print(f"\n{'variant':10s} {'steps/s':>9s} {'x real time':>11s} {'x full':>8s} {'Newton/step':>11s}  tip error vs "
          f"full FEM, max / rms mm")
    for row in results:
        errors = '  '.join(f"{label}: {row[f'{label} tip error max mm']:.2f} / {row[f'{label} tip error rms mm']:.2f}"
                           for label in references if f'{label} tip error max mm' in row)
        print(f"{row['variant']:10s} {row['median_steps_per_s']:9.1f} {row['real_time_factor']:11.1f} "
              f"{np.median(row['x_full']):8.0f} {row['newton_iterations_per_step']:11.2f}  {errors}")
    for row in results:
        if 'force_us' in row:
            print(f"{row['variant']:10s} a force {row['force_us']:.1f} us, a tangent {row['tangent_us']:.0f} us; per step "
                  f"{row['tangents_per_step']:.3f} tangents, {row['halvings_per_step']:.3f} halvings")
    plot(results, runs, references, out / 'reduced_trunk.png')
    return 0


def plot(results, runs, references, path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(references) + 1, 1, figsize=(9, 3 + 2.4 * len(references)))
    for ax, (label, (_, _, Y)) in zip(axes, references.items()):
        t = np.arange(1, len(Y) + 1) * 0.01
        ax.plot(t, np.linalg.norm(Y - Y[0], axis=1) * 1e3, 'k', lw=2, label='full FEM')
        for row in results:
            tip = np.array(runs[row['variant']][0]['tips'].get(label, []))
            if len(tip):
                ax.plot(t, np.linalg.norm(tip[:len(Y)] - Y[0], axis=1) * 1e3, lw=1, label=row['variant'])
        ax.set_ylabel('tip travel, mm')
        ax.set_title(f'held-out input: {label}', fontsize=9)
        ax.legend(fontsize=7, loc='upper right')
    ax = axes[-1]
    names = [row['variant'] for row in results]
    ax.bar(names, [row['real_time_factor'] for row in results], color='tab:blue')
    ax.set_yscale('log')
    ax.set_ylabel('x real time (median)')
    ax.axhline(100, color='r', lw=0.8, ls='--')
    ax.set_title('one core, dt = 10 ms; dashed: the 100x target', fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


if __name__ == '__main__':
    sys.exit(main())
