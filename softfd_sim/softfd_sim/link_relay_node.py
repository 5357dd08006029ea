"""``link_relay``: forward one topic through a lossy, late link (`softfd_sim.network_link`), issue #18.

    link_relay --ros-args -p input:=mocap/markers -p output:=mocap/markers_wifi \\
        -p type:=softfd_msgs/msg/Markers -p drop_rate:=0.01 -p delay:=0.015 -p jitter:=0.01

Subscribes ``input`` and republishes every message it does not drop on ``output``, ``delay`` ±
``jitter`` s later by the node's clock (sim time under ``use_sim_time``), the bytes unchanged (a
serialized subscription: any message type, nothing parsed). Put it on the receiving host and remap
the consumer's subscription to ``output``: the consumer then sees what a Wi-Fi hop would give it.
Parameters: input, output, type (``package/msg/Name``), drop_rate, delay, jitter (s), keep_order,
seed. Publishes ``/diagnostics`` (1 Hz, wall clock; status named after the node): sent, dropped,
delivered, reordered, in flight.
QoS: the streams' (docs/topics.md) on both sides.
"""

from __future__ import annotations

import importlib
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from softfd_sim.network_link import LinkConfig, LossyLink
from softfd_sim.ros_qos import STREAM
from softfd_sim.ros_spin import run

TICK = 0.001   # s of the node's clock between deliveries


def message_class(name: str):
    """The Python class of a ``package/msg/Name`` type; ValueError naming the type if there is none."""
    parts = name.split('/')
    if len(parts) != 3 or parts[1] != 'msg' or not all(parts):
        raise ValueError(f'parameter type: expected package/msg/Name, got {name!r}')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.msg'), parts[2])
    except (ImportError, AttributeError):
        raise ValueError(f'parameter type: no message type {name!r} in this workspace') from None


class LinkRelayNode(Node):
    def __init__(self):
        super().__init__('link_relay')
        d = LinkConfig()
        for name, value in {'input': '', 'output': '', 'type': '', 'drop_rate': d.drop_rate, 'delay': d.delay,
                            'jitter': d.jitter, 'keep_order': d.keep_order, 'seed': d.seed}.items():
            self.declare_parameter(name, value)
        get = lambda name: self.get_parameter(name).value   # noqa: E731
        if not get('input') or not get('output') or get('input') == get('output'):
            raise ValueError('parameters input and output: two different topic names are needed')
        msg_type = message_class(get('type'))
        self.link = LossyLink(LinkConfig(float(get('drop_rate')), float(get('delay')), float(get('jitter')),
                                         bool(get('keep_order')), int(get('seed'))))
        self.pub = self.create_publisher(msg_type, get('output'), STREAM)
        self.create_subscription(msg_type, get('input'), self.on_message, STREAM, raw=True)
        self.create_timer(TICK, self.deliver)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', STREAM)
        self.create_timer(1.0, self.publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))
        c = self.link.config
        self.get_logger().info(f'{get("input")} -> {get("output")}: drop {c.drop_rate:g}, delay {c.delay * 1e3:g} '
                               f'+- {c.jitter * 1e3:g} ms, {"in order" if c.keep_order else "may reorder"}')

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_message(self, data: bytes) -> None:
        self.link.send(self.now(), data)
        self.deliver()

    def deliver(self) -> None:
        for data in self.link.due(self.now()):
            self.pub.publish(data)

    def publish_diagnostics(self) -> None:
        c = self.link.counters
        status = DiagnosticStatus(name=f'{self.get_name()}: link', hardware_id='network', level=DiagnosticStatus.OK,
                                  message=f'{self.get_parameter("input").value} -> {self.get_parameter("output").value}')
        status.values = [KeyValue(key=k, value=str(v)) for k, v in
                         {'sent': c.sent, 'dropped': c.dropped, 'delivered': c.delivered, 'reordered': c.reordered,
                          'in_flight': self.link.in_flight}.items()]
        self.pub_diag.publish(DiagnosticArray(status=[status]))


def main(args=None) -> int:
    return run(LinkRelayNode, 'link_relay', args)


if __name__ == '__main__':
    sys.exit(main())
