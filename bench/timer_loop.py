"""Baseline for bench_loop_period.py: a plain rclpy create_timer loop at 1 kHz.

It records the monotonic time of every callback and, on SIGINT, prints one line:
``p50_us p99_us max_us missed ticks`` of |interval - 1 ms| (missed: intervals over 2 ms).
"""

from __future__ import annotations

import signal
import time

import numpy as np
import rclpy
from rclpy.node import Node

PERIOD_NS = 1_000_000


def main() -> None:
    rclpy.init()
    node = Node('timer_loop_baseline')
    wakes = np.zeros(200_000, dtype=np.int64)
    count = [0]

    def tick() -> None:
        if count[0] < wakes.size:
            wakes[count[0]] = time.monotonic_ns()
            count[0] += 1

    node.create_timer(PERIOD_NS * 1e-9, tick)
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    d = np.diff(wakes[:count[0]])
    err = np.abs(d - PERIOD_NS) * 1e-3
    p50, p99 = np.percentile(err, [50, 99])
    print(f'{p50:.1f} {p99:.1f} {err.max():.1f} {int(np.sum(d > 2 * PERIOD_NS))} {d.size}',
          flush=True)
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
