"""The replay node: a bag back onto its topics, in order, with its timing and /clock."""

import subprocess
import time

import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import StoragePlugin, Writer
from rosgraph_msgs.msg import Clock
from softfd_msgs.msg import ActuatorCommand

from softfd_identify.bag_types import make_typestore
import pytest

pytestmark = pytest.mark.slow          # pytest.ini: node processes or long simulations


def write_bag(path, n=30, period_ns=20_000_000):
    store = make_typestore()
    Command = store.types['softfd_msgs/msg/ActuatorCommand']
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    sent = []
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection('/actuator_cmd', 'softfd_msgs/msg/ActuatorCommand', typestore=store)
        for k in range(n):
            u = np.array([0.01 * k, 0.0, -0.02 * k])
            sent.append(u)
            msg = Command(header=Header(stamp=Time(sec=0, nanosec=0), frame_id=''), u=u)
            w.write(c, 10_000_000_000 + k * period_ns, store.serialize_cdr(msg, 'softfd_msgs/msg/ActuatorCommand'))
    return np.array(sent)


def test_replays_in_order_at_the_rate_with_clock(processes, ros_node, installed, tmp_path):
    sent = write_bag(tmp_path / 'bag')                     # 30 messages over 0.58 s of bag time
    got, clock, arrivals = [], [], []
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    ros_node.node.create_subscription(ActuatorCommand, 'actuator_cmd',
                                      lambda m: (got.append(list(m.u)), arrivals.append(time.monotonic())), qos)
    ros_node.node.create_subscription(Clock, '/clock', clock.append, qos)
    proc = processes.start([str(installed('softfd_identify', 'replay')), '--ros-args',
                            '-p', f'bag:={tmp_path / "bag"}', '-p', 'rate:=0.5', '-p', 'wait_for_subscribers:=true'])
    assert ros_node.spin_until(lambda: proc.poll() is not None, 30), processes.output(proc)
    ros_node.spin_for(0.3)
    assert proc.returncode == 0, processes.output(proc)
    # playback waited for the subscriber: every message, in order
    np.testing.assert_allclose(got, sent)
    # at rate 0.5, 20 ms of bag time take 40 ms of wall time
    spacing = np.median(np.diff(arrivals))
    assert 0.025 < spacing < 0.06
    assert clock[-1].clock.sec == 10 and abs(clock[-1].clock.nanosec - 29 * 20_000_000) < 1000


def test_missing_or_corrupt_bag_stops_the_node_with_the_reason(installed, tmp_path):
    for bag, message in ((tmp_path / 'none', 'cannot read bag'), (tmp_path / 'junk', 'cannot read bag')):
        if bag.name == 'junk':
            bag.mkdir()
            (bag / 'metadata.yaml').write_text('this: [is not a bag')
        result = subprocess.run([str(installed('softfd_identify', 'replay')), '--ros-args', '-p', f'bag:={bag}'],
                                capture_output=True, text=True, timeout=60)
        assert result.returncode == 2 and message in result.stderr, result.stderr
