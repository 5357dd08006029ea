"""The QoS profiles of softfd's topics (docs/topics.md), defined once for every node."""

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

# streams (commands, states, markers, end effector, status, diagnostics): a reliable
# publisher matches reliable and best-effort subscribers (recorders, ros2 topic echo)
STREAM = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# latched (fault alarms, fault truth): a subscriber that joins late gets the recent ones
LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# /clock: only the newest time matters
CLOCK = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
