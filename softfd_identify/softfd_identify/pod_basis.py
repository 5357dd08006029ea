"""``pod_basis``: snapshot files -> POD basis file and its singular-value plot (paper Section IV-A, Fig. 4).

    pod_basis snapshots.npz [more.npz] --output basis.npz [--r-q 3 --r-v 3 | --energy 0.999] [--plot fig4.png]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from softfd_identify.pod import PODBasis
from softfd_sim import snapshots
from softfd_sim.npz_io import FileFormatError


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog='pod_basis', description=__doc__.splitlines()[0])
    p.add_argument('snapshots', nargs='+', help='snapshot .npz files (sim_snapshots), same mesh')
    p.add_argument('--output', required=True, help='basis .npz to write')
    p.add_argument('--r-q', type=int, default=3, help='position modes (paper: 3)')
    p.add_argument('--r-v', type=int, default=3, help='velocity modes (paper: 3)')
    p.add_argument('--energy', type=float, help='instead of counts: captured energy fraction, e.g. 0.999')
    p.add_argument('--margin', type=float, default=0.1, help='of the training range, for the lattice scaling')
    p.add_argument('--plot', help='PNG of the singular values (Fig. 4)')
    args = p.parse_args(argv)
    try:
        loaded = [snapshots.load(path)[0] for path in args.snapshots]
        for a in loaded[1:]:
            if a['q_rest'].shape != loaded[0]['q_rest'].shape or not np.array_equal(a['ee_nodes'], loaded[0]['ee_nodes']):
                raise ValueError('snapshot files come from different meshes')
        q = np.vstack([a['q'] for a in loaded])
        v = np.vstack([a['v'] for a in loaded])
        start = time.monotonic()
        basis = PODBasis.fit(q, v, loaded[0]['q_rest'], loaded[0]['ee_nodes'], args.r_q, args.r_v,
                             args.energy, args.margin)
        seconds = time.monotonic() - start
    except (ValueError, FileNotFoundError, FileFormatError) as exc:
        print(f'pod_basis: {exc}', file=sys.stderr)
        return 2
    basis_id = basis.save(args.output, {'sources': args.snapshots, 'snapshots': int(q.shape[0]),
                                        'n': int(q.shape[1]), 'svd_seconds': seconds})
    print(f'pod_basis: {q.shape[1]} x {q.shape[0]} snapshots in {seconds:.1f} s; r = {basis.r_q} + '
          f'{basis.r - basis.r_q}, energy {basis.energy_q:.5f} (q) {basis.energy_v:.5f} (v); '
          f'cond C_r {np.linalg.cond(basis.C_r):.1f}')
    print(f'wrote {args.output} (basis {basis_id[:12]})')
    if args.plot:
        from softfd_identify import figures
        figures.singular_values(basis, args.plot)
        print(f'wrote {args.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
