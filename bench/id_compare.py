"""The identifier of this tree against the one of an earlier commit, side by side in one process.

    ./softfd exec python bench/id_compare.py --commit d41277e --json bench/results/id_compare.json

The earlier commit's `identifier.py` and `rbf_lattice.py` are taken out of git into a temporary
package and driven the way that code ran (one `step` call per sample, its own threading); this
tree's runs `RBFIdentifier.run` on one thread and on every core, and `step` per sample on one
thread. Same trajectory (id_bench's Lissajous curve), same N = 9^6, per cutoff; the final x_hat
of every variant must agree with the earlier code's to 1e-9 (the same equations), else the
script stops. Prints and writes steps/s and the ratios to the earlier code.
"""

import argparse
import importlib
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from softfd_identify.id_bench import trajectory
from softfd_identify.identifier import IdentifierParams, RBFIdentifier
from softfd_identify.rbf_lattice import LatticeSpec, RBFLattice
from softfd_sim.sim_bench import write_results

ROOT = Path(__file__).resolve().parents[1]
MODULES = ('identifier', 'rbf_lattice')


def earlier_package(commit: str, folder: Path):
    """Import the commit's identifier and lattice modules as package ``earlier``."""
    package = folder / 'earlier'
    package.mkdir()
    (package / '__init__.py').write_text('')
    for name in MODULES:
        source = subprocess.run(['git', 'show', f'{commit}:softfd_identify/softfd_identify/{name}.py'], cwd=ROOT,
                                check=True, capture_output=True, text=True).stdout
        (package / f'{name}.py').write_text(source.replace('softfd_identify.', 'earlier.'))
    sys.path.insert(0, str(folder))
    return [importlib.import_module(f'earlier.{name}') for name in MODULES]


def rate(advance, steps: int) -> float:
    start = time.perf_counter()
    advance()
    return steps / (time.perf_counter() - start)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog='id_compare', description=__doc__.splitlines()[0])
    p.add_argument('--commit', required=True)
    p.add_argument('--json', required=True)
    p.add_argument('--steps', type=int, default=2500)
    p.add_argument('--cutoffs', type=float, nargs='+', default=[1e-5, 1e-4, 1e-3])
    args = p.parse_args(argv)
    x, u = trajectory(args.steps + 20)
    with tempfile.TemporaryDirectory() as tmp:
        old_identifier, old_lattice = earlier_package(args.commit, Path(tmp))
        results = []
        for cutoff in args.cutoffs:
            old = old_identifier.RBFIdentifier(old_lattice.RBFLattice(old_lattice.LatticeSpec(cutoff=cutoff)), 3,
                                               old_identifier.IdentifierParams())
            old.reset(x[0])
            for k in range(20):                       # JIT warm-up
                old.step(x[k], u[k])
            row = {'cutoff': cutoff, 'earlier': rate(lambda: [old.step(x[k], u[k]) for k in range(20, len(x))],
                                                     args.steps)}
            lattice = RBFLattice(LatticeSpec(cutoff=cutoff))
            for name, threads, per_sample in (('run_1_thread', 1, False), ('run_every_core', numba.get_num_threads(), False),
                                              ('step_1_thread', 1, True)):
                new = RBFIdentifier(lattice, 3, IdentifierParams.paper(), threads=threads)   # the earlier law
                new.reset(x[0])
                new.run(x[:20], u[:20])
                if per_sample:
                    row[name] = rate(lambda: [new.step(x[k], u[k]) for k in range(20, len(x))], args.steps)
                else:
                    row[name] = rate(lambda: new.run(x[20:], u[20:]), args.steps)
                np.testing.assert_allclose(new.x_hat, old.x_hat, rtol=1e-9, err_msg=f'{name} differs from {args.commit}')
            row['ratios'] = {name: row[name] / row['earlier'] for name in ('run_1_thread', 'run_every_core',
                                                                            'step_1_thread')}
            results.append(row)
            print(f"cutoff {cutoff:g}: {args.commit} {row['earlier']:.0f} steps/s; now "
                  + ', '.join(f'{name} {row[name]:.0f} ({ratio:.2f}x)' for name, ratio in row['ratios'].items()))
    write_results(args.json, 'id_compare', results, commit=args.commit, threads=numba.get_num_threads())
    return 0


if __name__ == '__main__':
    sys.exit(main())
