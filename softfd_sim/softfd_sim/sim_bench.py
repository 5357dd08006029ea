"""``sim_bench``: speed, cost breakdown and mesh convergence of the FEM trunk, per mesh resolution.

    sim_bench --json bench/results/sim_bench.json --plot bench/results/sim_tip_response.png

For each resolution, in a fresh process (so peak memory is that case's):
- speed: steps/s and real-time factor at dt = 10 ms under the paper-like
  training input (three 8 s sines 120 deg apart, amplitude 0.6), after a
  warm-up, and CG iterations per step;
- profile: the share of step time in element forces, stiffness products,
  preconditioner solves, node rotations and the rest;
- step response: the tip displacement after 2 s of full inflation of chamber
  0 (lateral) and of all chambers (axial), against the 'paper' mesh;
- with ``--plant prototype`` (`prototype_plant`) also the static equilibria the
  pumps settle at (every chamber, and chamber 0 alone, at
  `full_inflation_pressure`): the mesh convergence at the prototype's strains;
- with ``--beside-busy-core`` the same stretch timed twice more from rest, idle
  and beside a spinning process: the fair share of a machine with one core taken;
- ``--element-order 2`` runs quadratic tetrahedra, ``--reduced-model FILE`` the
  hyper-reduced plant (`softfd_sim.reduced_model`; no cost breakdown: its parts
  are not the full FEM's, and no statics), ``--program JSON`` another input
  (an `InputProgram` mapping, e.g. the demo's: bench/plant_speed.py).
Writes the benchmark JSON of ../shared/ARCHITECTURE.md and a PNG of the tip
responses.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from datetime import datetime, timezone

import numpy as np

from softfd_sim.input_program import InputProgram
from softfd_sim.mesh import RESOLUTIONS
from softfd_sim.pneumatics import full_inflation_pressure
from softfd_sim.sim_driver import DriverConfig, simulator
from softfd_sim.trunk import PLANTS, TrunkSimulator
from softfd_sim.threads import single_threaded_blas

TRAINING = InputProgram.from_mapping({'type': 'sine', 'amplitude': 0.6, 'period': 8.0,
                                      'phase': [0.0, 2.0944, 4.1888]})
STEP_INPUTS = {'lateral': [1.0, 0.0, 0.0], 'axial': [1.0, 1.0, 1.0]}


def write_results(path, benchmark: str, results: list, **extra) -> None:
    """The benchmark JSON of ARCHITECTURE.md: benchmark, machine, timestamp, results (+ extra keys)."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w') as f:
        json.dump({'benchmark': benchmark, 'machine': machine(), **extra,
                   'timestamp': datetime.now(timezone.utc).isoformat(timespec='seconds'), 'results': results},
                  f, indent=1)


def machine() -> dict:
    cpu = 'unknown'
    try:
        with open('/proc/cpuinfo') as f:
            cpu = next(line.split(':', 1)[1].strip() for line in f if line.startswith('model name'))
    except (OSError, StopIteration):
        pass
    return {'cores': os.cpu_count(), 'cpu_model': cpu, 'python': platform.python_version(),
            'numba_threads': int(os.environ.get('NUMBA_NUM_THREADS', os.cpu_count()))}


class _Timed:
    """Wraps an instance's method and adds its wall time to a bucket."""

    def __init__(self, totals: dict, key: str, obj, name: str):
        self.totals, self.key, self.fn = totals, key, getattr(obj, name)
        setattr(obj, name, self)

    def __call__(self, *args, **kwargs):
        start = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.totals[self.key] += time.perf_counter() - start


def _timed_steps(sim: TrunkSimulator, steps: int, program=TRAINING) -> tuple[float, float, float]:
    """(steps/s, CG iterations per step, Newton iterations per step) over ``steps`` steps of ``program``."""
    stats = sim.solver.stats
    iterations0, newton0 = stats.total_iterations, stats.total_newton
    start = time.perf_counter()
    for _ in range(steps):
        sim.step(program(sim.time))
    wall = time.perf_counter() - start
    return steps / wall, (stats.total_iterations - iterations0) / steps, (stats.total_newton - newton0) / steps


