"""A bare echo node: answers every joint_states with its stamp on rbla/step_ack (the baseline).

It does what the controller's lockstep answer does minus the controller: no policy, no demand
pairing, no diagnostics.  Used by bench_latency.py, bench_hil_cpu.py and bench_lockstep.py.
With ``--events`` it spins on rclpy's EventsExecutor (as mode_controller does), else on the
default SingleThreadedExecutor.
"""

from __future__ import annotations

import sys

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from rbla_ros.nodes.common import run, STATE_QOS


class Echo(Node):
    def __init__(self) -> None:
        super().__init__('echo')
        self.events_executor = '--events' in sys.argv
        self._pub = self.create_publisher(Header, 'rbla/step_ack', STATE_QOS)
        self._ack = Header()
        self._ack.frame_id = '1'
        self.create_subscription(JointState, 'joint_states', self._on_state, STATE_QOS)

    def _on_state(self, msg: JointState) -> None:
        self._ack.stamp = msg.header.stamp
        self._pub.publish(self._ack)


if __name__ == '__main__':
    raise SystemExit(run(Echo, [a for a in sys.argv if a != '--events']))
