"""Publisher half of the DDS round trip (test_dds_roundtrip.py), run as its own process.

Publishes one sample of every softfd message type, each on ``/roundtrip/<Name>``
with a reliable, transient_local QoS (so a subscriber that joins later still
gets it), then keeps serving until its standard input closes or a timeout.

usage: dds_peer.py SEED TIMEOUT_S
"""

import select
import sys
import time

import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

import msg_samples
from softfd_identify.bag_types import load_definitions, make_typestore

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def main():
    seed, timeout = int(sys.argv[1]), float(sys.argv[2])
    store = make_typestore()
    rclpy.init()
    node = rclpy.create_node('softfd_dds_peer')
    publishers = []
    for typename in load_definitions():
        values = msg_samples.sample(store, typename, msg_samples.rng_for(seed, typename))
        msg = msg_samples.to_rclpy(typename, values)
        pub = node.create_publisher(type(msg), '/roundtrip/' + typename.rsplit('/', 1)[1], LATCHED)
        pub.publish(msg)
        publishers.append(pub)
    print('PUBLISHED', len(publishers), flush=True)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
        if select.select([sys.stdin], [], [], 0)[0] and not sys.stdin.read(1):
            break
    node.destroy_node()
    rclpy.shutdown()


if __name__ == '__main__':
    main()
