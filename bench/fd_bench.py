"""Fault detection cost: per-sample time of the detector core (alone, and with a model bank's isolator),
and the latency from an end_effector message to its fault_alarm through the fd_monitor node over DDS.

    ./softfd exec python bench/fd_bench.py --model demo_output/model.npz --bank demo_output/bank \
        --json bench/results/fd_bench.json

Per sample: `FaultDetector.sample` (eq. 19 step with the model's f and g on the active nodes, the L1
window, the decision) along the model's own training orbit (x_bar near it, as in monitoring), median and
99th percentile over 3000 samples (run with NUMBA_NUM_THREADS=1 for one core's cost). With ``--bank``
also `FaultDetector.sample` with the bank's `FaultIsolator` (issue #16: its observers step on every
sample, one per bank entry), in rounds alternating with the detector alone in one process, so their
ratio is measured side by side.

Latency: fd_monitor started on the model with thresholds of 0.3 mm on the positions (the FD observer,
gain 8 /s, follows a 10 mm jump with a time constant of 1/8 s, so the jump's L1 norm over T = 1.5 s is
about 10 mm x (1/8 s) / T = 0.8 mm), fed 100 Hz samples, each with its actuator command (stamped as the sample,
published just before it: the sample need not wait for its command); after the warm-up the position
jumps by 10 mm, and from the sample whose FD signal crosses the threshold the wall time until the
FaultAlarm arrives is taken (the alarm names that sample by its stamp); repeated after each re-arm.
"""

import argparse
import os
import subprocess
import sys
import time

import numpy as np

from softfd_identify.model import ConstantModel
from softfd_identify.model_bank import ModelBank
from softfd_monitor.fault_detector import DetectorConfig, FaultDetector
from softfd_monitor.fault_isolator import FaultIsolator
from softfd_sim.sim_bench import write_results


def orbit(model, n):
    """y along a circle of the trained amplitude around y_ref (positions) with consistent velocities."""
    t = 0.01 * np.arange(n)
    w = 2 * np.pi / 8.0
    amplitude = 0.004
    y = np.tile(model.y_ref, (n, 1))
    y[:, 0] += amplitude * np.cos(w * t)
    y[:, 1] += amplitude * np.sin(w * t)
    y[:, 3] = -amplitude * w * np.sin(w * t)
    y[:, 4] = amplitude * w * np.cos(w * t)
    u = 0.6 * np.sin(w * t[:, None] + np.array([0.0, 2.0944, 4.1888]))
    return t, u, y


def per_sample(model, n=3000, bank=None):
    """Time of `FaultDetector.sample` over ``n`` samples of `orbit` (the first 100 left out: warm caches);
    with ``bank`` (a `ModelBank` beside ``model``) the detector steps the bank's `FaultIsolator` too."""
    config = DetectorConfig(thresholds=(np.inf,) * 6)
    isolator = None if bank is None else FaultIsolator(bank.entries, config.thresholds, config.observer_gain)
    det = FaultDetector(model, config, isolator)
    t, u, y = orbit(model, n)
    times = np.empty(n)
    for k in range(n):
        det.command(t[k], u[k])
        start = time.perf_counter()
        det.sample(t[k], y[k])
        times[k] = time.perf_counter() - start
    times = times[100:]
    return {'median_us': 1e6 * float(np.median(times)), 'p99_us': 1e6 * float(np.percentile(times, 99)),
            'samples_per_s': float(1.0 / np.mean(times)), 'stored_nodes': int(len(model.nodes))}


def bank_cost(model, bank, rounds=5):
    """Per-sample cost with the bank's isolator against the detector alone, alternating ``rounds`` times."""
    alone, banked = [], []
    for _ in range(rounds):
        alone.append(per_sample(model)['median_us'])
        banked.append(per_sample(model, bank=bank)['median_us'])
    return {'entries': len(bank.entries), 'alone_median_us': alone, 'bank_median_us': banked,
            'ratio': [b / a for a, b in zip(alone, banked)],
            'bank_share_of_a_core_at_100_hz': 100 * 1e-6 * max(banked) / 0.01}


