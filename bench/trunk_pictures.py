"""Pictures of the simulated trunk (issue #14 item 8), the old plants beside the demo's.

    ./softfd exec python bench/trunk_pictures.py --output bench/results

The plants (`PLANTS`): ``legacy`` (the paper-scale pneumatics of sessions 1-7, linear tetrahedra), ``linear``
(the prototype's pneumatics on linear tetrahedra, the full FEM of sessions 8-19: 19-33 % too stiff on the
default mesh, softfd_sim/README "Which element converges") and ``converged`` (the demo's plant since session
20: quadratic tetrahedra stepped by the shipped hyper-reduced model, `softfd_sim.PROTOTYPE_REDUCED_MODEL`).

- ``trunk_shapes.png``: the converged trunk's surface mesh (quadratic tetrahedra, the full FEM) at rest under
  gravity, with all three chambers at the full-inflation pressure, and bent by each chamber alone (static
  equilibria, `TrunkSimulator.equilibrium` at `full_inflation_pressure`; a chamber alone by continuation
  through ``--fractions`` of it: from rest the bend does not converge);
- ``trunk_workspace.png``: the tip's path over two periods of the training input: the legacy plant under the
  paper's three sines, the linear and converged plants under the demo's training input (the sines and a
  term common to the chambers: the trunk also extends);
- ``trunk_step_responses.png``: the tip's response to full duty on every chamber and on chamber 0 alone,
  from rest, the three plants side by side, with the converged trunk's static equilibrium (dashed);
- ``trunk_pictures.json``: the numbers behind them (tip displacements, workspace extents, wall time).
"""

import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from softfd_monitor.demo import Plan  # noqa: E402
from softfd_sim import PROTOTYPE_REDUCED_MODEL  # noqa: E402
from softfd_sim.input_program import InputProgram  # noqa: E402
from softfd_sim.mesh import surface_faces  # noqa: E402
from softfd_sim.pneumatics import full_inflation_pressure  # noqa: E402
from softfd_sim.progress import sim_time_bar  # noqa: E402
from softfd_sim.sim_bench import TRAINING, write_results  # noqa: E402
from softfd_sim.sim_driver import DriverConfig, simulator  # noqa: E402
from softfd_sim.threads import single_threaded_blas  # noqa: E402
from softfd_sim.trunk import TrunkSimulator  # noqa: E402

# the demo's prototype-scale training input (softfd_monitor.demo.Plan.on_prototype)
PROTOTYPE_TRAINING = InputProgram.from_mapping(Plan().program())
PLANTS = {'legacy': dict(plant='legacy'),
          'linear': dict(plant='prototype'),
          'converged': dict(plant='prototype', element_order=2, reduced_model=str(PROTOTYPE_REDUCED_MODEL))}
COLOURS = {'legacy': 'tab:grey', 'linear': 'tab:blue', 'converged': 'tab:red'}
LIGHT = np.array([0.4, -0.6, 0.7]) / np.linalg.norm([0.4, -0.6, 0.7])


def shapes(mesh_name: str, fractions) -> tuple[TrunkSimulator, dict]:
    """The converged trunk's static shapes (the full FEM on quadratic tetrahedra): {label: node positions
    (N, 3)}; a chamber alone reached through ``fractions`` of the full-inflation pressure."""
    sim = simulator(DriverConfig(mesh=mesh_name, plant='prototype', element_order=2))
    p_full = full_inflation_pressure(sim.pneumatics)
    out = {'at rest': sim.x.copy()}
    for label, gauge in (('all chambers', [1, 1, 1]), ('chamber 0', [1, 0, 0]), ('chamber 1', [0, 1, 0]),
                         ('chamber 2', [0, 0, 1])):
        start, x = time.perf_counter(), None
        for fraction in [1.0] if label == 'all chambers' else fractions:
            x = sim.equilibrium(fraction * p_full * np.asarray(gauge, float), start=x)
        out[f'{label}, {p_full / 1e3:.1f} kPa' if label == 'all chambers' else label] = x
        print(f'equilibrium {label}: {time.perf_counter() - start:.0f} s', flush=True)
    return sim, out


