"""``id_bench``: identifier steps/s at the paper's scale (N = 9^6, r = 6, m = 3), fast path against dense.

    id_bench --json bench/results/id_bench.json [--steps 4000] [--cutoffs 1e-5 1e-4 1e-3]

Fast: `RBFIdentifier.run` over three passes of the trajectory (active nodes
only, lazy sigma-modification), on one thread and on every core: eq. (15)
with fresh weights (first touch of their memory), eq. (15) again (the figure
that counts: training's later passes), then with the eq. (16) averaging
integrals running; and `step`, a sample per call on one thread (as the
``identifier`` node runs it). Dense: eq. (15) on
every node with numpy, in the same run and on the same trajectory (a
recurrent six-dimensional Lissajous curve with three inputs), over fewer
steps. Also: active nodes per step, peak memory, and the size of the model
file of the reached nodes.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from types import SimpleNamespace

import numba
import numpy as np

from softfd_identify.identifier import IdentifierParams, RBFIdentifier
from softfd_identify.model import ConstantModel
from softfd_identify.rbf_lattice import LatticeSpec, RBFLattice
from softfd_sim.sim_bench import write_results


def trajectory(steps: int, dt: float = 0.01):
    t = dt * np.arange(steps)
    x = 0.6 * np.sin(np.outer(t, [1.0, 1.1, 1.2, 1.3, 1.4, 1.5]) + np.arange(6))
    u = 0.5 * np.sin(np.outer(t, [0.7, 0.9, 1.1]))
    return x, u


def dense_steps_per_s(lattice: RBFLattice, params: IdentifierParams, x, u) -> float:
    N, r, m = lattice.spec.n_nodes, 6, 3
    W1, W2, x_hat = np.zeros((N, r)), np.zeros((N, r, m)), x[0].copy()
    centers = lattice.spec.centers()
    decay = np.exp(-params.gamma * params.sigma * params.dt)
    start = time.perf_counter()
    for xk, uk in zip(x, u):
        d = centers - xk
        S = np.exp(-np.einsum('nd,nd->n', d, d) / lattice.spec.eta ** 2)
        e = x_hat - xk
        x_hat = x_hat + params.dt * (params.K * e + W1.T @ S + np.einsum('nrm,n,m->r', W2, S, uk))
        W1 -= params.gamma * params.dt * params.P * np.outer(S, e)
        W2 -= params.gamma * params.dt * params.P * np.einsum('n,r,m->nrm', S, e, uk)
        W1 *= decay
        W2 *= decay
    return len(x) / (time.perf_counter() - start)


def rates(lattice: RBFLattice, params: IdentifierParams, threads: int, x, u) -> tuple[dict, RBFIdentifier]:
    """Steps/s over three passes of the recurrent trajectory (x, u): the first (eq. 15, the weights'
    memory touched for the first time), the second (eq. 15 again: the training's later passes), the
    third with the eq. (16) averaging (its integrals touched for the first time)."""
    ident = RBFIdentifier(lattice, u.shape[1], params, threads=threads)
    ident.reset(x[0])
    ident.run(x[:20], u[:20])                     # JIT warm-up
    found = {}
    for name in ('first_pass', 'eq15', 'averaging'):
        if name == 'averaging':
            ident.start_averaging()
        ident.reset(x[0])
        start = time.perf_counter()
        ident.run(x, u)
        found[name] = len(x) / (time.perf_counter() - start)
    return found, ident


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog='id_bench', description=__doc__.splitlines()[0])
    p.add_argument('--json', required=True)
    p.add_argument('--steps', type=int, default=4000, help='steps per pass')
    p.add_argument('--online-steps', type=int, default=500)
    p.add_argument('--dense-steps', type=int, default=20)
    p.add_argument('--cutoffs', type=float, nargs='+', default=[1e-5, 1e-4, 1e-3])
    args = p.parse_args(argv)
    params = IdentifierParams()
    x, u = trajectory(args.steps)
    cores = numba.get_num_threads()
    results = []
    for cutoff in args.cutoffs:
        lattice = RBFLattice(LatticeSpec(cutoff=cutoff))
        one, _ = rates(lattice, params, 1, x, u)
        every, ident = rates(lattice, params, cores, x, u)
        online = RBFIdentifier(lattice, 3, params, threads=1)
        online.reset(x[0])
        online.step(x[0], u[0])
        start = time.perf_counter()
        for k in range(1, args.online_steps + 1):
            online.step(x[k], u[k])
        online_rate = args.online_steps / (time.perf_counter() - start)
        active = [len(lattice.active(xk)[0]) for xk in x[::50]]
        dense = dense_steps_per_s(lattice, params, x[:args.dense_steps], u[:args.dense_steps])
        basis = SimpleNamespace(C_r=np.eye(6), y_ref=np.zeros(6), x_center=np.zeros(6), x_scale=np.ones(6),
                                basis_id='')
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, 'model.npz')
            ConstantModel.from_identifier(ident, basis).save(path)
            size_mb = os.path.getsize(path) / 1e6
        r = {'cutoff': cutoff, 'n_nodes': lattice.spec.n_nodes, 'r': 6, 'm': 3, 'threads': cores,
             'threading_layer': numba.threading_layer(),
             'active_nodes_mean': float(np.mean(active)), 'dropped_mass_share_max': max(
                 lattice.dropped_mass(xk) / (lattice.active(xk)[1].sum() + lattice.dropped_mass(xk))
                 for xk in x[::50]),
             'steps_per_s': every['eq15'], 'steps_per_s_averaging': every['averaging'],
             'steps_per_s_first_pass': every['first_pass'], 'steps_per_s_1_thread': one['eq15'],
             'steps_per_s_averaging_1_thread': one['averaging'],
             'online_steps_per_s_1_thread': online_rate, 'dense_steps_per_s': dense,
             'speedup_vs_dense': every['eq15'] / dense, 'reached_nodes': int(ident.reached.sum()),
             'model_file_mb': size_mb, 'real_time_factor_at_100_hz': every['eq15'] / 100.0,
             'peak_rss_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
        results.append(r)
        print(f"cutoff {cutoff:g}: {r['active_nodes_mean']:.0f} active nodes; eq. 15 {every['eq15']:.0f} steps/s on "
              f"{cores} threads ({one['eq15']:.0f} on 1; first pass {every['first_pass']:.0f}), with averaging "
              f"{every['averaging']:.0f} ({one['averaging']:.0f}); a sample per call {online_rate:.0f}/s; dense "
              f"{dense:.1f} (x{r['speedup_vs_dense']:.0f}); model {size_mb:.1f} MB of {r['reached_nodes']} nodes")
    write_results(args.json, 'id_bench', results)
    return 0


if __name__ == '__main__':
    sys.exit(main())
