"""``arduino_bridge``: actuator_cmd -> the Arduino that drives the pumps and valves (a thin wrapper of `Link`).

    ros2 run softfd_arduino_bridge arduino_bridge --ros-args --params-file config/arduino_bridge.yaml

Subscribes ``actuator_cmd``; publishes ``actuator_state`` (SOURCE_HARDWARE, from the device's
telemetry) at ``state_rate`` Hz and ``/diagnostics`` at 1 Hz (link up/down, round-trip time, the
device's and the host's error counters, watchdog trips). The serial port lives in `Link`'s own
thread: the executor never waits on serial I/O. The link reconnects with backoff when the device
disappears and re-handshakes; at shutdown a zero command is sent (pumps off) before the port closes.
A command with a non-finite entry is rejected (logged, counted), never sent.
"""

from __future__ import annotations

import math
import sys
import time

import rclpy
import rclpy.executors
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from softfd_msgs.msg import ActuatorCommand, ActuatorState

from softfd_arduino_bridge.link import Link, LinkConfig

# The hardware package depends on no other softfd Python package (it is what runs next to the robot),
# so it states the stream profile of docs/topics.md itself instead of importing softfd_sim.ros_qos.
STREAM = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


class ArduinoBridgeNode(Node):
    def __init__(self):
        super().__init__('arduino_bridge')
        d = LinkConfig()
        params = {name: self.declare_parameter(name, getattr(d, name)).value for name in LinkConfig.__dataclass_fields__}
        self.declare_parameter('state_rate', 20.0)
        state_rate = self.get_parameter('state_rate').value
        if not 0 < state_rate <= 200:
            raise ValueError(f'parameter state_rate: must be in (0, 200] Hz, got {state_rate}')
        self.link = Link(LinkConfig(**params))
        self.rejected = 0
        self.create_subscription(ActuatorCommand, 'actuator_cmd', self.on_command, STREAM)
        self.state_pub = self.create_publisher(ActuatorState, 'actuator_state', STREAM)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', STREAM)
        self.create_timer(1.0 / state_rate, self.publish_state)
        self.create_timer(1.0, self.publish_diagnostics)
        self.link.start()
        self.get_logger().info(f'bridge on {params["port"]} at {params["baud"]} baud')

    def on_command(self, msg: ActuatorCommand) -> None:
        try:
            self.link.set_command(msg.u)
        except ValueError as exc:
            self.rejected += 1
            self.get_logger().warn(f'actuator_cmd rejected: {exc}', throttle_duration_sec=2.0)

    def publish_state(self) -> None:
        s = self.link.status()
        t = s.telemetry
        msg = ActuatorState(source=ActuatorState.SOURCE_HARDWARE, link_ok=s.link_up, pressure_known=False)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.chamber_pressure = [math.nan] * 3
        if t is None or not s.link_up:
            msg.valve_state = [ActuatorState.VALVE_UNKNOWN] * 3
            msg.u_applied = msg.inflate_duty = msg.deflate_duty = [math.nan] * 3
        else:
            msg.u_applied = list(t.u_applied)
            msg.inflate_duty = [max(u, 0.0) for u in t.u_applied]
            msg.deflate_duty = [max(-u, 0.0) for u in t.u_applied]
            msg.valve_state = [ActuatorState.VALVE_OPEN if v else ActuatorState.VALVE_CLOSED for v in t.valves_open]
            msg.watchdog_tripped, msg.watchdog_trips = t.safe, t.watchdog_trips
            msg.rejected_frames = t.crc_errors + t.framing_errors + t.refused
        self.state_pub.publish(msg)

    def publish_diagnostics(self) -> None:
        s = self.link.status()
        status = DiagnosticStatus(name='arduino_bridge: serial link', hardware_id=self.link.config.port)
        if not s.link_up:
            status.level, status.message = DiagnosticStatus.ERROR, f'link down ({s.state}): {s.message}'
        elif s.telemetry is not None and s.telemetry.safe:
            status.level, status.message = DiagnosticStatus.WARN, 'device in the safe state (no session): pumps off'
        else:
            status.level, status.message = DiagnosticStatus.OK, 'link up'
        t = s.telemetry
        values = {'state': s.state, 'firmware': s.firmware, 'rtt_ms': f'{1e3 * s.rtt:.2f}',
                  'connects': s.connects, 'disconnects': s.disconnects, 'sessions': s.sessions, 'nacks': s.nacks,
                  'host_crc_errors': s.host_crc_errors, 'host_framing_errors': s.host_framing_errors,
                  'rejected_commands': self.rejected,
                  'telemetry_age_s': f'{time.monotonic() - s.telemetry_time:.3f}' if t else 'none'}
        if t is not None:
            values.update({'device_watchdog_trips': t.watchdog_trips, 'device_crc_errors': t.crc_errors,
                           'device_framing_errors': t.framing_errors, 'device_refused_frames': t.refused,
                           'device_inflate_limit_trips': t.inflate_limit_trips, 'device_uptime_ms': t.uptime_ms})
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)

    def destroy_node(self):
        self.link.close()                 # sends the final zero command, closes the port
        return super().destroy_node()


def main(args=None) -> int:
    """Bad parameters: exit 2 with the reason; Ctrl-C: a final zero command, exit 0."""
    rclpy.init(args=args)
    try:
        node = ArduinoBridgeNode()
    except ValueError as exc:
        print(f'arduino_bridge: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    except RuntimeError:
        # Ctrl-C shuts the context down from the signal handler; if that lands while the executor
        # builds its wait set, rclpy raises RCLError "the given context is not valid" instead
        # (ros2/rclpy#398, ros2/ros2cli#854): the same stop, unless the context is still fine
        if rclpy.ok():
            raise
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
