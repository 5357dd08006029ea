"""Per-message cost of mocap -> end-effector (softfd_monitor.end_effector), in one process.

    ./softfd exec python bench/mocap_bench.py --json bench/results/mocap_bench.json

Cases: five visible markers (the normal frame), two occluded, one outlier
(refit), and a PoseStamped input. Each: the median and 99th percentile of the
wall time of one `update` over 20 000 frames of a moving cap with 0.2 mm
noise, and frames/s.
"""

import argparse
import sys
import time

import numpy as np

from softfd_monitor.end_effector import EndEffectorEstimator, EstimatorConfig
from softfd_sim.rigid import matrix_to_quaternion, quaternion_to_matrix
from softfd_sim.sim_bench import write_results
from softfd_sim.trunk import DEFAULT_MARKERS

LABELS = [f'cap_{i}' for i in range(5)]


def frames(n, rng):
    for k in range(n):
        t = 0.01 * k
        R = quaternion_to_matrix([0.1 * np.sin(t), 0.1 * np.cos(t), 0.0, 1.0])
        p = np.array([0.01 * np.cos(t), 0.01 * np.sin(t), 0.114])
        yield t, R, p, DEFAULT_MARKERS @ R.T + p + rng.normal(0, 2e-4, (5, 3))


def run(case, n):
    est = EndEffectorEstimator(EstimatorConfig(template=DEFAULT_MARKERS))
    rng = np.random.default_rng(0)
    times = np.empty(n)
    visible = np.ones(5, bool)
    if case == 'two_occluded':
        visible[[1, 3]] = False
    for k, (t, R, p, markers) in enumerate(frames(n, rng)):
        if case == 'one_outlier':
            markers[2] += 0.02
        start = time.perf_counter()
        if case == 'pose':
            est.update_pose(t, p, matrix_to_quaternion(R))
        else:
            est.update_markers(t, LABELS, markers, visible)
        times[k] = time.perf_counter() - start
    return {'case': case, 'frames': n, 'median_us': 1e6 * np.median(times),
            'p99_us': 1e6 * np.percentile(times, 99), 'frames_per_s': n / times.sum()}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--json', required=True)
    p.add_argument('--frames', type=int, default=20000)
    args = p.parse_args()
    results = [run(case, args.frames) for case in ('five_visible', 'two_occluded', 'one_outlier', 'pose')]
    for r in results:
        print(f"{r['case']:14s} median {r['median_us']:6.1f} us  p99 {r['p99_us']:6.1f} us  "
              f"{r['frames_per_s']:8.0f} frames/s")
    write_results(args.json, 'mocap_bench', results)
    return 0


if __name__ == '__main__':
    sys.exit(main())
