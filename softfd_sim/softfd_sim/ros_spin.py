"""Run a softfd node as an executable: init, build, spin, and a clean exit code.

A node whose constructor rejects its parameters (ValueError, FileNotFoundError)
is reported on stderr with the reason and the process exits with code 2;
Ctrl-C and an external shutdown end it with code 0 (also when the shutdown
races the executor, see `run`); a node that is done raises SystemExit(code)
from a callback and the process exits with that code (the node is destroyed
first, so it can close its files).
"""

from __future__ import annotations

import sys

import rclpy
import rclpy.executors


def run(node_class, name: str, args=None) -> int:
    rclpy.init(args=args)
    try:
        node = node_class()
    except (ValueError, FileNotFoundError) as exc:
        print(f'{name}: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    code = 0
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
    except SystemExit as done:
        code = int(done.code or 0)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return code
