"""The plants' speed under the demo's training input, idle and beside a busy core (issue #14 item 6).

    ./softfd exec python bench/plant_speed.py --output bench/results

Runs `softfd_sim.sim_bench` (one fresh process per plant, ``--beside-busy-core``) on the demo's training
input (`softfd_monitor.demo.Plan.program`) for: the demo's plant (the converged trunk, quadratic tetrahedra,
stepped by the shipped hyper-reduced model `softfd_sim.PROTOTYPE_REDUCED_MODEL`), the full linear FEM on the
default mesh (fem_sim's default) and on the paper-size mesh, and with ``--paper-reduced-model FILE`` the
paper-size mesh stepped by a hyper-reduced model of it (`bench/reduced_plant.py --mesh paper`). Each plant's
stretch is timed three times from rest in one process: the main figure, then idle and beside a spinning
process back to back, so the busy slowdown is a ratio measured side by side. Writes ``plant_speed.json`` and
prints a table.
"""

import argparse
import json
import os
import tempfile
from pathlib import Path

from softfd_monitor.demo import Plan
from softfd_sim import PROTOTYPE_REDUCED_MODEL
from softfd_sim.sim_bench import main as sim_bench, write_results

PLANTS = {   # label: sim_bench arguments
    'converged, reduced (the demo)': ['--meshes', 'default', '--element-order', '2',
                                      '--reduced-model', str(PROTOTYPE_REDUCED_MODEL)],
    'linear, full FEM, default mesh': ['--meshes', 'default'],
    'linear, full FEM, paper mesh': ['--meshes', 'paper'],
}
PAPER_REDUCED = 'linear, reduced, paper mesh'     # with --paper-reduced-model


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--output', default='bench/results', help='folder for plant_speed.json')
    parser.add_argument('--steps', type=int, default=600, help='timed steps per stretch (paper mesh: a third)')
    parser.add_argument('--plants', nargs='+', choices=sorted(PLANTS), default=list(PLANTS))
    parser.add_argument('--paper-reduced-model', metavar='FILE',
                        help='also the paper-size mesh stepped by this hyper-reduced model of it '
                             '(bench/reduced_plant.py --mesh paper --save-model FILE)')
    args = parser.parse_args(argv)
    plants = {label: PLANTS[label] for label in args.plants}
    if args.paper_reduced_model:
        plants[PAPER_REDUCED] = ['--meshes', 'paper', '--reduced-model', args.paper_reduced_model]
    program = json.dumps(Plan().program())
    os.environ['NUMBA_NUM_THREADS'] = '1'     # the cases' processes run one element thread, as fem_sim does
    results = []
    with tempfile.TemporaryDirectory() as scratch:
        for label, plant_args in plants.items():
            path = Path(scratch) / 'case.json'
            sim_bench(['--json', str(path), '--plant', 'prototype', '--program', program, '--no-statics',
                       '--steps', str(args.steps), '--response-seconds', '3', '--beside-busy-core'] + plant_args)
            case = json.loads(path.read_text())['results'][0]
            results.append({'plant_label': label, **{k: v for k, v in case.items() if not k.endswith('_trace_mm')}})
    out = Path(args.output)
    write_results(out / 'plant_speed.json', 'plant_speed', results)
    print(f"\n{'plant':34s} {'nodes':>6s} {'steps/s':>8s} {'RTF':>5s} {'idle':>7s} {'busy':>7s} {'slowdown':>8s}")
    for r in results:
        print(f"{r['plant_label']:34s} {r['n_nodes']:6d} {r['steps_per_s']:8.1f} {r['real_time_factor']:5.2f} "
              f"{r['idle_steps_per_s']:7.1f} {r['busy_steps_per_s']:7.1f} {r['busy_slowdown']:7.2f}x")
    print(f'wrote {out / "plant_speed.json"}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
