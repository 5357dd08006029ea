"""The record node: topics over DDS into a rosbag2 bag that reads back equal."""

import signal
import subprocess

import numpy as np
import yaml
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from softfd_msgs.msg import ActuatorCommand, FaultAlarm

from softfd_sim.ros_qos import LATCHED

from softfd_identify.bag_types import make_typestore
import pytest

pytestmark = pytest.mark.slow          # pytest.ini: node processes or long simulations


def test_records_commands_and_closes_the_bag_on_ctrl_c(processes, ros_node, installed, tmp_path):
    bag = tmp_path / 'run1'
    proc = processes.start([str(installed('softfd_identify', 'record')), '--ros-args',
                            '-p', 'topics:=[actuator_cmd]', '-p', f'output:={bag}'])
    pub = ros_node.node.create_publisher(ActuatorCommand, 'actuator_cmd',
                                         QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    assert ros_node.spin_until(lambda: pub.get_subscription_count() > 0, 30), processes.output(proc)
    sent = [[0.1 * k, -0.05 * k, 0.0] for k in range(20)]
    for u in sent:
        pub.publish(ActuatorCommand(u=u))
        ros_node.spin_for(0.01)
    ros_node.spin_for(0.5)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(20) == 0, processes.output(proc)
    store = make_typestore()
    with Reader(bag) as reader:
        assert [c.msgtype for c in reader.connections] == ['softfd_msgs/msg/ActuatorCommand']
        got = [store.deserialize_cdr(raw, c.msgtype).u.tolist() for c, _, raw in reader.messages()]
    np.testing.assert_allclose(got, sent)
    # metadata.yaml carries the publisher's QoS as ros2 bag record writes it (format 9: names; DDS discovery
    # does not tell history and depth, reported as unknown / 0, as in rosbag2's own bags)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    (topic,) = meta['topics_with_message_count']
    (qos,) = topic['topic_metadata']['offered_qos_profiles']
    assert (qos['reliability'], qos['durability'], qos['history']) == ('reliable', 'volatile', 'unknown')


def test_a_latched_topic_is_recorded_even_if_published_before_the_recorder_started(
        processes, ros_node, installed, tmp_path):
    pub = ros_node.node.create_publisher(FaultAlarm, 'fault_alarm', LATCHED)
    pub.publish(FaultAlarm(alarm_id=7, message='before the recorder'))
    bag = tmp_path / 'alarms'
    proc = processes.start([str(installed('softfd_identify', 'record')), '--ros-args',
                            '-p', 'topics:=[fault_alarm]', '-p', f'output:={bag}'])
    assert ros_node.spin_until(lambda: pub.get_subscription_count() > 0, 30), processes.output(proc)
    ros_node.spin_for(1.0)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(20) == 0, processes.output(proc)
    store = make_typestore()
    with Reader(bag) as reader:
        got = [store.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages()]
    assert [(m.alarm_id, m.message) for m in got] == [(7, 'before the recorder')]


def test_existing_output_is_never_overwritten(installed, tmp_path):
    (tmp_path / 'old').mkdir()
    result = subprocess.run([str(installed('softfd_identify', 'record')), '--ros-args',
                             '-p', f'output:={tmp_path / "old"}'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'refusing to overwrite' in result.stderr
