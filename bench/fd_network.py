"""Fault detection across hosts on a lossy, late network (issue #18): detection delays and false alarms with
1 % and 5 % of the messages dropped and 5-20 ms of one-way latency, on mocap/markers and on end_effector.

    ./softfd exec python bench/fd_network.py --demo demo_output --json bench/results/fd_network.json

Every run goes through the real nodes on three hosts (network namespaces on a bridge that forwards no
multicast, the shipped unicast profile; `softfd_monitor.netns_hosts`): fem_sim on the robot host,
mocap_state and fd_monitor on the monitoring host, excitation and the runner on the third, and one
`link_relay` in front of the node that consumes the lossy topic. The scenarios are the demo's plan
(its model, thresholds and bank; the three fault scenarios and ``--healthy`` healthy runs, the demo's
seeds), each under every link. Needs root. Writes the JSON and a PNG.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import yaml

from softfd_monitor.demo import Plan
from softfd_monitor.netns_hosts import Network, dds_environment, scenario_command, unavailable
from softfd_monitor.ros_scenario import executable, share
from softfd_sim.sim_bench import write_results

LINKS = [{'topic': topic, 'to': to, 'drop_rate': drop, 'delay': 0.0125, 'jitter': 0.0075}   # 5-20 ms one way
         for topic, to in (('mocap/markers', 'mocap_state'), ('end_effector', 'fd_monitor')) for drop in (0.01, 0.05)]
PLACEMENT = {'fem_sim': 'robot', 'mocap_state': 'monitor', 'fd_monitor': 'monitor'}


def scenarios(plan: Plan, demo: Path, healthy: int) -> list[tuple[str, dict]]:
    """The demo's fault scenarios and healthy runs (its seeds), with its model, thresholds and bank."""
    model, thresholds = str((demo / 'model.npz').resolve()), str((demo / 'thresholds.yaml').resolve())
    bank = str((demo / 'bank').resolve()) if (demo / 'bank').is_dir() else None
    docs = [(f'fault_{kind}', plan.scenario(20 + k, plan.run_duration, model, [(kind, segment)], thresholds=thresholds,
                                            bank=bank)) for k, (kind, segment) in enumerate(plan.faults)]
    docs += [(f'healthy_{k + 1}', plan.scenario(30 + k, plan.run_duration, model, thresholds=thresholds, bank=bank))
             for k in range(healthy)]
    return docs


def plot(path: Path, rows: list) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np
    configs = sorted({r['link'] for r in rows}, key=[r['link'] for r in rows].index)
    kinds = sorted({r['fault'] for r in rows if r['fault'] != 'none'})
    fig, ax = plt.subplots(figsize=(9, 4))
    width = 0.8 / max(len(kinds), 1)
    for j, kind in enumerate(kinds):
        delays = [next((r['delay'] for r in rows if r['link'] == c and r['fault'] == kind), None) for c in configs]
        ax.bar(np.arange(len(configs)) + j * width, [np.nan if d is None else d for d in delays], width, label=kind)
    false_alarms = [sum(r['false_alarms'] for r in rows if r['link'] == c) for c in configs]
    ax.set_xticks(np.arange(len(configs)) + width * (len(kinds) - 1) / 2,
                  [f'{c}\n{fa} false alarm(s)' for c, fa in zip(configs, false_alarms)], fontsize=8)
    ax.set_ylabel('detection delay (s)')
    ax.set_title('detection across three hosts, lossy link (5-20 ms)')
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='fd_network', description=__doc__.splitlines()[0])
    ap.add_argument('--demo', type=Path, required=True, help='a demo folder (demo.json, model.npz, thresholds.yaml, bank/)')
    ap.add_argument('--healthy', type=int, default=2, help='healthy runs per link')
    ap.add_argument('--output', type=Path, default=Path('fd_network_runs'), help='folder for the runs')
    ap.add_argument('--json', type=Path, required=True, help='benchmark JSON to write (a PNG beside it)')
    args = ap.parse_args(argv)
    reason = unavailable()
    if reason:
        print(f'fd_network: {reason}', file=sys.stderr)
        return 2
    plan = Plan.from_dict(json.loads((args.demo / 'demo.json').read_text())['plan'])
    rows, start = [], time.monotonic()
    with Network(['robot', 'monitor', 'recorder'], block_multicast=True) as net:
        args.output.mkdir(parents=True, exist_ok=True)
        profile = net.unicast_profile(Path(share('softfd_monitor', 'config', 'fastdds_unicast.xml')),
                                      args.output / 'fastdds_unicast.xml')
        env = {**os.environ, **dds_environment(profile)}
        for k, link in enumerate(LINKS):
            label = f'{link["topic"]} {link["drop_rate"]:.0%}'
            for name, doc in scenarios(plan, args.demo, args.healthy):
                folder = args.output / f'link{k}_{name}'
                path = folder.with_suffix('.yaml')
                path.write_text(yaml.safe_dump({**doc, 'links': [{**link, 'seed': k}]}, sort_keys=False))
                proc = subprocess.run(scenario_command(net, 'recorder', PLACEMENT, executable('softfd_monitor', 'scenario'),
                                                       path, folder), env=env, capture_output=True, text=True)
                if proc.returncode != 0:
                    print(f'fd_network: {label} {name} failed:\n{proc.stderr[-2000:]}', file=sys.stderr)
                    return 1
                r = json.loads((folder / 'result.json').read_text())
                fault = r['faults'][0] if r['faults'] else None
                rows.append({'link': label, 'scenario': name, 'fault': fault['type'] if fault else 'none',
                             'delay': fault['delay'] if fault else None,
                             'isolated': fault.get('isolated') if fault else None,
                             'false_alarms': len(r['false_alarms']), 'samples_lost': r['samples_lost'],
                             'link_counters': r['links'][0], 'wall_time': round(r['wall_time'], 1)})
                print(f'{label:24s} {name:26s} delay {rows[-1]["delay"]}, false alarms {rows[-1]["false_alarms"]}, '
                      f'lost {r["samples_lost"]}, link {r["links"][0]}', flush=True)
    write_results(args.json, 'fd_network', rows, demo=str(args.demo), links=LINKS, placement=PLACEMENT,
                  wall_time=round(time.monotonic() - start, 1))
    plot(args.json.with_suffix('.png'), rows)
    print(f'wrote {args.json} and {args.json.with_suffix(".png")}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
