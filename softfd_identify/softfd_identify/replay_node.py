"""``replay``: play a rosbag2 bag back onto its topics with its original timing (there is no ``ros2 bag play`` here).

    replay --ros-args -p bag:=bags/run1 -p rate:=2.0

Messages go out in serialized form, unchanged, when wall time since the start
times ``rate`` reaches their offset in the bag; with ``clock`` (default on),
``/clock`` carries the bag time of each message, so nodes with
``use_sim_time`` follow the recording. ``topics`` (empty: all) selects
topics. Playback starts after ``delay`` s, and with ``wait_for_subscribers``
only once every replayed topic has a subscriber (so nothing is lost to
discovery). A missing or unreadable bag stops the node at start with the reason.
"""

from __future__ import annotations

import sys
import time

from rclpy.node import Node
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock

from softfd_identify.bag_types import message_class
from softfd_sim.ros_qos import CLOCK, STREAM
from softfd_sim.ros_spin import run
from softfd_sim.ros_time import to_stamp


class ReplayNode(Node):
    def __init__(self):
        super().__init__('replay')
        self.declare_parameter('bag', '')
        self.declare_parameter('rate', 1.0)
        self.declare_parameter('clock', True)
        self.declare_parameter('topics', [''])
        self.declare_parameter('delay', 0.0)
        self.declare_parameter('wait_for_subscribers', False)
        path, self.rate = self.get_parameter('bag').value, self.get_parameter('rate').value
        if not path:
            raise ValueError('parameter bag: the bag folder to play is required')
        if not self.rate > 0:
            raise ValueError(f'parameter rate: must be > 0, got {self.rate}')
        wanted = {self.resolve_topic_name(t) for t in self.get_parameter('topics').value if t}
        try:
            self.reader = Reader(path)
            self.reader.open()
        except Exception as exc:          # rosbags raises several error types for bad bags
            raise ValueError(f'cannot read bag {path}: {exc}') from None
        connections = [c for c in self.reader.connections if not wanted or c.topic in wanted]
        self.publishers_by_id = {}
        for c in connections:
            try:
                cls = message_class(c.msgtype)
            except (ImportError, AttributeError):
                self.get_logger().warn(f'{c.topic}: no Python type for {c.msgtype}; skipped')
                continue
            self.publishers_by_id[c.id] = self.create_publisher(cls, c.topic, STREAM)
        self.clock_pub = self.create_publisher(Clock, '/clock', CLOCK) if self.get_parameter('clock').value else None
        self.messages = self.reader.messages(connections=[c for c in connections if c.id in self.publishers_by_id])
        self.pending = next(self.messages, None)
        self.t0_bag = self.pending[1] if self.pending else 0
        self.t0_wall = None                    # set when playback starts
        self._created = time.monotonic()
        self.delay = self.get_parameter('delay').value
        self.wait_for_subscribers = self.get_parameter('wait_for_subscribers').value
        self.sent = 0
        self._finished_at = None
        self.create_timer(0.001, self.on_tick)
        self.get_logger().info(f'playing {path}: {sum(c.msgcount for c in connections)} messages on '
                               f'{len(self.publishers_by_id)} topics at rate {self.rate:g}')

    def _ready(self) -> bool:
        if time.monotonic() - self._created < self.delay:
            return False
        return not self.wait_for_subscribers or all(
            p.get_subscription_count() > 0 for p in self.publishers_by_id.values())

    def on_tick(self) -> None:
        if self.t0_wall is None:
            if not self._ready():
                return
            self.t0_wall = time.monotonic()
        now = self.t0_bag + (time.monotonic() - self.t0_wall) * self.rate * 1e9
        while self.pending is not None and self.pending[1] <= now:
            connection, stamp, raw = self.pending
            if self.clock_pub is not None:
                self.clock_pub.publish(Clock(clock=to_stamp(stamp * 1e-9)))
            self.publishers_by_id[connection.id].publish(bytes(raw))
            self.sent += 1
            self.pending = next(self.messages, None)
        if self.pending is None:               # linger briefly so the last messages are delivered
            if self._finished_at is None:
                self._finished_at = time.monotonic()
                self.get_logger().info(f'done: {self.sent} messages')
            elif time.monotonic() - self._finished_at > 0.5:
                raise SystemExit(0)

    def destroy_node(self):
        self.reader.close()
        return super().destroy_node()


def main(args=None) -> int:
    return run(ReplayNode, 'replay', args)


if __name__ == '__main__':
    sys.exit(main())