def latency(model_path, repeats):
    """Wall time from publishing the sample whose residual crosses the threshold to the FaultAlarm."""
    import rclpy
    from softfd_msgs.msg import ActuatorCommand, EndEffectorState, FaultAlarm
    from softfd_msgs.srv import Rearm
    from softfd_monitor.ros_scenario import executable
    from softfd_sim.ros_qos import LATCHED, STREAM
    from softfd_sim.ros_time import to_seconds
    model = ConstantModel.load(model_path)
    proc = subprocess.Popen([executable('softfd_monitor', 'fd_monitor'), '--ros-args', '-p', f'model_file:={model_path}',
                             '-p', 'thresholds:=[3e-4, 3e-4, 3e-4, .inf, .inf, .inf]', '-p', 'warmup:=0.5',
                             '-p', 'resume_warmup:=0.5'], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rclpy.init()
    node = rclpy.create_node('fd_bench')
    pub = node.create_publisher(EndEffectorState, 'end_effector', STREAM)
    cmd = node.create_publisher(ActuatorCommand, 'actuator_cmd', STREAM)
    alarms = []
    node.create_subscription(FaultAlarm, 'fault_alarm', lambda m: alarms.append((time.perf_counter(), m)), LATCHED)
    rearm = node.create_client(Rearm, 'fd_monitor/rearm')
    sent_at, out = {}, []
    try:
        while pub.get_subscription_count() == 0:
            rclpy.spin_once(node, timeout_sec=0.1)
        for _ in range(repeats):
            start, count = time.monotonic(), len(alarms)
            while len(alarms) == count and time.monotonic() - start < 10.0:
                jump = 0.01 if time.monotonic() - start > 1.0 else 0.0     # 10 mm after the warm-up
                msg = EndEffectorState(valid=True, velocity_valid=True)
                stamp = node.get_clock().now()
                command = ActuatorCommand(u=[0.0, 0.0, 0.0])        # in force at the sample's stamp
                command.header.stamp = stamp.to_msg()
                cmd.publish(command)
                msg.header.stamp, msg.header.frame_id = stamp.to_msg(), 'softfd_base'
                msg.position.x, msg.position.y, msg.position.z = (model.y_ref[0] + jump, model.y_ref[1], model.y_ref[2])
                pub.publish(msg)
                sent_at[round(stamp.nanoseconds * 1e-9, 6)] = time.perf_counter()
                end = time.monotonic() + 0.01
                while time.monotonic() < end:
                    rclpy.spin_once(node, timeout_sec=0.001)
            if len(alarms) > count:
                arrival, alarm = alarms[-1]
                sent = sent_at.get(round(to_seconds(alarm.detection_time), 6))
                if sent is not None:
                    out.append(arrival - sent)
            future = rearm.call_async(Rearm.Request(reason='bench'))
            while not future.done():
                rclpy.spin_once(node, timeout_sec=0.01)
    finally:
        proc.terminate()
        proc.wait()
        node.destroy_node()
        rclpy.shutdown()
    out = np.array(out)
    return {'repeats': int(len(out)), 'median_ms': 1e3 * float(np.median(out)), 'max_ms': 1e3 * float(out.max())}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--model', required=True, help='model .npz (e.g. the demo output)')
    p.add_argument('--json', required=True)
    p.add_argument('--bank', help='a model bank folder (train_bank) beside --model: its per-sample cost too')
    p.add_argument('--repeats', type=int, default=20)
    args = p.parse_args(argv)
    model = ConstantModel.load(args.model)
    cost = per_sample(model)
    print(f'per sample: median {cost["median_us"]:.0f} us, p99 {cost["p99_us"]:.0f} us '
          f'({cost["samples_per_s"]:.0f} samples/s; {cost["stored_nodes"]} stored nodes)')
    cases = [{'case': 'per_sample', **cost}]
    if args.bank:
        bank = bank_cost(model, ModelBank.load(args.bank))
        print(f'per sample with the bank ({bank["entries"]} models), alternating rounds: '
              + ', '.join(f'{b:.0f} us against {a:.0f} us alone ({r:.2f}x)'
                          for a, b, r in zip(bank['alone_median_us'], bank['bank_median_us'], bank['ratio']))
              + f'; {bank["bank_share_of_a_core_at_100_hz"]:.1f} % of a core at 100 Hz')
        cases.append({'case': 'per_sample_with_bank', **bank})
    lat = latency(os.path.abspath(args.model), args.repeats)
    print(f'end_effector -> fault_alarm over DDS: median {lat["median_ms"]:.2f} ms, max {lat["max_ms"]:.2f} ms '
          f'({lat["repeats"]} alarms)')
    write_results(args.json, 'fd_bench', cases + [{'case': 'alarm_latency', **lat}], model=args.model,
                  bank=args.bank)
    return 0


if __name__ == '__main__':
    sys.exit(main())
