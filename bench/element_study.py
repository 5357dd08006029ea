"""Issue #14 item 5, a study: which element makes the default trunk mesh converge at the prototype's strains.

    ./softfd exec python bench/element_study.py --mesh default --element t10 --pressure 0.5 1.0 \
        --json bench/results/element_study_default_t10.json
    ./softfd exec python bench/element_study.py --plot bench/results/element_study.png \
        bench/results/element_study_*.json

Static equilibria of the prototype plant (`prototype_plant`: Yeoh Ecoflex 00-30, hoop rings, under gravity)
with every chamber (``axial``) or chamber 0 alone (``lateral``) held at fractions of
`full_inflation_pressure` (51.3 kPa), the procedure of `TrunkSimulator.equilibrium`, for three elements on
the same `build_trunk_mesh` mesh:

- ``t4``: the package's linear tetrahedron (one integration point; the rings on `hoop_edges`, one ring per
  mesh level): reproduces `TrunkSimulator.equilibrium` (52.5 / 60.6 mm on the default mesh);
- ``fs``: the face-based smoothed linear tetrahedron (FS-FEM-T4; Nguyen-Thoi, Liu, Lam, Zhang, IJNME 78,
  2009): one deformation gradient per face, the volume-weighted mean of the two tetrahedra sharing it
  (a quarter of each one's volume), no new nodes;
- ``t10``: the quadratic tetrahedron (`build_trunk_mesh(order=2)`, `softfd_sim.elements`: 10 nodes,
  isoparametric, the middle nodes of the chamber and outer walls on their circles, 4-point Gauss rule,
  HRZ-lumped masses; each chamber face split in four through its middle nodes; a ring at every level of
  chamber-wall nodes, the middle levels included: with rings at the corner levels only, the wall between
  them balloons, 151 mm of rise on the default mesh in a first try).

And the cost of one force evaluation and one stiffness product for each (one thread, the compiled loops),
the per-step cost the element would bring to `sim_bench`.

t4 and t10 are the package's (`TrunkSimulator` on `build_trunk_mesh(resolution, order)`); fs gives its
face cells to the package's `Elasticity.use_cells` (its loops take any integration cells). Results:
softfd_sim/README.md ("Mesh convergence") and BENCHMARKS.md (session 18).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from softfd_sim.implicit_euler import ImplicitEuler
from softfd_sim.mesh import RESOLUTIONS, MeshResolution, build_trunk_mesh
from softfd_sim.pneumatics import full_inflation_pressure
from softfd_sim.sim_bench import write_results
from softfd_sim.threads import single_threaded_blas
from softfd_sim.trunk import TrunkSimulator, plant

CASES = {'axial': [1.0, 1.0, 1.0], 'lateral': [1.0, 0.0, 0.0]}


# --- the three elements' cells ---------------------------------------------------------------------------
def face_cells(tets, grad_N, volume, region):
    """FS-FEM-T4: one cell per (face, region), padded to 5 nodes (a padded slot repeats node 0, gradient 0)."""
    local = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
    owner = np.repeat(np.arange(len(tets)), 4)
    key = np.concatenate([np.sort(tets[:, local], axis=2).reshape(-1, 3), region[owner][:, None]], axis=1)
    _, face = np.unique(key, axis=0, return_inverse=True)
    face = face.ravel()
    n = face.max() + 1
    weights = np.bincount(face, volume[owner] / 4, minlength=n)
    cells, grads = np.zeros((n, 5), np.int64), np.zeros((n, 5, 3))
    members = [[] for _ in range(n)]
    for slot, d in enumerate(face):
        members[d].append(owner[slot])
    for d, tets_of in enumerate(members):
        gradient = {}
        for e in tets_of:
            for a, node in enumerate(tets[e]):
                gradient[node] = gradient.get(node, 0.0) + volume[e] / 4 / weights[d] * grad_N[e, a]
        nodes = list(gradient)
        cells[d, :len(nodes)], cells[d, len(nodes):] = nodes, nodes[0]
        grads[d, :len(nodes)] = [gradient[node] for node in nodes]
    cell_region = np.empty(n, np.int64)
    cell_region[face] = region[owner]
    return cells, grads, weights, cell_region


def smooth_faces(sim: TrunkSimulator) -> None:
    """Turn the simulator's linear tetrahedra into FS-FEM-T4 cells (its elasticity and solver rebuilt), and
    settle it again under gravity."""
    el = sim.elasticity
    el.use_cells(*face_cells(el.tets, el.grads[:len(el.tets)], el.volume, el.region))
    el.forces(el.rest)
    m = sim.material
    sim.solver = ImplicitEuler(sim.node_mass, el, sim.mesh.fixed, sim.dt, m.rayleigh_mass, m.rayleigh_stiffness,
                               tol=1e-4)
    sim._settled = None
    sim.reset()


def build(mesh_name: str, element: str) -> TrunkSimulator:
    """The prototype plant on the named mesh ('h,h_z' in mm: explicit sizes) with the element."""
    resolution = (RESOLUTIONS[mesh_name] if mesh_name in RESOLUTIONS
                  else MeshResolution(*(1e-3 * float(v) for v in mesh_name.split(','))))
    sim = TrunkSimulator(build_trunk_mesh(resolution=resolution, order=2 if element == 't10' else 1), *plant('prototype'))
    if element == 'fs':
        smooth_faces(sim)
    return sim


def cost(elasticity, repeats: int = 20) -> dict:
    """Seconds per force evaluation and per stiffness product at a bent shape (after a warm-up)."""
    x = elasticity.rest.copy()
    x[:, 0] += 0.2 * x[:, 2] ** 2                  # a bend
    rng = np.random.default_rng(0)
    dx = rng.normal(size=x.shape) * 1e-4
    elasticity.forces(x)
    elasticity.stiffness_product(dx)
    start = time.perf_counter()
    for _ in range(repeats):
        elasticity.forces(x)
    forces = (time.perf_counter() - start) / repeats
    start = time.perf_counter()
    for _ in range(repeats):
        elasticity.stiffness_product(dx)
    return {'force_s': forces, 'product_s': (time.perf_counter() - start) / repeats}


def run(mesh_name: str, element: str, fractions, cases, continuation: bool = False) -> dict:
    sim = build(mesh_name, element)
    p_full = full_inflation_pressure(sim.pneumatics)
    result = {'mesh': mesh_name, 'element': element, 'n_nodes': sim.mesh.n_nodes,
              'n_cells': len(sim.elasticity.cells), 'full_inflation_pa': p_full, 'cost': cost(sim.elasticity),
              'static': []}
    rest = sim.x[sim.mesh.cap_top].mean(axis=0)
    for case in cases:
        x = None
        for fraction in sorted(fractions):
            start = time.perf_counter()
            x = sim.equilibrium(fraction * p_full * np.array(CASES[case]), start=x if continuation else None)
            tip = 1e3 * (x[sim.mesh.cap_top].mean(axis=0) - rest)
            result['static'].append({'case': case, 'fraction': fraction, 'tip_mm': tip.tolist(),
                                     'tip_norm_mm': float(np.linalg.norm(tip)), 'inverted': sim.elasticity.inverted,
                                     'wall_s': time.perf_counter() - start})
            print(f'[element_study] {mesh_name} {element} {case} {fraction:.2f} x 51.3 kPa: tip '
                  f'{np.linalg.norm(tip):.2f} mm', file=sys.stderr, flush=True)
    return result


def plot(paths, out):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    results = []
    for path in paths:
        with open(path) as f:
            results.append(json.load(f)['results'][0])
    cases = [c for c in CASES if any(s['case'] == c for r in results for s in r['static'])]
    fig, axes = plt.subplots(1, len(cases), figsize=(5.5 * len(cases), 4.5), constrained_layout=True, squeeze=False)
    colours = {}
    for r in results:
        series = f"{r['element']}, {r['mesh']} ({r['n_nodes']} nodes)"
        colour = colours.setdefault(series, f'C{len(colours)}')        # one colour per element and mesh
        for ax, case in zip(axes[0], cases):
            rows = sorted((s for s in r['static'] if s['case'] == case), key=lambda s: s['fraction'])
            if rows:         # a sweep as a line from rest, a single pressure as a point
                style = {'t4': 'o', 'fs': 's', 't10': '^'}[r['element']] + ('-' if len(rows) > 1 else '')
                ax.plot(([0] if len(rows) > 1 else []) + [1e-3 * s['fraction'] * r['full_inflation_pa'] for s in rows],
                        ([0] if len(rows) > 1 else []) + [s['tip_norm_mm'] for s in rows], style, color=colour,
                        label=series)
    for ax, case in zip(axes[0], cases):
        ax.set(title=f'{case}: {"every chamber" if case == "axial" else "chamber 0"}', xlabel='gauge pressure [kPa]',
               ylabel='tip displacement [mm]')
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=8)
    fig.savefig(out, dpi=120)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--mesh', default='default', help="a RESOLUTIONS name or 'h,h_z' in mm")
    p.add_argument('--element', choices=('t4', 'fs', 't10'), default='t4')
    p.add_argument('--pressure', type=float, nargs='+', default=[1.0], help='fractions of full_inflation_pressure')
    p.add_argument('--cases', nargs='+', choices=sorted(CASES), default=sorted(CASES))
    p.add_argument('--continuation', action='store_true',
                   help='start each pressure from the equilibrium at the one below (default: from rest)')
    p.add_argument('--json', help='results file to write')
    p.add_argument('--plot', help='PNG of the tip against pressure from the JSON files given')
    p.add_argument('results', nargs='*', help='with --plot: JSON files of earlier runs')
    args = p.parse_args(argv)
    single_threaded_blas()
    if args.plot:
        plot(args.results, args.plot)
        return 0
    result = run(args.mesh, args.element, args.pressure, args.cases, args.continuation)
    if args.json:
        write_results(args.json, 'element_study', [result])
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
