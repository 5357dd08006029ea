"""``record``: record topics to a rosbag2 bag (there is no ``ros2 bag`` here).

    record --ros-args -p topics:="[actuator_cmd, end_effector]" -p output:=bags/run1

Subscribes to each topic in serialized (raw) form, once its type is known
from the graph, and writes the CDR bytes unchanged with ``rosbags`` (bag
format 9, mcap by default, or sqlite3), stamped with the receive time on the
node clock (sim time under ``use_sim_time``), as ``ros2 bag record`` does;
the publishers' QoS go into metadata.yaml (offered_qos_profiles), and the
subscription is reliable / transient local only if every publisher offers it.
Types are registered from the softfd .msg files and the Jazzy standard set
(`bag_types.make_typestore`). The bag is closed (metadata.yaml written) on
Ctrl-C or after ``duration`` s; an existing output folder is refused, nothing
is overwritten.
"""

from __future__ import annotations

import sys
from pathlib import Path

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer

from softfd_identify.bag_types import make_typestore, message_class
from softfd_sim.ros_qos import STREAM_DEPTH
from softfd_sim.ros_spin import run

STORAGE = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}


def _bag_time(duration) -> QosTime:
    ns = duration.nanoseconds
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def bag_qos(profile: QoSProfile) -> Qos:
    """A publisher's QoS as the bag's offered_qos_profiles entry (the enum values are rmw's in both)."""
    return Qos(QosHistory(profile.history.value), profile.depth, QosReliability(profile.reliability.value),
               QosDurability(profile.durability.value), _bag_time(profile.deadline), _bag_time(profile.lifespan),
               QosLiveliness(profile.liveliness.value), _bag_time(profile.liveliness_lease_duration),
               profile.avoid_ros_namespace_conventions)


def subscription_qos(offered: list[QoSProfile]) -> QoSProfile:
    """What ``ros2 bag record`` subscribes with: reliable (transient local) only if every publisher offers it."""
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(depth=STREAM_DEPTH, reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class RecordNode(Node):
    def __init__(self):
        super().__init__('record')
        self.declare_parameter('topics', ['actuator_cmd'])
        self.declare_parameter('output', '')
        self.declare_parameter('storage', 'mcap')
        self.declare_parameter('duration', 0.0)
        output, storage = self.get_parameter('output').value, self.get_parameter('storage').value
        if not output:
            raise ValueError('parameter output: the bag folder to create is required')
        if Path(output).exists():
            raise ValueError(f'parameter output: {output} exists; refusing to overwrite a bag')
        if storage not in STORAGE:
            raise ValueError(f'parameter storage: mcap or sqlite3, got {storage!r}')
        self.duration = self.get_parameter('duration').value
        self.topics = [self.resolve_topic_name(t) for t in self.get_parameter('topics').value]
        self.store = make_typestore()
        self.writer = Writer(output, version=9, storage_plugin=STORAGE[storage])
        self.writer.open()
        self.connections, self.counts = {}, {}
        self.start = self.get_clock().now()
        # the wall clock: under use_sim_time a sim-clock timer would not fire before the simulator's first /clock,
        # and the topics' first samples (published from t = 0 on) would be lost while it subscribed
        self.create_timer(0.2, self.discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'recording {", ".join(self.topics)} to {output} ({storage})')

    def discover(self) -> None:
        """Subscribe to the topics whose types have appeared; stop after the duration."""
        if self.duration and (self.get_clock().now() - self.start).nanoseconds * 1e-9 >= self.duration:
            raise SystemExit(0)
        types = dict(self.get_topic_names_and_types())
        for topic in self.topics:
            if topic in self.connections or topic not in types:
                continue
            type_name = types[topic][0]
            if type_name not in self.store.fielddefs:
                self.get_logger().error(f'{topic}: type {type_name} unknown to the bag type store; not recorded',
                                        once=True)
                continue
            offered = [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
            self.connections[topic] = self.writer.add_connection(
                topic, type_name, typestore=self.store, offered_qos_profiles=[bag_qos(q) for q in offered])
            self.counts[topic] = 0
            self.create_subscription(message_class(type_name), topic,
                                     lambda data, topic=topic: self.on_message(topic, data),
                                     subscription_qos(offered), raw=True)
            self.get_logger().info(f'{topic}: {type_name}')

    def on_message(self, topic: str, data: bytes) -> None:
        self.writer.write(self.connections[topic], self.get_clock().now().nanoseconds, data)
        self.counts[topic] += 1

    def destroy_node(self):
        self.writer.close()
        self.get_logger().info('bag closed: ' + ', '.join(f'{t} {n}' for t, n in self.counts.items()))
        return super().destroy_node()


def main(args=None) -> int:
    return run(RecordNode, 'record', args)


if __name__ == '__main__':
    sys.exit(main())
