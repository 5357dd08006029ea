"""``scenario``: run one scenario file through the real nodes over DDS and write its result.

    scenario scenarios/tube_blocked.yaml --output runs/tube_blocked

Starts, as separate processes with ``use_sim_time``: ``mocap_state`` (fed by
the simulated markers), ``fd_monitor`` (if the scenario has a model),
``record`` (if it lists topics), ``excitation`` (the input program), and last
``fem_sim`` (which holds still until its peers are connected, then runs as
fast as the machine allows, with the scenario's faults scheduled). It
watches ``/clock``, ``fault_alarm`` and ``fd_status`` until the sim time
reaches the duration, stops every process it started (also on error or
Ctrl-C), and writes into the output folder: ``result.json`` (the scenario
result, `scenario.result`), ``status.npz`` (the fd_status series),
``residuals.png`` (residuals against thresholds, onsets and detections
marked), the processes' logs, the parameter files of mocap_state and
fd_monitor (what they ran with), and the bag if recording. The result also
has ``gaps`` and ``samples_lost`` as mocap_state and fd_monitor counted them
(their last /diagnostics, waited for after the end), ``sim_per_wall`` (simulated
seconds per wall second from the first /clock tick to the end: how fast the
pipeline ran) and ``cpu_seconds`` (each node process's CPU time, user +
system, start-up included: where the pipeline's CPU went).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from softfd_msgs.msg import Fault, FaultAlarm, FaultDiagnosis, FaultStatus

from softfd_monitor import scenario as scenario_core
from softfd_monitor.parameter_file import read_parameters, write_parameters
from softfd_monitor.scenario import Scenario
from softfd_sim.faults import FaultType
from softfd_sim.ros_qos import CLOCK, LATCHED, STREAM
from softfd_sim.ros_time import to_seconds
from softfd_sim.sim_driver import plant_identity
from softfd_sim.progress import sim_time_bar


def executable(package: str, name: str) -> str:
    from ament_index_python.packages import get_package_prefix
    path = Path(get_package_prefix(package)) / 'lib' / package / name
    if not path.exists():
        raise FileNotFoundError(f'{package} has no executable {name} ({path}): build the workspace')
    return str(path)


def share(package: str, *parts: str) -> str:
    from ament_index_python.packages import get_package_share_directory
    return str(Path(get_package_share_directory(package), *parts))


def ros_list(values) -> str:
    return '[' + ', '.join(repr(float(v)) if not isinstance(v, str) else v for v in values) + ']'


class Processes:
    """Child processes with their logs; `stop_all` ends them all (SIGINT, then SIGKILL)."""

    def __init__(self, folder: Path):
        self.folder, self.running = folder, {}

    def start(self, name: str, argv: list[str]) -> subprocess.Popen:
        log = open(self.folder / f'{name}.log', 'wb')
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        self.running[name] = (proc, log)
        return proc

    def check(self) -> None:
        """RuntimeError with the log tail if a process has exited with an error."""
        for name, (proc, _) in self.running.items():
            code = proc.poll()
            if code not in (None, 0):
                tail = (self.folder / f'{name}.log').read_text(errors='replace').splitlines()[-15:]
                raise RuntimeError(f'{name} exited with code {code}:\n  ' + '\n  '.join(tail))

    def cpu_seconds(self) -> dict[str, float]:
        """{name: CPU time (user + system, s) so far} of the running processes (Linux /proc; a process
        that has ended or cannot be read is left out)."""
        out = {}
        for name, (proc, _) in self.running.items():
            try:
                fields = Path(f'/proc/{proc.pid}/stat').read_text().rsplit(')', 1)[1].split()
            except OSError:
                continue
            out[name] = (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')     # utime, stime
        return out

    def stop_all(self, grace: float = 10.0) -> None:
        for proc, _ in self.running.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + grace
        for proc, log in self.running.values():
            try:
                proc.wait(timeout=max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            log.close()
        self.running = {}


# the nodes whose /diagnostics count gaps and samples lost (the status name's first word)
COUNTING = ('mocap_state', 'fd_monitor')


class Watcher(Node):
    """The runner's own node: sim time, alarms, the monitor's status and the nodes' diagnostics."""

    def __init__(self):
        super().__init__('scenario_runner')
        # one executor for the whole run: rclpy.spin_once(node) builds a new wait set per call, and at the
        # 200+ messages per second of /clock and fd_status that made the runner the busiest process
        self.spinner = SingleThreadedExecutor()     # (not `executor`: rclpy's Node keeps that as a weak reference)
        self.spinner.add_node(self)
        self.sim_time, self.alarms, self.status = 0.0, [], []
        self.diagnostics = {}                      # node name -> (wall time received, {key: value})
        self.create_subscription(Clock, '/clock', self.on_clock, CLOCK)
        self.create_subscription(FaultAlarm, 'fault_alarm', self.alarms.append, LATCHED)
        self.diagnoses = []
        self.create_subscription(FaultDiagnosis, 'fault_diagnosis', self.diagnoses.append, LATCHED)
        self.create_subscription(FaultStatus, 'fd_status', self.on_status, STREAM)
        self.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, STREAM)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            node = status.name.split(':')[0]
            if node in COUNTING or node.startswith('link_'):
                self.diagnostics[node] = (time.monotonic(), {kv.key: kv.value for kv in status.values})

    def losses(self, nodes) -> dict:
        """{'gaps': {node: n}, 'samples_lost': {node: n}} from each node's newest diagnostics."""
        out = {'gaps': {}, 'samples_lost': {}}
        for node in nodes:
            values = self.diagnostics.get(node, (0, {}))[1]
            for key in out:
                out[key][node] = int(values[key]) if key in values else None
        return out

    def isolated(self) -> dict:
        """{detection time: (type or None, segment as in a scenario file or None: unknown, isolation time)} of the
        diagnoses."""
        out = {}
        for d in self.diagnoses:
            kind = FaultType(d.fault.type).name.lower() if d.isolated else None
            segment = None if not d.segment_isolated else 'all' if d.fault.segment == Fault.SEGMENT_ALL \
                else int(d.fault.segment)
            out[to_seconds(d.detection_time)] = (kind, segment, to_seconds(d.isolation_time))
        return out

    def on_clock(self, msg: Clock) -> None:
        self.sim_time = max(self.sim_time, to_seconds(msg.clock))

    def on_status(self, msg: FaultStatus) -> None:
        self.status.append((to_seconds(msg.header.stamp), msg.state, *msg.residual, *msg.threshold, *msg.y_bar, *msg.y))

    def status_arrays(self) -> dict:
        a = np.array(self.status, float).reshape(-1, 26)
        return {'t': a[:, 0], 'state': a[:, 1], 'residual': a[:, 2:8], 'threshold': a[:, 8:14],
                'y_bar': a[:, 14:20], 'y': a[:, 20:26]}

    def wait_for_nodes(self, names: list[str], timeout: float, check) -> bool:
        """True once every node is in the graph; ``check()`` raises if a process has died meanwhile."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if set(names) <= set(self.get_node_names()):
                return True
            check()
            self.spin(0.1)
        return False

    def wait_for_endpoints(self, pairs: list[tuple[str, str]], timeout: float, check) -> list[tuple[str, str]]:
        """Wait until, for every (topic, node) pair, the node subscribes the topic and the topic has a publisher
        in this graph; returns the pairs still missing at ``timeout`` (none: all matched)."""
        def missing():
            out = []
            for topic, node in pairs:
                name = f'/{topic}'
                subscribers = {info.node_name for info in self.get_subscriptions_info_by_topic(name)}
                if node not in subscribers or not self.get_publishers_info_by_topic(name):
                    out.append((topic, node))
            return out
        deadline = time.monotonic() + timeout
        while missing() and time.monotonic() < deadline:
            check()
            self.spin(0.1)
        return missing()

    def spin(self, timeout: float) -> None:
        """Handle a ready callback, waiting up to ``timeout`` s for one (the executor keeps its wait set)."""
        self.spinner.spin_once(timeout_sec=timeout)


def node_parameters(folder: Path, node: str, *layers: dict) -> Path:
    """Write ``folder/<node>.params.yaml`` with the parameters of ``layers``, a later layer winning.

    Everything a node of the run gets goes through this one file under the node's name, because the
    command line's precedence is not the order of its arguments: rcl keeps one entry per node key
    (``/**`` for every ``-p name:=value``, ``mocap_state`` for a file's node-named section) in the order
    each key first appears, and rclpy applies the entries in that order. A ``-p use_sim_time:=true``
    before the shipped config file put every later ``-p`` into an entry the file's section then overrode: the
    runner's ``-p velocity_window:=0.2`` after the file was silently ignored. Kept in the run folder:
    what each node ran with.
    """
    return write_parameters(folder / f'{node}.params.yaml', node, {k: v for layer in layers for k, v in layer.items()})


#: topics published before fem_sim starts (by mocap_state and excitation): a recorder must have subscribed them
#: before the simulation moves, or the bag misses its first samples (across hosts discovery takes ~0.5 s)
EARLY_PUBLISHED = ('end_effector', 'actuator_cmd')

#: fd_monitor parameters its thresholds were calibrated with: a scenario may not run them otherwise
CALIBRATED = ('window_length', 'observer_gain')


def commands(sc: Scenario, folder: Path) -> dict[str, list[str]]:
    """The argv of each node the scenario needs, in start order (fem_sim last; a link's relay, ``link_<k>``,
    just before fem_sim)."""
    sim = ['--ros-args', '-p', 'use_sim_time:=true']
    (folder / 'program.yaml').write_text(yaml.safe_dump({'input': sc.program.source}))
    (folder / 'faults.yaml').write_text(yaml.safe_dump(sc.fault_document()))
    shipped = read_parameters(share('softfd_monitor', 'config', 'mocap_state.yaml'), 'mocap_state')
    params = node_parameters(folder, 'mocap_state', shipped, {'use_sim_time': True}, sc.mocap_state)
    out = {'mocap_state': [executable('softfd_monitor', 'mocap_state'), '--ros-args', '--params-file', str(params)]}
    if sc.model is not None:
        calibrated = read_parameters(sc.thresholds, 'fd_monitor') if isinstance(sc.thresholds, Path) else {}
        for key in CALIBRATED:
            if key in sc.monitor and key in calibrated and float(sc.monitor[key]) != float(calibrated[key]):
                raise ValueError(f'monitor.{key} {sc.monitor[key]:g} differs from the {calibrated[key]:g} the '
                                 f'thresholds in {sc.thresholds} were calibrated with')
        given = {'thresholds': [float(x) for x in sc.thresholds]} if isinstance(sc.thresholds, list) else {}
        params = node_parameters(folder, 'fd_monitor', calibrated, given,
                                 {'use_sim_time': True, ('patterns_folder' if sc.model.is_dir() else 'model_file'): str(sc.model),
                                  'plant': plant_identity(sc.driver_config()),
                                  **({'bank_folder': str(sc.bank)} if sc.bank else {})},
                                 {k: float(v) for k, v in sc.monitor.items()})
        out['fd_monitor'] = [executable('softfd_monitor', 'fd_monitor'), '--ros-args', '--params-file', str(params)]
    if sc.record:
        out['record'] = [executable('softfd_identify', 'record'), *sim, '-p', f'topics:={ros_list(sc.record)}',
                         '-p', f'output:={folder / "bag"}']
    out['excitation'] = [executable('softfd_identify', 'excitation'), *sim, '-p', f'program:={folder / "program.yaml"}',
                         '-p', f'duration:={sc.duration}']
    for k, link in enumerate(sc.links):        # the relay starts before its consumer; the consumer reads its output
        c = link.config
        out[f'link_{k}'] = [executable('softfd_sim', 'link_relay'), *sim, '-r', f'__node:=link_{k}',
                            '-p', f'input:={link.topic}',
                            '-p', f'output:={link.output}', '-p', f'type:={link.type}', '-p', f'drop_rate:={c.drop_rate}',
                            '-p', f'delay:={c.delay}', '-p', f'jitter:={c.jitter}',
                            '-p', f'keep_order:={str(c.keep_order).lower()}', '-p', f'seed:={c.seed}']
        out[link.to] += ['-r', f'{link.topic}:={link.output}']
    m = sc.mocap
    out['fem_sim'] = [executable('softfd_sim', 'fem_sim'), '--ros-args', '-p', f'mesh:={sc.mesh}', '-p', f'plant:={sc.plant}',
                      '-p', f'element_order:={sc.element_order}',
                      '-p', f'reduced_model:={sc.reduced_model}' if sc.reduced_model else "reduced_model:=''",
                      '-p', f'duration:={sc.duration}', '-p', f'seed:={sc.seed}',
                      '-p', f'mocap_noise_std:={float(m["noise_std"])}', '-p', f'mocap_dropout_rate:={float(m["dropout_rate"])}',
                      '-p', f'mocap_latency:={float(m["latency"])}', '-p', f'fault_schedule:={folder / "faults.yaml"}',
                      '-p', 'start_when_connected:=true', '-p', 'lockstep:=true',
                      # never more than 1 s of sim time ahead of the monitor: its queue (2 s) loses nothing however
                      # slow the machine (docs/fault_detection.md section 1)
                      *(['-p', 'pace_topic:=fd_status'] if 'fd_monitor' in out else [])]
    return out


def _terminate(signum, frame):
    raise KeyboardInterrupt(f'signal {signum}')


def interruptible() -> None:
    """Make Ctrl-C (SIGINT) and SIGTERM raise KeyboardInterrupt in this process, also when it was started
    with SIGINT ignored (a background job of a script: `cmd &` without job control), so that the clean-up
    of `run_scenario` runs (a `kill` would otherwise leave its nodes running); the nodes it starts then get
    the default disposition too. Main thread only."""
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _terminate)


def relay_hosts(sc: Scenario) -> dict[str, str]:
    """{relay node: the node it feeds} for the scenario's links: a relay runs where its consumer runs."""
    return {f'link_{k}': link.to for k, link in enumerate(sc.links)}


def run_scenario(sc: Scenario, folder: Path, timeout: float | None = None, quiet: bool = False,
                 stall: float = 60.0, prefixes: dict[str, list[str]] | None = None) -> dict:
    """Run ``sc`` with its outputs in ``folder``; returns the result (also written to result.json).

    ``prefixes``: {node: argv} a node is started under (e.g. ``ip netns exec robot``: the multi-host test
    puts each host's nodes in a network namespace of its own); a link's relay gets its consumer's.

    DDS discovery stays on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) unless the environment
    sets a range: the simulated trunk's commands must never reach a real robot's bridge on the lab's network.

    RuntimeError if the simulation's time stands still for ``stall`` s of wall time (a hung
    pipeline; how fast it runs depends on the mesh and the machine) or the run exceeds ``timeout``
    s of wall time (None: no limit)."""
    folder.mkdir(parents=True, exist_ok=True)
    if (folder / 'bag').exists() and sc.record:
        raise ValueError(f'{folder / "bag"} exists; refusing to overwrite a bag')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    argv = commands(sc, folder)
    prefixes = prefixes or {}
    unknown = sorted(set(prefixes) - set(argv))
    if unknown:
        raise ValueError(f'prefixes for node(s) this scenario does not run: {", ".join(unknown)}')
    beside = relay_hosts(sc)
    argv = {name: [*prefixes.get(beside.get(name, name), []), *args] for name, args in argv.items()}
    processes = Processes(folder)
    # no rclpy signal handlers: Ctrl-C must raise KeyboardInterrupt here, so the finally below stops the nodes
    rclpy.init(args=['--ros-args', '-p', 'use_sim_time:=false'], signal_handler_options=SignalHandlerOptions.NO)
    watcher = Watcher()
    start = time.monotonic()
    try:
        for name, args in argv.items():
            if name == 'fem_sim' and not watcher.wait_for_nodes([n for n in argv if n != 'fem_sim'], 60.0,
                                                                processes.check):
                raise RuntimeError('nodes did not come up within 60 s: ' + ', '.join(argv))
            if name == 'fem_sim':
                unmatched = watcher.wait_for_endpoints([(t, 'record') for t in sc.record if t in EARLY_PUBLISHED],
                                                       30.0, processes.check)
                if unmatched:
                    raise RuntimeError('the recorder had not subscribed within 30 s: '
                                       + ', '.join(t for t, _ in unmatched))
            processes.start(name, args)
        progress = sim_time_bar(sc.duration, 'scenario', disable=quiet)
        last_time, last_change = watcher.sim_time, time.monotonic()
        running = None                               # wall time the sim time first moved
        while watcher.sim_time < sc.duration - 1e-6:
            watcher.spin(0.05)
            processes.check()
            if running is None and watcher.sim_time > 0.0:
                running = time.monotonic()
            if watcher.sim_time > progress.n:
                progress.update(watcher.sim_time - progress.n)
                progress.set_postfix_str(f'alarms {len(watcher.alarms)}', refresh=False)
            now = time.monotonic()
            if watcher.sim_time > last_time:
                last_time, last_change = watcher.sim_time, now
            elif now - last_change > stall:
                raise RuntimeError(f'the simulation stalled: sim time {watcher.sim_time:.2f} s has not moved '
                                   f'for {stall:g} s')
            if timeout is not None and now - start > timeout:
                raise RuntimeError(f'scenario did not finish within {timeout:.0f} s (sim time {watcher.sim_time:.2f} s)')
        # the last samples and alarms still in flight, and diagnostics sent after the end (1 Hz, wall clock)
        end = time.monotonic()
        cpu = processes.cpu_seconds()
        counting = [n for n in COUNTING if n in argv]
        reporting = counting + [n for n in argv if n.startswith('link_')]
        while time.monotonic() < end + 1.0 or (
                time.monotonic() < end + 5.0 and any(watcher.diagnostics.get(n, (0,))[0] < end + 0.5
                                                     for n in reporting)):
            watcher.spin(0.05)
        progress.close()
    finally:
        processes.stop_all()
        watcher.spinner.shutdown()
        watcher.destroy_node()
        rclpy.try_shutdown()
    wall = time.monotonic() - start
    out = scenario_core.result(sc.faults, [to_seconds(a.detection_time) for a in watcher.alarms], sc.duration, wall,
                               watcher.isolated() if sc.bank else None)
    out['alarms'] = [{'detection_time': to_seconds(a.detection_time), 'channels': list(a.channels),
                      'message': a.message} for a in watcher.alarms]
    out.update(watcher.losses(counting))
    # how fast the pipeline ran, and where its CPU went (each node's process, start-up included)
    out['sim_per_wall'] = sc.duration / (end - running) if running is not None and end > running else None
    out['cpu_seconds'] = {name: round(t, 2) for name, t in cpu.items()}
    if 'fd_monitor' in argv:                     # the time judged, and the plant its model was trained on
        out.update(scenario_core.judged(watcher.diagnostics.get('fd_monitor', (0, {}))[1]))
    if sc.links:            # what each relay did, from its diagnostics after the end
        out['links'] = [{'topic': link.topic, 'to': link.to, **{k: int(v) for k, v in
                         watcher.diagnostics.get(f'link_{k}', (0, {}))[1].items()}} for k, link in enumerate(sc.links)]
    out['scenario'] = sc.source
    (folder / 'result.json').write_text(json.dumps(out, indent=1))
    if watcher.status:
        arrays = watcher.status_arrays()
        np.savez(folder / 'status.npz', **arrays)
        from softfd_monitor import figures
        figures.residuals(arrays, out, folder / 'residuals.png', Path(sc.source).stem or 'scenario')
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='scenario', description=__doc__.splitlines()[0])
    ap.add_argument('scenario', help='scenario YAML file')
    ap.add_argument('--output', required=True, help='folder for result.json, logs, figures and the bag')
    ap.add_argument('--timeout', type=float, help='wall-time limit, s (default: none)')
    ap.add_argument('--stall', type=float, default=60.0,
                    help='stop if the sim time stands still this long, s (default 60)')
    ap.add_argument('--prefix', action='append', default=[], metavar='NODE=COMMAND',
                    help="start NODE under COMMAND (e.g. 'fem_sim=ip netns exec robot'); repeatable")
    args = ap.parse_args(argv)
    interruptible()
    try:
        sc = Scenario.from_yaml(args.scenario)
        prefixes = {}
        for entry in args.prefix:
            node, sep, command = entry.partition('=')
            if not (sep and node and command.strip()):
                raise ValueError(f'--prefix {entry!r}: expected NODE=COMMAND')
            prefixes[node] = shlex.split(command)
        out = run_scenario(sc, Path(args.output), args.timeout, stall=args.stall, prefixes=prefixes)
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        print(f'scenario: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('scenario: interrupted; every process stopped', file=sys.stderr)
        return 130
    for f in out['faults']:
        delay = 'not detected' if f['delay'] is None else f'detected after {f["delay"]:.2f} s'
        print(f'{f["type"]} (segment {f["segment"]}) at {f["onset"]:g} s: {delay}')
    print(f'false alarms: {len(out["false_alarms"])}; {out["duration"]:g} s of sim time in {out["wall_time"]:.1f} s; '
          f'gaps {out["gaps"]}, samples lost {out["samples_lost"]}')
    if out['sim_per_wall']:
        cpu = ', '.join(f'{name} {t:.1f}' for name, t in sorted(out['cpu_seconds'].items(), key=lambda kv: -kv[1]))
        print(f'{out["sim_per_wall"]:.2f} sim s per wall s once running; CPU s: {cpu}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
