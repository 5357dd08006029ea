"""The mocap_state node over DDS: markers in, end-effector state and diagnostics out."""

import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Point, PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from softfd_msgs.msg import EndEffectorState, Markers

from softfd_sim.ros_time import to_seconds
from softfd_sim.trunk import DEFAULT_MARKERS

pytestmark = pytest.mark.slow          # pytest.ini: node processes or long simulations

STREAM = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'mocap_state.yaml'


def test_shipped_template_is_the_simulators_cap():
    params = yaml.safe_load(CONFIG.read_text())['mocap_state']['ros__parameters']
    np.testing.assert_allclose(np.reshape(params['template'], (-1, 3)), DEFAULT_MARKERS)


def frame(stamp_s, offset):
    m = Markers()
    m.header.stamp.sec, m.header.stamp.nanosec = int(stamp_s), int(round((stamp_s % 1) * 1e9))
    m.header.frame_id = 'mocap'
    m.labels = [f'cap_{i}' for i in range(5)]
    m.positions = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in DEFAULT_MARKERS + offset]
    m.visible = [True] * 5
    return m


def test_mocap_state_tracks_markers_and_goes_stale(processes, ros_node, installed):
    proc = processes.start([str(installed('softfd_monitor', 'mocap_state')), '--ros-args',
                            '--params-file', str(CONFIG)])
    node = ros_node.node
    states, diagnostics = [], []
    sub = node.create_subscription(EndEffectorState, 'end_effector', states.append, STREAM)
    node.create_subscription(DiagnosticArray, '/diagnostics',
                             lambda m: diagnostics.extend(s for s in m.status if s.name.startswith('mocap_state')),
                             STREAM)
    pub = node.create_publisher(Markers, 'mocap/markers', STREAM)
    assert ros_node.spin_until(lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0, 30), \
        processes.output(proc)
    # priming frames until a state comes back: then both directions are matched (otherwise the first
    # states of the run below could go to nobody); they are 1 s older than the run, outside its windows
    prime = time.time() - 1.0
    deadline = time.monotonic() + 30
    while not states and time.monotonic() < deadline:
        pub.publish(frame(prime, np.array([0.0, 0.0, 0.114])))
        prime += 0.01
        ros_node.spin_for(0.05)
    assert states, processes.output(proc)
    start = prime + 1.0

    def run():
        return [s for s in states if to_seconds(s.header.stamp) >= start - 1e-6]

    velocity = np.array([0.01, -0.02, 0.005])          # m/s, a straight line
    sent = []
    for k in range(60):
        stamp = start + 0.01 * k
        pub.publish(frame(stamp, np.array([0.0, 0.0, 0.114]) + velocity * 0.01 * k))
        sent.append(stamp)
        if k == 30:
            pub.publish(frame(stamp, np.zeros(3)))     # duplicate stamp: rejected, not published
        ros_node.spin_for(0.01)
    assert ros_node.spin_until(lambda: len(run()) >= 60, 10), processes.output(proc)
    ros_node.spin_for(0.3)
    assert len(run()) == 60, 'the duplicate frame must not produce an output'
    last = states[-1]
    assert last.header.frame_id == 'softfd_base' and last.valid and last.status == EndEffectorState.STATUS_OK
    np.testing.assert_allclose([last.position.x, last.position.y, last.position.z],
                               np.array([0.0, 0.0, 0.114]) + velocity * 0.59, atol=1e-9)
    assert last.velocity_valid
    np.testing.assert_allclose([last.velocity.x, last.velocity.y, last.velocity.z], velocity, atol=1e-6)
    # the stream stops: diagnostics report STALE
    assert ros_node.spin_until(lambda: diagnostics and diagnostics[-1].level == DiagnosticStatus.STALE, 5), \
        [(d.level, d.message) for d in diagnostics]


def test_pose_input_from_a_rigid_body_driver(processes, ros_node, installed):
    proc = processes.start([str(installed('softfd_monitor', 'mocap_state')), '--ros-args', '-p', 'input:=pose',
                            '-p', 'ee_offset:=[0.0, 0.0, -0.01]', '-p', 'input_reliability:=best_effort'])
    node = ros_node.node
    states = []
    sub = node.create_subscription(EndEffectorState, 'end_effector', states.append, STREAM)
    pub = node.create_publisher(PoseStamped, 'mocap/pose', QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    assert ros_node.spin_until(lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0, 30), \
        processes.output(proc)
    for k in range(20):
        msg = PoseStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = 100, 10_000_000 * k
        msg.pose.position.x, msg.pose.position.z = 0.001 * k, 0.12
        msg.pose.orientation.w = 1.0
        pub.publish(msg)
        ros_node.spin_for(0.01)
    assert ros_node.spin_until(lambda: states and states[-1].header.stamp.nanosec == 190_000_000, 10)
    last = states[-1]
    np.testing.assert_allclose([last.position.x, last.position.z], [0.019, 0.11], atol=1e-12)
    assert last.velocity_valid and abs(last.velocity.x - 0.1) < 1e-9


@pytest.mark.parametrize('args, message', [
    (['-p', 'template:=[0.0, 0.0, 0.0]'], 'parameter template'),
    (['-p', 'input:=video'], 'parameter input'),
    (['-p', 'mocap_to_base_rotation:=[0.0, 0.0, 0.0, 0.0]'], 'quaternion'),
])
def test_bad_parameters_stop_the_node_with_a_clear_message(installed, args, message):
    result = subprocess.run([str(installed('softfd_monitor', 'mocap_state')), '--ros-args', *args],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and message in result.stderr, result.stderr