def draw_shapes(sim: TrunkSimulator, shapes: dict, path: Path) -> dict:
    faces = surface_faces(sim.mesh)
    cap = np.all(sim.mesh.nodes[faces][:, :, 2] > sim.mesh.geometry.segment_length + 1e-9, axis=1)
    tip0 = shapes['at rest'][sim.mesh.cap_top].mean(axis=0)
    everything = np.concatenate(list(shapes.values()))
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    fig = plt.figure(figsize=(4 * len(shapes), 5.2))
    tips = {}
    for k, (label, x) in enumerate(shapes.items()):
        ax = fig.add_subplot(1, len(shapes), k + 1, projection='3d')
        tri = x[faces]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        shade = 0.35 + 0.65 * np.clip(normal @ LIGHT, 0.0, 1.0)
        base = np.where(cap[:, None], [0.45, 0.45, 0.5], [0.93, 0.55, 0.25])
        ax.add_collection3d(Poly3DCollection(1e3 * tri, facecolors=base * shade[:, None], edgecolors='none'))
        ax.set_xlim(1e3 * lo[0], 1e3 * hi[0])
        ax.set_ylim(1e3 * lo[1], 1e3 * hi[1])
        ax.set_zlim(0.0, 1e3 * hi[2])
        ax.set_box_aspect(hi - np.array([lo[0], lo[1], 0.0]))
        tip = x[sim.mesh.cap_top].mean(axis=0) - tip0
        bent = np.hypot(tip[0], tip[1]) > 5e-3             # seen from the side of its bend
        ax.view_init(elev=12, azim=np.degrees(np.arctan2(tip[1], tip[0])) - 90 if bent else -60)
        tips[label] = (1e3 * tip).tolist()
        ax.set_title(f'{label}\ntip {1e3 * tip[0]:+.1f}, {1e3 * tip[1]:+.1f}, {1e3 * tip[2]:+.1f} mm', fontsize=9)
        ax.set_xlabel('x (mm)', fontsize=8)
        ax.set_ylabel('y (mm)', fontsize=8)
        ax.set_zlabel('z (mm)', fontsize=8)
        ax.tick_params(labelsize=7)
    fig.suptitle(f'the converged trunk, {sim.mesh.info.get("resolution", "")} mesh, quadratic tetrahedra: static '
                 'shapes under gravity (base fixed at z = 0; cap grey)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return tips


def simulate(plant_name: str, mesh_name: str, command, seconds: float, label: str) -> np.ndarray:
    """Tip displacement from rest (K, 3), m, every step, under command(t) (3,), on `PLANTS` [plant_name]."""
    sim = simulator(DriverConfig(mesh=mesh_name, **PLANTS[plant_name]))
    tip0 = sim.end_effector()[:3]
    steps = int(round(seconds / sim.dt))
    trace = np.empty((steps, 3))
    for k in sim_time_bar(steps, label, sim.dt, iterable=range(steps)):
        sim.step(command(sim.time))
        trace[k] = sim.end_effector()[:3] - tip0
    return trace


def draw_workspace(paths: dict, dt: float, period: float, path: Path) -> dict:
    fig, axes = plt.subplots(1, 3, figsize=(15, 5))
    extents = {}
    last = int(round(period / dt))
    for (plant_name, label), trace in paths.items():
        colour = COLOURS[plant_name]
        mm = 1e3 * trace
        extents[label] = {axis: float(np.ptp(mm[-last:, i])) for i, axis in enumerate('xyz')}
        for ax, (i, j) in zip(axes, ((0, 1), (0, 2), (1, 2))):
            ax.plot(mm[:, i], mm[:, j], color=colour, lw=0.6, alpha=0.35)
            ax.plot(mm[-last:, i], mm[-last:, j], color=colour, lw=1.4,
                    label=f'{label}: {extents[label]["x"]:.0f} x {extents[label]["y"]:.0f} x '
                          f'{extents[label]["z"]:.0f} mm' if i == 0 and j == 1 else None)
    for ax, (a, b) in zip(axes, ('xy', 'xz', 'yz')):
        ax.set_xlabel(f'{a} (mm)')
        ax.set_ylabel(f'{b} (mm)')
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc='lower left')
    fig.suptitle('the tip over the training input, from rest (bold: the last period; extents of the last period)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return extents


def draw_steps(responses: dict, static: dict, dt: float, path: Path) -> dict:
    """``responses``: {(plant, input): tip trace (K, 3), m}; ``static``: {input: the converged trunk's
    equilibrium tip displacement (3,), m}, drawn dashed."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharex=True)
    finals = {}
    for (plant_name, input_name), trace in responses.items():
        t = dt * np.arange(1, len(trace) + 1)
        k = 0 if input_name == 'all chambers' else 1
        mm = 1e3 * (trace[:, 2] if k == 0 else np.hypot(trace[:, 0], trace[:, 1]))
        finals[f'{plant_name}, {input_name}'] = float(mm[-1])
        axes[k].plot(t, mm, color=COLOURS[plant_name], label=f'{plant_name} plant: {mm[-1]:.1f} mm at {t[-1]:g} s')
    for k, tip in enumerate(static.values()):
        mm = 1e3 * (tip[2] if k == 0 else np.hypot(tip[0], tip[1]))
        axes[k].axhline(mm, color=COLOURS['converged'], ls='--', lw=1,
                        label=f'converged trunk, static (full FEM): {mm:.1f} mm')
    for ax, title, ylabel in zip(axes, ('all chambers at full duty', 'chamber 0 at full duty'),
                                 ('tip rise z (mm)', 'tip lateral distance (mm)')):
        ax.set_title(title)
        ax.set_xlabel('t (s)')
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle('step responses from rest: the legacy and linear plants (full FEM) and the demo\'s converged '
                 'trunk (reduced)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return finals


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--mesh', default='default')
    parser.add_argument('--output', default='bench/results', help='folder for the PNGs and the JSON')
    parser.add_argument('--step-seconds', type=float, default=15.0, help='length of the step responses, s')
    parser.add_argument('--fractions', type=float, nargs='+', default=[0.25, 0.5, 0.75, 1.0],
                        help='the continuation to a chamber alone at full pressure, fractions of it')
    args = parser.parse_args(argv)
    single_threaded_blas()      # the reduced plant's products: one BLAS thread (softfd_sim.threads)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    sim, static = shapes(args.mesh, args.fractions)
    tips = draw_shapes(sim, static, out / 'trunk_shapes.png')
    period = 8.0
    programs = {'legacy': ('three sines', TRAINING), 'linear': ('the demo\'s input', PROTOTYPE_TRAINING),
                'converged': ('the demo\'s input', PROTOTYPE_TRAINING)}
    paths = {(name, f'{name} plant, {input_name}'): simulate(name, args.mesh, program, 2 * period, f'{name}, {input_name}')
             for name, (input_name, program) in programs.items()}
    extents = draw_workspace(paths, sim.dt, period, out / 'trunk_workspace.png')
    responses = {(name, label): simulate(name, args.mesh, lambda _t, u=u: u, args.step_seconds, f'{name}, {label}')
                 for name in PLANTS
                 for label, u in (('all chambers', np.ones(3)), ('chamber 0', np.array([1.0, 0.0, 0.0])))}
    tip0 = static['at rest'][sim.mesh.cap_top].mean(axis=0)
    equilibria = {label: x[sim.mesh.cap_top].mean(axis=0) - tip0 for label, x in list(static.items())[1:3]}
    finals = draw_steps(responses, equilibria, sim.dt, out / 'trunk_step_responses.png')
    write_results(out / 'trunk_pictures.json', 'trunk_pictures', [
        {'case': 'static_shapes', 'mesh': args.mesh, 'plant': 'prototype', 'element_order': 2, 'tip_mm': tips},
        {'case': 'workspace_last_period_mm', 'mesh': args.mesh, 'extent_mm': extents},
        {'case': 'step_responses', 'mesh': args.mesh, 'seconds': args.step_seconds, 'final_mm': finals},
    ], wall_time_s=time.perf_counter() - start)
    print(f'wrote {out}/trunk_shapes.png, trunk_workspace.png, trunk_step_responses.png, trunk_pictures.json '
          f'in {time.perf_counter() - start:.0f} s')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
