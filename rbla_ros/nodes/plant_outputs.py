"""The plant node's publishers, and the messages it fills from the rig's sample rows.

One path for every timing mode: a row (:mod:`rbla_ros.ecu.record`) from the rig's process or
from the in-process runner becomes joint_states, rbla/truth, demand, rbla/energy and
derailleur/engaged as its flags say.  The messages are allocated once and filled in place;
every publish is timed (:class:`~rbla_ros.control.timing.BlockedCalls`).
"""

from __future__ import annotations

import array

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, UInt8

from rbla_ros import graph
from rbla_ros.control import realtime
from rbla_ros.control.timing import BlockedCalls
from rbla_ros.ecu import record as rec
from rbla_ros.model.vehicle import ACCOUNT_LABELS
from rbla_ros.nodes.common import (
    joint_state,
    LATCHED_QOS,
    STATE_QOS,
    status_item,
    step_demand,
)


def stamp(msg: JointState | DiagnosticArray, ns: int) -> None:
    """Set ``msg.header.stamp`` from nanoseconds."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)


class PlantOutputs:
    """The plant's topics; see the module docstring."""

    def __init__(self, node: Node, *, model: str, faults: bool,
                 slow_ns: int, diag_pub: Publisher) -> None:
        names = ([graph.AXLE, graph.SPRING, graph.HANDLE, graph.DERAILLEUR] if model == 'rig'
                 else [graph.AXLE, graph.SPRING, graph.DERAILLEUR])
        self.rig = model == 'rig'
        self.dds = BlockedCalls(slow_ns=slow_ns)
        self.js, self.truth = joint_state(names), joint_state(names)
        self.demand = Float64()
        self.energy = Float64MultiArray()
        self.energy.layout.dim = [MultiArrayDimension(label=','.join(ACCOUNT_LABELS),
                                                      size=len(ACCOUNT_LABELS), stride=1)]
        # A managed node's topics are lifecycle publishers: silent unless the node is active.
        self._create = getattr(node, 'create_lifecycle_publisher', node.create_publisher)
        #: Every publisher made here (a managed node destroys them on cleanup).
        self.publishers: list[Publisher] = []
        pub = self._pub
        self.js_pub = pub(JointState, graph.JOINT_STATES, STATE_QOS)
        self.truth_pub = pub(JointState, graph.TRUTH, STATE_QOS) if faults else None
        self.faults_pub = pub(DiagnosticArray, graph.FAULTS, STATE_QOS) if faults else None
        self.demand_pub = pub(Float64, graph.DEMAND, STATE_QOS)
        self.energy_pub = (pub(Float64MultiArray, graph.ENERGY, STATE_QOS)
                           if model == 'sedan' else None)
        self.engaged_pub = pub(UInt8, graph.ENGAGED, LATCHED_QOS)
        self.diag_pub = diag_pub  # the node's own: it reports in every lifecycle state
        self.published_states = 0

    def _pub(self, kind: type, topic: str, qos: QoSProfile) -> Publisher:
        made: Publisher = self._create(kind, topic, qos)
        self.publishers.append(made)
        return made

    def _fill(self, msg: JointState, ns: int, row: np.ndarray, speed: float, angle: float) -> None:
        r = row  # a float64 row of rbla_ros.ecu.record's layout
        stamp(msg, ns)
        pos, vel, eff = msg.position, msg.velocity, msg.effort
        pos[0], vel[0], eff[0] = r[rec.AXLE_ANGLE], speed, r[rec.AXLE_TORQUE]
        pos[1], vel[1], eff[1] = angle, r[rec.SPRING_SPEED], r[rec.SPRING_TORQUE]
        if self.rig:
            pos[2], vel[2], eff[2] = pos[0], vel[0], r[rec.HANDLE_TORQUE]
        pos[-1], vel[-1] = r[rec.ENGAGED], r[rec.SHIFTING]

    def row(self, ns: int, row: np.ndarray) -> None:
        """Publish what one row is due for."""
        r = row
        flags = int(r[rec.FLAGS])
        call = self.dds.call
        if flags & rec.STATE:
            self._fill(self.js, ns, r, r[rec.AXLE_SPEED], r[rec.SPRING_ANGLE])
            call(self.js_pub.publish, self.js)
            self.published_states += 1
        if flags & rec.TRUTH and self.truth_pub is not None:
            self._fill(self.truth, ns, r, r[rec.TRUE_AXLE_SPEED],
                       r[rec.TRUE_SPRING_ANGLE])
            call(self.truth_pub.publish, self.truth)
        if flags & rec.ACCOUNTS_DUE and self.energy_pub is not None:
            self.energy.data = array.array(
                'd', r[rec.ACCOUNTS:rec.ACCOUNTS + len(ACCOUNT_LABELS)])
            call(self.energy_pub.publish, self.energy)
        if flags & rec.DEMAND_DUE:
            self.demand.data = float(r[rec.DEMAND])
            call(self.demand_pub.publish, self.demand)
        if flags & rec.ENGAGED_CHANGED:
            self.engaged(int(r[rec.ENGAGED]))

    def engaged(self, gear: int) -> None:
        """The engaged gear, latched."""
        self.dds.call(self.engaged_pub.publish, UInt8(data=gear))

    def faults(self, ns: int, report: list[dict[str, object]]) -> None:
        """Every fault's state (rbla/faults), stamped at the edge."""
        if self.faults_pub is None:
            return
        msg = DiagnosticArray()
        stamp(msg, ns)
        for f in report:
            params = f['params']
            assert isinstance(params, dict)
            msg.status.append(status_item(
                str(f['label']), DiagnosticStatus.WARN if f['active'] else DiagnosticStatus.OK,
                'active' if f['active'] else 'inactive', {
                    'kind': f['kind'], 'class': f['class'], 'target': f['target'],
                    'start_s': f'{f["start_s"]:g}', 'end_s': f'{f["end_s"]:g}',
                    'affected': f['affected'], **{k: f'{v:g}' for k, v in params.items()}}))
        self.dds.call(self.faults_pub.publish, msg)

    # -- lock-step ----------------------------------------------------------------------------

    def lockstep(self) -> None:
        """The lock-step topics: /clock (this plant is its source) and rbla/step_demand."""
        self.clock_pub = self._pub(Clock, graph.CLOCK, QoSProfile(depth=10))
        self.clock = Clock()
        self.step_demand_pub = self._pub(JointState, graph.STEP_DEMAND, STATE_QOS)

    def step(self, ns: int, demand: float) -> None:
        """One lock-step's /clock and stamped demand (its state follows as a row)."""
        self.clock.clock.sec, self.clock.clock.nanosec = divmod(ns, 1_000_000_000)
        self.clock_pub.publish(self.clock)
        self.step_demand_pub.publish(step_demand(ns, demand))

    # -- the rig's process --------------------------------------------------------------------

    def relay(self, rows: list[tuple[int, np.ndarray]],
              lines: list[dict[str, object]]) -> dict[str, object] | None:
        """Publish what the rig's process sent; its latest status line, if one came."""
        for ns, row in rows:
            self.row(ns, row)
        latest = None
        for line in lines:
            if line['type'] == 'faults':
                report = line['faults']
                assert isinstance(report, list)
                self.faults(int(line['stamp_ns']), report)  # type: ignore[call-overload]
            else:
                latest = line
        return latest

    def wait_for_acks(self, timeout: Duration) -> None:
        """Until every reader has acknowledged what was published (before the node exits)."""
        for pub in (self.js_pub, self.truth_pub, self.faults_pub, self.diag_pub,
                    self.engaged_pub):
            if pub is not None:
                pub.wait_for_all_acked(timeout)

    def values(self, st: dict[str, object], **node: object) -> dict[str, object]:
        """/diagnostics values: the rig's status, the node's figures, the slow publishes."""
        values = {k: v for k, v in st.items() if k not in ('type', 'final', 'failure')}
        values.update(node, middleware_stalls=self.dds.stalls,
                      middleware_slow_publishes=self.dds.slow_calls,
                      gc_slowed_publishes=self.dds.gc_slowed,
                      middleware_blocked_max_ms=f'{self.dds.worst_ns / 1e6:.1f}',
                      published_states=self.published_states)
        return values

    def summary(self, st: dict[str, object], *, scheduling: str,
                failure: str) -> dict[str, object]:
        """The line the plant logs when it stops (rig_demo and the tests read it)."""
        keys = ('missed_deadlines', 'host_missed_deadlines', 'unscheduled_misses',
                'skipped_steps', 'skip_episodes', 'ring_overflows', 'host_steal_ms')
        return {**{k: st.get(k, 0) for k in keys},
                'period_error_p99_us': st.get('period_error_p99_us', '0.0'),
                'period_error_max_us': st.get('period_error_max_us', '0.0'),
                'spin_margin_us': st.get('spin_margin_us', '0.0'),
                'middleware_stalls': self.dds.stalls,
                'middleware_slow_publishes': self.dds.slow_calls,
                'gc_slowed_publishes': self.dds.gc_slowed,
                'middleware_blocked_max_ms': f'{self.dds.worst_ns / 1e6:.1f}',
                'scheduling': st.get('scheduling', scheduling),
                'gc_pauses': st.get('gc_pauses', realtime.GC.describe()), 'failure': failure}
