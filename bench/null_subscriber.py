"""The baseline for the logger benchmark: raw subscriptions that take each message and drop it.

    python bench/null_subscriber.py [--drain] [--events] TYPE TOPICS...

Same QoS as mcap_logger's (reliable, keep last 1000), same executor; prints ``TOPIC received
N`` per topic when stopped with SIGINT.  With ``--drain`` each callback also takes what else is
queued, as mcap_logger does, so that the comparison is of the writing alone.  With
``--events`` it spins on rclpy's EventsExecutor, as the project's own monitor
(rbla_ros.apps.monitor) does: bench_hil_cpu's monitor.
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

from rbla_ros.nodes.common import prepare_environment, spin, take_queued


def main() -> int:
    drain, events = '--drain' in sys.argv, '--events' in sys.argv
    args = [a for a in sys.argv[1:] if a not in ('--drain', '--events')]
    kind, topics = args[0], args[1:]
    prepare_environment()
    rclpy.init()
    node = Node('null_subscriber')
    cls = Float64 if kind == 'float64' else JointState
    counts = dict.fromkeys(topics, 0)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)

    subs: dict[str, object] = {}

    def counter(topic: str):  # noqa: ANN202
        def on(data: bytes) -> None:
            counts[topic] += 1
            if drain:
                counts[topic] += sum(1 for _ in take_queued(subs[topic], 255))
        return on

    for t in topics:
        subs[t] = node.create_subscription(cls, t, counter(t), qos, raw=True)
    node.events_executor = events  # type: ignore[attr-defined]  # read by spin()
    try:
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    for t in topics:
        print(f'{t} received {counts[t]}', flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