def run_case(resolution: str, speed_steps: int, response_seconds: float, plant: str = 'legacy',
             statics: bool = False, busy: bool = False, element_order: int = 1, reduced_model: str = '',
             program: InputProgram = TRAINING) -> dict:
    config = DriverConfig(mesh=resolution, plant=plant, element_order=element_order, reduced_model=reduced_model)
    if statics and reduced_model:
        raise ValueError('statics are of the full FEM: not with a reduced model')

    def warmed():                                 # from rest, JIT warm-up and a moving start
        sim = simulator(config)
        for _ in range(20):
            sim.step(program(sim.time))
        return sim

    sim = warmed()
    steps_per_s, cg, newton = _timed_steps(sim, speed_steps, program)
    result = {
        'mesh': resolution, 'plant': plant, 'element_order': element_order, 'reduced_model': reduced_model,
        'input': program.source, 'n_nodes': sim.mesh.n_nodes, 'n_tets': sim.mesh.n_tets,
        'state_dimension': 6 * sim.mesh.n_nodes, 'dt': sim.dt, 'steps': speed_steps,
        'steps_per_s': steps_per_s, 'real_time_factor': steps_per_s * sim.dt,
        'cg_iterations_per_step': cg, 'newton_iterations_per_step': newton,
    }
    if busy:          # the same trajectory (the same work) timed twice more from rest: idle, and beside a core hog
        rates = []
        for hogging in (False, True):
            twin = warmed()
            hog = subprocess.Popen([sys.executable, '-c', 'while True: pass']) if hogging else None
            try:
                time.sleep(0.5)
                rates.append(_timed_steps(twin, speed_steps, program)[0])
            finally:
                if hog:
                    hog.kill()
                    hog.wait()
        result.update(idle_steps_per_s=rates[0], busy_steps_per_s=rates[1], busy_slowdown=rates[0] / rates[1])
    if not reduced_model:                         # cost breakdown on a second stretch, with the parts timed
        totals = dict.fromkeys(('element_forces', 'stiffness_products', 'preconditioner_solves',
                                'node_rotations'), 0.0)
        _Timed(totals, 'element_forces', sim.elasticity, 'forces')
        _Timed(totals, 'stiffness_products', sim.elasticity, 'stiffness_product')
        _Timed(totals, 'node_rotations', sim.elasticity, 'node_rotations')
        _Timed(totals, 'preconditioner_solves', sim.solver, '_precondition')
        profile_steps = max(20, speed_steps // 2)
        start = time.perf_counter()
        for _ in range(profile_steps):
            sim.step(program(sim.time))
        wall = time.perf_counter() - start
        result['profile_share'] = {k: v / wall for k, v in totals.items()}
        result['profile_share']['other'] = 1.0 - sum(totals.values()) / wall
    # step responses
    for name, u in STEP_INPUTS.items():
        sim = simulator(config)
        start_point = sim.end_effector()[:3]
        trace = []
        for _ in range(int(round(response_seconds / sim.dt))):
            sim.step(u)
            trace.append(sim.end_effector()[:3] - start_point)
        trace = np.array(trace)
        result[f'{name}_trace_mm'] = (1e3 * (trace[:, 0] if name == 'lateral' else trace[:, 2])).tolist()
        result[f'tip_{name}_mm'] = result[f'{name}_trace_mm'][-1]
    if statics:                                   # where the pumps settle: every chamber, and chamber 0 alone
        p_full = full_inflation_pressure(sim.pneumatics)
        sim.reset()                               # back to the rest shape under gravity
        rest = sim.x[sim.mesh.cap_top].mean(axis=0)
        for name, chambers in (('axial', [1.0, 1.0, 1.0]), ('lateral', [1.0, 0.0, 0.0])):
            x = sim.equilibrium(p_full * np.array(chambers))
            result[f'static_{name}_mm'] = (1e3 * (x[sim.mesh.cap_top].mean(axis=0) - rest)).tolist()
        result['static_pressure_pa'] = p_full
    result['peak_rss_mb'] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return result


def plot(results: list, path: str, dt: float) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for r in results:
        t = dt * np.arange(1, len(r['lateral_trace_mm']) + 1)
        label = f"{r['mesh']} ({r['n_nodes']} nodes)"
        axes[0].plot(t, r['lateral_trace_mm'], label=label)
        axes[1].plot(t, r['axial_trace_mm'], label=label)
    axes[0].set(title='chamber 0 inflated: tip x', xlabel='t [s]', ylabel='tip displacement [mm]')
    axes[1].set(title='all chambers inflated: tip z', xlabel='t [s]', ylabel='tip displacement [mm]')
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend()
    fig.savefig(path, dpi=120)


def _program(text: str) -> InputProgram:
    """--program: an `InputProgram` mapping as JSON; argparse reports the error."""
    try:
        return InputProgram.from_mapping(json.loads(text))
    except (json.JSONDecodeError, ValueError) as exc:
        raise argparse.ArgumentTypeError(f'not an input program: {exc}') from None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog='sim_bench', description=__doc__.splitlines()[0])
    p.add_argument('--json', help='results file to write (required)')
    p.add_argument('--plot', help='PNG of the tip step responses')
    p.add_argument('--meshes', nargs='+', default=['default', 'medium', 'fine', 'paper'],
                   choices=sorted(RESOLUTIONS))
    p.add_argument('--steps', type=int, default=300, help='timed steps per mesh (paper mesh: a third)')
    p.add_argument('--response-seconds', type=float, default=2.0)
    p.add_argument('--plant', choices=sorted(PLANTS), default='legacy',
                   help="'legacy' (corotational, the 7 mm plant) or 'prototype' (prototype_plant, the nodes' default)")
    p.add_argument('--statics', action=argparse.BooleanOptionalAction,
                   help='also the static equilibria at full inflation (the default with --plant prototype '
                        'and the full FEM)')
    p.add_argument('--element-order', type=int, choices=(1, 2), default=1,
                   help='1: linear tetrahedra, 2: quadratic (softfd_sim.elements)')
    p.add_argument('--reduced-model', default='', metavar='FILE',
                   help='step this hyper-reduced model (softfd_sim.reduced_model) instead of the full FEM')
    p.add_argument('--program', type=_program, default=TRAINING, metavar='JSON',
                   help="the input, an InputProgram mapping as JSON (default: the paper's three sines)")
    p.add_argument('--beside-busy-core', action='store_true',
                   help='time the speed stretch from rest idle and beside a spinning process (fair share of a busy machine)')
    p.add_argument('--case', help=argparse.SUPPRESS)     # internal: run one case, print its JSON
    args = p.parse_args(argv)
    single_threaded_blas()
    statics = args.statics if args.statics is not None else args.plant == 'prototype' and not args.reduced_model
    if statics and args.reduced_model:
        p.error('--statics: the statics are of the full FEM, not with --reduced-model')
    if args.case:
        print(json.dumps(run_case(args.case, args.steps, args.response_seconds, args.plant, statics,
                                  args.beside_busy_core, args.element_order, args.reduced_model, args.program)))
        return 0
    if not args.json:
        p.error('--json PATH is required')
    results = []
    for mesh in args.meshes:
        steps = args.steps if mesh != 'paper' else max(30, args.steps // 3)
        print(f'[sim_bench] {mesh}: {steps} timed steps and two {args.response_seconds} s step responses ...',
              file=sys.stderr, flush=True)
        out = subprocess.run([sys.executable, '-m', 'softfd_sim.sim_bench', '--case', mesh,
                              '--steps', str(steps), '--response-seconds', str(args.response_seconds),
                              '--plant', args.plant, '--element-order', str(args.element_order),
                              '--reduced-model', args.reduced_model, '--program', json.dumps(args.program.source),
                              '--statics' if statics else '--no-statics']
                             + ['--beside-busy-core'] * args.beside_busy_core,
                             capture_output=True, text=True, check=True)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        results.append(r)
        print(f"  {r['n_nodes']:6d} nodes  {r['steps_per_s']:7.1f} steps/s  RTF {r['real_time_factor']:5.2f}  "
              f"CG {r['cg_iterations_per_step']:.2f}/step  {r['peak_rss_mb']:.0f} MB  "
              f"tip lateral {r['tip_lateral_mm']:.3f} mm  axial {r['tip_axial_mm']:.3f} mm", file=sys.stderr)
    reference = next((r for r in results if r['mesh'] == 'paper'), None)
    if reference:
        for r in results:
            for name in STEP_INPUTS:
                r[f'tip_{name}_vs_paper'] = r[f'tip_{name}_mm'] / reference[f'tip_{name}_mm'] - 1.0
                if statics:
                    r[f'static_{name}_vs_paper'] = (np.linalg.norm(r[f'static_{name}_mm'])
                                                    / np.linalg.norm(reference[f'static_{name}_mm']) - 1.0)
    write_results(args.json, 'sim_bench', results, plant=args.plant)
    if args.plot:
        plot(results, args.plot, results[0]['dt'])
    for r in results:
        vs = (f"  vs paper: lateral {100 * r['tip_lateral_vs_paper']:+.1f} %, "
              f"axial {100 * r['tip_axial_vs_paper']:+.1f} %") if reference else ''
        shares = ', '.join(f'{k} {100 * v:.0f} %' for k, v in r.get('profile_share', {}).items()) or 'not broken down (reduced)'
        extra = ''.join(f"\n         static {name}: {np.linalg.norm(r[f'static_{name}_mm']):.1f} mm"
                        + (f" ({100 * r[f'static_{name}_vs_paper']:+.1f} % vs paper)" if reference else '')
                        for name in STEP_INPUTS if statics)
        if args.beside_busy_core:
            extra += (f"\n         beside a busy core {r['busy_steps_per_s']:.1f} steps/s: "
                      f"{r['busy_slowdown']:.2f}x slower")
        print(f"{r['mesh']:8s} {r['n_nodes']:6d} nodes {r['steps_per_s']:7.1f} steps/s "
              f"RTF {r['real_time_factor']:5.2f}{vs}\n         time: {shares}{extra}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
