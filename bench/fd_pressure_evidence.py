"""What the chamber pressures tell about a fault (issue #16, "other evidence"): each fault mode's pressure change
against the healthy run, per chamber, in the first seconds after the onset, at several onsets.

    ./softfd exec python bench/fd_pressure_evidence.py --demo demo_output --onsets 18 19 21 \
        --json bench/results/fd_pressure_evidence.json

The demo's plant in one process (`softfd_monitor.plant_runs`): one healthy run and, forked off it at each
onset, every mode of the bank (full magnitude). For each run, dp_i(T) = p_i(fault) - p_i(healthy), chamber
i, T after the onset, in kPa (the simulator's pressures: the prototype has no sensors, so this says what a
trunk with pressure sensors would gain). Also, per run, the chamber whose |dp| is largest at each T, and
for the stuck segments whether the held segment's chamber rose more than that same chamber does when
another segment is held (the only way its pressures could name the segment). Writes the JSON and a PNG.
"""

from __future__ import annotations

import os

os.environ.setdefault('NUMBA_THREADING_LAYER', 'workqueue')   # fork() is unsafe after GNU OpenMP started

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from softfd_identify.model_bank import mode_name
from softfd_monitor.demo import Plan
from softfd_monitor.fault_recordings import BANK_MODES, fault_of
from softfd_monitor.plant_runs import branches
from softfd_sim.sim_bench import write_results

HORIZONS = (0.25, 0.5, 1.0, 2.0)   # s after the onset


def plot(path: Path, rows: list) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    onsets = sorted({r['onset'] for r in rows})
    fig, axes = plt.subplots(1, len(onsets), figsize=(4.2 * len(onsets), 3.8), squeeze=False, sharey=True)
    for ax, onset in zip(axes[0], onsets):
        here = [r for r in rows if r['onset'] == onset]
        dp = np.array([r['dp_kpa'][HORIZONS.index(0.5)] for r in here])
        ax.imshow(dp, cmap='RdBu_r', vmin=-np.abs(dp).max(), vmax=np.abs(dp).max(), aspect='auto')
        for i in range(dp.shape[0]):
            for j in range(3):
                ax.text(j, i, f'{dp[i, j]:+.1f}', ha='center', va='center', fontsize=7)
        ax.set_xticks(range(3), [f'chamber {j}' for j in range(3)], fontsize=8)
        ax.set_yticks(range(len(here)), [r['mode'] for r in here], fontsize=8)
        ax.set_title(f'dp (kPa) 0.5 s after an onset at {onset:g} s', fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='fd_pressure_evidence', description=__doc__.splitlines()[0])
    ap.add_argument('--demo', type=Path, required=True, help='a demo folder (its demo.json: the plan)')
    ap.add_argument('--onsets', type=float, nargs='+', default=[18.0, 19.0, 21.0], help='sim s')
    ap.add_argument('--seed', type=int, default=3, help='mocap seed (the pressures do not depend on it)')
    ap.add_argument('--json', type=Path, required=True, help='benchmark JSON to write (a PNG beside it)')
    args = ap.parse_args(argv)
    plan = Plan.from_dict(json.loads((args.demo / 'demo.json').read_text())['plan'])
    keys = [(m, onset) for onset in args.onsets for m in BANK_MODES]
    start = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        healthy, runs = branches(plan, args.seed, [fault_of(m, onset) for m, onset in keys], max(HORIZONS) + 0.01,
                                 Path(tmp), log=lambda s: print(s, flush=True))
    rows = []
    for (m, onset), run in zip(keys, runs):
        i = np.searchsorted(healthy['t'], onset - 1e-9)
        dp = [(run['p'][round(T / 0.01) - 1] - healthy['p'][i + round(T / 0.01) - 1]) / 1e3 for T in HORIZONS]
        rows.append({'mode': mode_name(m), 'onset': onset, 'dp_kpa': np.round(dp, 3).tolist(),
                     'largest_chamber': [int(np.argmax(np.abs(d))) for d in dp]})
    # a held segment's own chamber against the same chamber when another segment is held
    for onset in args.onsets:
        stuck = {r['mode']: np.array(r['dp_kpa']) for r in rows if r['onset'] == onset and 'stuck' in r['mode']}
        for r in rows:
            if r['onset'] == onset and r['mode'] in stuck:
                s = int(r['mode'][-1])
                others = [stuck[k][:, s] for k in stuck if k != r['mode']]
                r['own_chamber_excess_kpa'] = np.round(stuck[r['mode']][:, s] - np.max(others, axis=0), 3).tolist()
    for r in rows:
        print(f'{r["mode"]:22s} at {r["onset"]:5.2f} s  dp(0.5 s) {r["dp_kpa"][1]} kPa, largest |dp| chamber '
              f'{r["largest_chamber"]}' + (f', own-chamber excess {r["own_chamber_excess_kpa"]}'
                                          if 'own_chamber_excess_kpa' in r else ''), flush=True)
    write_results(args.json, 'fd_pressure_evidence', rows, demo=str(args.demo), horizons=list(HORIZONS),
                  wall_time=round(time.monotonic() - start, 1))
    plot(args.json.with_suffix('.png'), rows)
    print(f'wrote {args.json} and {args.json.with_suffix(".png")}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
