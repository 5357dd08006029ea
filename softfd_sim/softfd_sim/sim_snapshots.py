"""``sim_snapshots``: run an input program on the FEM trunk headless and write a snapshot file.

    sim_snapshots --program program.yaml --duration 120 --every 10 --output snapshots.npz
"""

from __future__ import annotations

import argparse
import sys
import time

from softfd_sim import snapshots
from softfd_sim.input_program import InputProgram
from softfd_sim.mesh import RESOLUTIONS
from softfd_sim.progress import sim_time_bar
from softfd_sim.trunk import PLANTS, TrunkSimulator, plant
from softfd_sim.threads import single_threaded_blas


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog='sim_snapshots', description=__doc__.splitlines()[0])
    p.add_argument('--program', required=True, help='YAML file with a top-level "input:" program')
    p.add_argument('--duration', type=float, required=True, help='simulated time, s')
    p.add_argument('--every', type=int, default=1, help='keep every N-th step (default 1)')
    p.add_argument('--mesh', default='default', choices=sorted(RESOLUTIONS), help='mesh resolution')
    p.add_argument('--plant', default='prototype', choices=sorted(PLANTS), help='the plant (softfd_sim.trunk.PLANTS)')
    p.add_argument('--dt', type=float, default=0.01, help='time step, s (default 0.01)')
    p.add_argument('--output', required=True, help='snapshot .npz to write')
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    single_threaded_blas()
    try:
        program = InputProgram.from_yaml(args.program)
        sim = TrunkSimulator(args.mesh, *plant(args.plant), dt=args.dt)
    except ValueError as exc:
        print(f'sim_snapshots: {exc}', file=sys.stderr)
        return 2
    n_steps = int(round(args.duration / args.dt))
    start = time.monotonic()
    try:
        with sim_time_bar(n_steps, 'sim_snapshots', args.dt) as progress:
            arrays = snapshots.record(sim, program, args.duration, args.every, progress)
    except ValueError as exc:
        print(f'sim_snapshots: {exc}', file=sys.stderr)
        return 2
    wall = time.monotonic() - start
    digest = snapshots.save(args.output, arrays, {
        'source': 'sim_snapshots', 'program': program.source, 'duration': args.duration,
        'every': args.every, 'plant': args.plant, 'wall_time': wall, **snapshots.sim_metadata(sim)})
    print(f'wrote {len(arrays["t"])} snapshots of n = {arrays["q"].shape[1]} to {args.output} '
          f'(content {digest[:12]}, {args.duration / wall:.1f}x real time)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
