"""link_relay over DDS: what it forwards is byte for byte what it received, in order, minus the drops it counts
in /diagnostics; a wrong parameter stops it at start with a message naming it."""

import subprocess

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from softfd_msgs.msg import Markers

from softfd_sim.ros_qos import STREAM

pytestmark = pytest.mark.slow          # pytest.ini: node processes or long simulations

N = 400


def test_the_relay_forwards_what_it_does_not_drop_unchanged_and_in_order(processes, ros_node, installed):
    relay = processes.start([str(installed('softfd_sim', 'link_relay')), '--ros-args', '-p', 'input:=relay_in',
                             '-p', 'output:=relay_out', '-p', 'type:=softfd_msgs/msg/Markers', '-p', 'drop_rate:=0.1',
                             '-p', 'delay:=0.02', '-p', 'jitter:=0.01', '-p', 'seed:=3'])
    node, got, diagnostics = ros_node.node, [], []
    pub = node.create_publisher(Markers, 'relay_in', STREAM)
    node.create_subscription(Markers, 'relay_out', got.append, STREAM)
    node.create_subscription(DiagnosticArray, '/diagnostics',
                             lambda m: diagnostics.extend(s for s in m.status if s.name == 'link_relay: link'), STREAM)
    assert ros_node.spin_until(lambda: pub.get_subscription_count() and node.count_publishers('relay_out'), 30), \
        processes.output(relay)
    ros_node.spin_for(1.0)                              # the relay's publisher matched to this subscription too
    for k in range(N):
        msg = Markers(labels=[f'cap_{k % 5}'], positions=[Point(x=k * 1e-3, y=-0.5, z=float(k))], visible=[k % 2 == 0])
        msg.header.stamp.sec, msg.header.stamp.nanosec = k // 100, (k % 100) * 10_000_000
        pub.publish(msg)
        ros_node.spin_for(0.005)
    values = lambda: {kv.key: int(kv.value) for kv in diagnostics[-1].values} if diagnostics else {}  # noqa: E731
    assert ros_node.spin_until(lambda: values().get('sent') == N and len(got) == N - values()['dropped'], 30), \
        (len(got), values(), processes.output(relay))
    counters = values()
    assert 0.02 * N < counters['dropped'] < 0.2 * N and counters['reordered'] == 0
    order = [int(m.positions[0].z) for m in got]
    assert order == sorted(order)                        # in sending order (keep_order), nothing twice
    for m in got:                                        # the bytes unchanged: every field as it was sent
        k = int(m.positions[0].z)
        assert (m.labels, m.positions[0].x, m.positions[0].y, list(m.visible)) == ([f'cap_{k % 5}'], k * 1e-3, -0.5,
                                                                                     [k % 2 == 0])
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (k // 100, (k % 100) * 10_000_000)


@pytest.mark.parametrize('args, message', [
    (['-p', 'input:=a', '-p', 'output:=a', '-p', 'type:=softfd_msgs/msg/Markers'], 'two different topic names'),
    (['-p', 'input:=a', '-p', 'output:=b', '-p', 'type:=softfd_msgs/Markers'], 'expected package/msg/Name'),
    (['-p', 'input:=a', '-p', 'output:=b', '-p', 'type:=softfd_msgs/msg/Nothing'], "no message type 'softfd_msgs/msg/Nothing'"),
    (['-p', 'input:=a', '-p', 'output:=b', '-p', 'type:=softfd_msgs/msg/Markers', '-p', 'drop_rate:=1.0'],
     r'drop_rate must be in [0, 1)'),
])
def test_wrong_parameters_stop_the_relay_naming_them(installed, args, message):
    proc = subprocess.run([str(installed('softfd_sim', 'link_relay')), '--ros-args', *args], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
