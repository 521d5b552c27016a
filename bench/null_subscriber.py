"""The baseline for the logger benchmark: raw subscriptions that take each message and drop it.

    python bench/null_subscriber.py [--drain] TYPE TOPICS...

Same QoS as mcap_logger's (reliable, keep last 1000), same executor; prints ``TOPIC received
N`` per topic when stopped with SIGINT.  With ``--drain`` each callback also takes what else is
queued, as mcap_logger does, so that the comparison is of the writing alone.
"""

from __future__ import annotations

import sys

import common  # noqa: F401 (environment)
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from rbla_ros.nodes.common import prepare_environment


def main() -> int:
    drain = sys.argv[1] == '--drain'
    args = sys.argv[2:] if drain else sys.argv[1:]
    kind, topics = args[0], args[1:]
    prepare_environment()
    rclpy.init()
    node = Node('null_subscriber')
    cls = Float64 if kind == 'float64' else JointState
    counts = dict.fromkeys(topics, 0)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)

    subs: dict[str, object] = {}

    def counter(topic: str):  # noqa: ANN202
        def on(data: bytes, info: dict[str, int]) -> None:
            counts[topic] += 1
            if drain:
                sub = subs[topic]
                for _ in range(255):
                    with sub.handle:  # type: ignore[attr-defined]
                        if sub.handle.take_message(cls, True) is None:  # type: ignore
                            break
                    counts[topic] += 1
        return on

    for t in topics:
        subs[t] = node.create_subscription(cls, t, counter(t), qos, raw=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    for t in topics:
        print(f'{t} received {counts[t]}', flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
