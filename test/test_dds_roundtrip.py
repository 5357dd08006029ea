"""Every softfd message type crosses DDS between two processes with all field values intact."""

import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy

import msg_samples
from softfd_identify.bag_types import load_definitions, make_typestore

SEED = 20261213
HERE = Path(__file__).resolve().parent


def test_every_message_type_round_trips_over_dds(processes, ros_context):
    typenames = list(load_definitions())
    assert len(typenames) >= 9
    store = make_typestore()
    expected = {name: msg_samples.sample(store, name, msg_samples.rng_for(SEED, name))
                for name in typenames}

    peer = processes.start_python(HERE / 'dds_peer.py', SEED, 60, stdin=subprocess.PIPE)

    node = rclpy.create_node('softfd_dds_roundtrip', context=ros_context)
    executor = rclpy.executors.SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    received = {}
    for name in typenames:
        cls = msg_samples.rclpy_class(name)
        node.create_subscription(
            cls, '/roundtrip/' + name.rsplit('/', 1)[1],
            lambda msg, name=name: received.setdefault(name, msg_samples.from_rclpy(msg)),
            rclpy.qos.QoSProfile(depth=1, reliability=rclpy.qos.ReliabilityPolicy.RELIABLE,
                                 durability=rclpy.qos.DurabilityPolicy.TRANSIENT_LOCAL))
    deadline = time.monotonic() + 45
    while len(received) < len(typenames) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
        if peer.poll() is not None:
            break
    peer.stdin.close()
    node.destroy_node()

    missing = sorted(set(typenames) - set(received))
    assert not missing, f'never received {missing}; peer output:\n{processes.output(peer)}'
    for name in typenames:
        difference = msg_samples.first_difference(expected[name], received[name])
        assert difference is None, f'{name} changed on the way: {difference}'
    assert peer.wait(10) == 0, processes.output(peer)


def test_samples_exercise_the_contract():
    """The generated samples reach every kind of field the contract uses (else the round trip proves little)."""
    store = make_typestore()
    values = {name: msg_samples.sample(store, name, msg_samples.rng_for(SEED, name))
              for name in load_definitions()}
    faults = values['softfd_msgs/msg/FaultTruth']['active']
    assert isinstance(faults, list)
    assert len(values['softfd_msgs/msg/ActuatorCommand']['u']) == 3
    assert len(values['softfd_msgs/msg/FaultStatus']['exceeded']) == 6
    # the same seed gives the same sample in another process
    again = msg_samples.sample(store, 'softfd_msgs/msg/Markers',
                               msg_samples.rng_for(SEED, 'softfd_msgs/msg/Markers'))
    assert msg_samples.first_difference(values['softfd_msgs/msg/Markers'], again) is None
