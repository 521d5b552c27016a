"""stray_commander: the other node of a ``stray_commander`` fault, on the ROS graph.

A plain rclpy node, as someone trying something on a shared bench would start: while the plant
reports a ``stray_commander`` fault active on rbla/faults, it publishes the fault's ``gear`` on
derailleur/gear (std_msgs/UInt8, latched as the controller publishes it) at the fault's
``rate_hz``.  Its publisher is made when the fault starts and ``ANNOUNCE_S`` passes before the
first message, so the graph shows a second publisher before it sends; the publisher goes when
the fault ends.  Its /diagnostics gives, per fault, how many commands it sent
(``<label> sent``), which ``scenario.checks.commands_refused`` holds the plant's refusals to.

``rbla_hil`` starts it for every scenario with a graph fault.  By hand, beside a running plant
with a fault file::

    stray_commander [--ros-args -r __node:=another_name]
"""

from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from std_msgs.msg import UInt8

from rbla_ros import graph
from rbla_ros.nodes.common import DIAGNOSTICS_QOS, LATCHED_QOS, STATE_QOS, status_item

KIND = 'stray_commander'
#: Between the publisher's creation and its first command [s]: discovery, and the WARN.
ANNOUNCE_S = 0.3


class StrayCommander(Node):
    """See the module docstring."""

    def __init__(self) -> None:
        super().__init__('stray_commander')
        self._diag = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.create_subscription(DiagnosticArray, graph.FAULTS, self._on_faults, STATE_QOS)
        self._active: dict[str, tuple[Publisher, int, float, float]] = {}
        self.sent: dict[str, int] = {}
        self.create_timer(0.002, self._tick)
        self.create_timer(1.0, self._report)

    def _on_faults(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            if values.get('kind') != KIND:
                continue
            label, on = st.name, st.message == 'active'
            self.sent.setdefault(label, 0)
            if on and label not in self._active:
                pub = self.create_publisher(UInt8, graph.GEAR, LATCHED_QOS)
                period = 1.0 / float(values.get('rate_hz', '20'))
                self._active[label] = (pub, int(float(values.get('gear', '0'))), period,
                                       time.monotonic() + ANNOUNCE_S)
                self.get_logger().info(f'{label}: publishing {graph.GEAR} every {period:g} s')
            elif not on and label in self._active:
                self.destroy_publisher(self._active.pop(label)[0])
                self.get_logger().info(f'{label}: stopped after {self.sent[label]} commands')
                self._report()

    def _tick(self) -> None:
        now = time.monotonic()
        for label, (pub, gear, period, due) in list(self._active.items()):
            if now >= due:
                pub.publish(UInt8(data=gear))
                self.sent[label] += 1
                self._active[label] = (pub, gear, period, max(due + period, now))

    def _report(self) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status_item(f'rbla_ros: {self.get_fully_qualified_name()}',
                                  DiagnosticStatus.OK, 'publishing' if self._active else 'idle',
                                  {f'{label} sent': n for label, n in self.sent.items()})]
        self._diag.publish(msg)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``stray_commander``: runs until SIGINT or SIGTERM."""
    rclpy.init(args=sys.argv if argv is None else argv)
    node = StrayCommander()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        if rclpy.ok():
            node._report()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
