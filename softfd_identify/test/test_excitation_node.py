"""The excitation node over DDS: the program's u(t), then idle."""

import subprocess

import numpy as np
import yaml
from rclpy.qos import QoSProfile, ReliabilityPolicy
from softfd_msgs.msg import ActuatorCommand
import pytest

pytestmark = pytest.mark.slow          # pytest.ini: node processes or long simulations

STREAM = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def test_publishes_the_program_then_stops_the_pumps(processes, ros_node, installed, tmp_path):
    program = tmp_path / 'steps.yaml'
    program.write_text(yaml.safe_dump({'input': {'type': 'steps', 'steps': [{'at': 0.0, 'u': [0.5, -0.25, 0.0]}]}}))
    proc = processes.start([str(installed('softfd_identify', 'excitation')), '--ros-args',
                            '-p', f'program:={program}', '-p', 'rate:=50.0', '-p', 'duration:=1.0'])
    got = []
    ros_node.node.create_subscription(ActuatorCommand, 'actuator_cmd', got.append, STREAM)
    assert ros_node.spin_until(lambda: got and list(got[-1].u) == [0.0, 0.0, 0.0], 30), processes.output(proc)
    commands = np.array([m.u for m in got])
    assert np.all(commands[:-1] == [0.5, -0.25, 0.0])
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in got])
    assert np.all(np.diff(stamps) > 0)
    ros_node.spin_for(0.3)
    assert list(got[-1].u) == [0.0, 0.0, 0.0], 'nothing after the final zero command'
    # stamped at their ticks (start + k / rate): the program's last tick before 1 s, the zero at or after it
    # (on the wall clock a tick the timer was late for is skipped, so the count depends on the load)
    assert stamps[-2] - stamps[0] < 1.0 - 1e-9 and stamps[-1] - stamps[0] >= 1.0 - 1e-6


def test_waits_for_a_subscriber_before_it_starts(processes, ros_node, installed, tmp_path):
    program = tmp_path / 'steps.yaml'
    program.write_text(yaml.safe_dump({'input': {'type': 'steps', 'steps': [{'at': 0.0, 'u': [0.5, 0.0, 0.0]}]}}))
    proc = processes.start([str(installed('softfd_identify', 'excitation')), '--ros-args',
                            '-p', f'program:={program}', '-p', 'rate:=50.0', '-p', 'duration:=0.5'])
    assert ros_node.spin_until(lambda: ros_node.node.count_publishers('/actuator_cmd') == 1, 30), processes.output(proc)
    ros_node.spin_for(1.0)                                           # longer than the program: nobody listens
    got = []
    subscribed = ros_node.node.get_clock().now().nanoseconds * 1e-9
    ros_node.node.create_subscription(ActuatorCommand, 'actuator_cmd', got.append, STREAM)
    assert ros_node.spin_until(lambda: got and list(got[-1].u) == [0.0, 0.0, 0.0], 30), processes.output(proc)
    assert [list(m.u) for m in got[:-1]] == [[0.5, 0.0, 0.0]] * (len(got) - 1) and len(got) >= 2
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in got]
    # the program began once this subscriber was there (not during the second nobody listened), and ran whole
    assert stamps[0] >= subscribed - 0.05 and stamps[-1] - stamps[0] >= 0.5 - 1e-6


def test_default_program_is_the_training_program(processes, ros_node, installed):
    proc = processes.start([str(installed('softfd_identify', 'excitation'))])
    got = []
    ros_node.node.create_subscription(ActuatorCommand, 'actuator_cmd', got.append, STREAM)
    assert ros_node.spin_until(lambda: len(got) >= 20, 30), processes.output(proc)
    u = np.array([m.u for m in got])
    # the demo's reference task: 0.2 + 0.4 sin (circle) + 0.4 sin (common) lies in [-0.6, 1.0]
    assert np.all((u >= -0.6 - 1e-12) & (u <= 1.0 + 1e-12)) and np.ptp(u) > 0.05


def test_bad_program_stops_the_node_with_a_clear_message(installed, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('input: {type: square}')
    result = subprocess.run([str(installed('softfd_identify', 'excitation')), '--ros-args', '-p', f'program:={bad}'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'input.type must be one of' in result.stderr
