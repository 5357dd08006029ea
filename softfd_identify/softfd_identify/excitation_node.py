"""``excitation``: publishes the recurrent training input u(t) on ``actuator_cmd``.

The program is an input-program YAML file (the shared schema,
`softfd_sim.input_program`; default: softfd_sim's
``config/training_program.yaml``, the demo's reference task). u(t) is
evaluated at t = node clock - start (sim time under ``use_sim_time``, so it
follows ``fem_sim``'s /clock) at ``rate`` Hz, each command stamped with its
tick's time. Under sim time a tick the clock jumped over (the node was
descheduled while the simulator stepped) is published too, late but with
its own stamp and value, so the program a simulation receives does not
depend on the machine's load; on the wall clock only the current tick is
(a robot must not get a burst of stale commands). After ``duration`` s (0:
never) it sends one zero command and stops, so the pumps go idle.

With ``wait_for_subscriber`` (default true) the program starts (t = 0) at the
first tick at which ``actuator_cmd`` has a subscriber (the bridge, fem_sim or
a recorder): a program published before anyone listens is lost whole, since
the stream is volatile.
"""

from __future__ import annotations

import sys
from pathlib import Path

from rclpy.duration import Duration
from rclpy.node import Node
from softfd_msgs.msg import ActuatorCommand

from softfd_sim.input_program import InputProgram
from softfd_sim.ros_qos import STREAM
from softfd_sim.ros_spin import run


def default_program() -> str:
    from ament_index_python.packages import get_package_share_directory
    return str(Path(get_package_share_directory('softfd_sim')) / 'config' / 'training_program.yaml')


class ExcitationNode(Node):
    def __init__(self):
        super().__init__('excitation')
        self.declare_parameter('program', '')
        self.declare_parameter('rate', 100.0)
        self.declare_parameter('duration', 0.0)
        self.declare_parameter('wait_for_subscriber', True)
        path = self.get_parameter('program').value or default_program()
        self.program = InputProgram.from_yaml(path)
        rate, self.duration = self.get_parameter('rate').value, self.get_parameter('duration').value
        if not (0 < rate <= 1000):
            raise ValueError(f'parameter rate: must be in (0, 1000] Hz, got {rate}')
        if not self.duration >= 0:
            raise ValueError(f'parameter duration: must be >= 0 s, got {self.duration}')
        self.wait = self.get_parameter('wait_for_subscriber').value
        self.pub = self.create_publisher(ActuatorCommand, 'actuator_cmd', STREAM)
        self.start, self.period, self.tick = None, 1.0 / rate, 0      # the tick published last: start + tick period
        self.published = 0
        self.timer = self.create_timer(self.period, self.on_tick)
        self.get_logger().info(f'{self.program.type} program from {path} at {rate:g} Hz'
                               + (f' for {self.duration:g} s' if self.duration else '')
                               + (', from the first subscriber on actuator_cmd' if self.wait else ''))

    def on_tick(self) -> None:
        now = self.get_clock().now()
        if self.start is None:
            if self.wait and self.pub.get_subscription_count() == 0:
                return
            self.start = now
            self.publish(0)
            return
        due = round((now - self.start).nanoseconds * 1e-9 / self.period)   # the tick nearest now (timers jitter)
        # sim time: every tick the clock passed; the wall clock: the current one only
        first = self.tick + 1 if self.get_clock().ros_time_is_active else max(due, self.tick + 1)
        for k in range(first, due + 1):
            if not self.publish(k):
                return

    def publish(self, k: int) -> bool:
        """Publish tick ``k`` (program time k period, stamped start + k period); False once the program is done."""
        t = k * self.period
        done = self.duration and t >= self.duration - 1e-9
        msg = ActuatorCommand()
        msg.header.stamp = (self.start + Duration(nanoseconds=round(t * 1e9))).to_msg()
        msg.u = [0.0, 0.0, 0.0] if done else self.program(t).tolist()
        self.pub.publish(msg)
        self.tick, self.published = k, self.published + 1
        if done:
            self.get_logger().info(f'program finished after {t:.2f} s; pumps idle')
            self.timer.cancel()
        return not done

    def destroy_node(self):
        self.get_logger().info(f'{self.published} commands published')
        return super().destroy_node()


def main(args=None) -> int:
    return run(ExcitationNode, 'excitation', args)


if __name__ == '__main__':
    sys.exit(main())
