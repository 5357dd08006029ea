"""The prototype-scale plant (`softfd_sim.trunk.prototype_plant`) against issue #14's targets, in time.

    ./softfd exec python bench/prototype_plant.py --json bench/results/prototype_plant.json \
        --png bench/results/prototype_plant.png

- full inflation: all pumps at full duty for 30 s, the tip's rise against time, and the static
  equilibrium at `full_inflation_pressure` it tends to;
- one chamber: chamber 0 alone for 15 s (the lateral motion and its direction), and the static
  responses of all three (their azimuths);
- 60 s of maximal and random inputs (full inflation, vacuum, one chamber against the others, then random
  commands held 0.2-1 s): inverted elements, the smallest det F, the pressures' range;
- wall time per simulated second of each run (this machine; the step's cost is sim_bench's).
"""

import argparse
import time

import numpy as np

from softfd_sim.pneumatics import full_inflation_pressure
from softfd_sim.sim_bench import write_results
from softfd_sim.progress import sim_time_bar
from softfd_sim.trunk import TrunkSimulator, prototype_plant


def run(sim, commands, label):
    """Step through commands (K, 3); returns times (K,), tip (K, 3), the run's worst inverted count and
    smallest det F, and the wall time."""
    tip, worst, det_min = np.empty((len(commands), 3)), 0, np.inf
    start = sim.end_effector()[:3]
    wall = time.perf_counter()
    for k, u in enumerate(sim_time_bar(len(commands), label, sim.dt, iterable=commands)):
        sim.step(u)
        tip[k] = sim.end_effector()[:3] - start
        worst, det_min = max(worst, sim.elasticity.inverted), min(det_min, sim.elasticity.J.min())
    return sim.dt * np.arange(1, len(commands) + 1), tip, worst, det_min, time.perf_counter() - wall


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--mesh', default='default')
    parser.add_argument('--json', default='bench/results/prototype_plant.json')
    parser.add_argument('--png', default='bench/results/prototype_plant.png')
    args = parser.parse_args()
    material, pneumatics = prototype_plant()
    new = lambda: TrunkSimulator(args.mesh, material=material, pneumatics=pneumatics)   # noqa: E731
    dt = new().dt
    steps = lambda seconds, u: [np.asarray(u, float)] * int(round(seconds / dt))        # noqa: E731
    results = []

    sim = new()
    p_full = full_inflation_pressure(pneumatics)
    rest_tip = sim.x[sim.mesh.cap_top].mean(axis=0)
    static = [sim.equilibrium(p_full * g)[sim.mesh.cap_top].mean(axis=0) - rest_tip
              for g in (np.ones(3), *np.eye(3))]
    results.append({'case': 'static', 'full_inflation_pressure_pa': p_full,
                    'full_inflation_rise_m': float(static[0][2]),
                    'one_chamber_lateral_m': [float(np.hypot(*d[:2])) for d in static[1:]],
                    'one_chamber_azimuth_deg': [float(np.degrees(np.arctan2(d[1], d[0]))) for d in static[1:]]})
    print(results[-1], flush=True)

    t_full, tip_full, inv, det, wall = run(sim, steps(30, [1, 1, 1]), 'full inflation')
    results.append({'case': 'full_inflation_30s', 'rise_m': float(tip_full[-1, 2]),
                    'rise_at_s': {str(s): float(tip_full[int(round(s / dt)) - 1, 2]) for s in (2, 4, 8, 15, 30)},
                    'pressure_pa': sim.gauge_pressure().tolist(), 'inverted_max': inv, 'det_f_min': det,
                    'wall_s_per_sim_s': wall / 30})
    print(results[-1], flush=True)

    sim = new()
    t_one, tip_one, inv, det, wall = run(sim, steps(15, [1, 0, 0]), 'chamber 0')
    results.append({'case': 'chamber_0_15s', 'lateral_m': float(np.hypot(*tip_one[-1, :2])),
                    'azimuth_deg': float(np.degrees(np.arctan2(tip_one[-1, 1], tip_one[-1, 0]))),
                    'inverted_max': inv, 'det_f_min': det, 'wall_s_per_sim_s': wall / 15})
    print(results[-1], flush=True)

    sim = new()
    rng = np.random.default_rng(0)
    schedule = steps(8, [1, 1, 1]) + steps(4, [-1, -1, -1]) + steps(6, [1, -1, -1]) + steps(6, [-1, 1, 1])
    while len(schedule) < 6000:
        schedule += steps(rng.choice([0.2, 0.5, 1.0]), rng.uniform(-1, 1, 3))
    schedule = schedule[:6000]
    t_rand, tip_rand, inv, det, wall = run(sim, schedule, 'maximal and random')
    results.append({'case': 'maximal_and_random_60s', 'inverted_max': inv, 'det_f_min': det,
                    'tip_range_m': (tip_rand.max(axis=0) - tip_rand.min(axis=0)).tolist(),
                    'wall_s_per_sim_s': wall / 60})
    print(results[-1], flush=True)
    write_results(args.json, 'prototype_plant', results, mesh=args.mesh)

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    ax[0].plot(t_full, 1e3 * tip_full[:, 2], label='all three chambers: rise')
    ax[0].plot(t_one, 1e3 * np.hypot(tip_one[:, 0], tip_one[:, 1]), label='chamber 0 alone: lateral')
    ax[0].axhline(1e3 * static[0][2], ls=':', c='C0', label='static, full inflation')
    ax[0].axhspan(50, 70, color='C2', alpha=0.15, label='target 50-70 mm')
    ax[0].set(xlabel='time (s)', ylabel='tip displacement (mm)', title='full duty from rest')
    ax[0].legend(fontsize=8)
    ax[1].plot(1e3 * tip_rand[:, 0], 1e3 * tip_rand[:, 1], lw=0.6)
    ax[1].set(xlabel='x (mm)', ylabel='y (mm)', title='tip over 60 s of maximal and random inputs', aspect='equal')
    ax[2].plot(t_rand, 1e3 * tip_rand[:, 2], lw=0.8)
    ax[2].set(xlabel='time (s)', ylabel='z (mm)', title='tip height, same run')
    fig.suptitle(f'prototype plant ({args.mesh} mesh): Yeoh Ecoflex 00-30, hoop rings, pumps stall at '
                 f'{pneumatics.stall_pressure / 1e3:.0f} kPa')
    fig.tight_layout()
    fig.savefig(args.png, dpi=110)
    print('wrote', args.json, args.png)


if __name__ == '__main__':
    main()
