"""Publishes small messages at a fixed rate for the logger benchmark; prints what it sent.

    python bench/flood_publisher.py TYPE RATE SECONDS TOPICS...

TYPE is ``float64`` or ``joint_state``.  Messages go out in 1 ms batches on an absolute
schedule; the payload carries a sequence number so a receiver can count losses.  It waits for
a subscriber on every topic first and prints ``sent N in S s`` (one line per topic) at the end.
"""

from __future__ import annotations

import sys
import time

import common  # noqa: F401 (environment)
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from rbla_ros.nodes.common import prepare_environment, STATE_QOS


def main() -> int:
    kind, rate, seconds, topics = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), sys.argv[4:]
    prepare_environment()
    rclpy.init()
    node = Node('flood_publisher')
    cls = Float64 if kind == 'float64' else JointState
    pubs = [node.create_publisher(cls, t, STATE_QOS) for t in topics]
    deadline = time.monotonic() + 30
    while any(p.get_subscription_count() == 0 for p in pubs) and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.5)  # the reader side of the match, too
    msg: Float64 | JointState
    if cls is Float64:
        msg = Float64()
    else:
        msg = JointState(name=['axle', 'spring', 'handle'], position=[0.0] * 3,
                         velocity=[0.0] * 3, effort=[0.0] * 3)
    total = int(rate * seconds)
    sent = 0
    start = time.monotonic()
    while sent < total:
        due = int((time.monotonic() - start) * rate) + 1
        while sent < min(due, total):
            if cls is Float64:
                msg.data = float(sent)  # type: ignore[union-attr]
            else:
                msg.position[0] = float(sent)  # type: ignore[union-attr]
            for p in pubs:
                p.publish(msg)
            sent += 1
        time.sleep(0.001)
    took = time.monotonic() - start
    time.sleep(1.0)  # let reliable resends finish before the writer goes away
    for t in topics:
        print(f'{t} sent {sent} in {took:.3f} s', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
