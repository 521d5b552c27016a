"""The emulated rig as an ECU of its own: a stalled node cannot stall the rig.

The plant node's side blocks 300 ms in one publish, 3 s into the run (RBLA_STALL_PUBLISH, as a
DDS publish stuck in Fast DDS's shared-memory health check would).  The rig runs in its own
process, so its loop misses no deadline and skips no step, and every sample it made reaches
joint_states afterwards from the ring: the stream arrives 300 ms late, but whole.  (Over CAN,
where the rig sends its own frames, the controller does not even see that:
test_can_bridge.test_a_stalled_plant_node_cannot_stall_the_rig_on_the_bus.)
"""

from __future__ import annotations

from pathlib import Path
import time

from conftest import RIG_YAML
import numpy as np

from rbla_ros.apps.processes import node_command, NodeProcess, summaries

MS = 1_000_000


def test_a_stalled_node_loses_no_step_and_no_sample(ros: tuple[object, object],
                                                    tmp_path: Path) -> None:
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from rbla_ros.nodes.common import STATE_QOS

    context, executor = ros
    node = Node('stall_watch', context=context)  # type: ignore[arg-type]
    executor.add_node(node)  # type: ignore[attr-defined]
    got: list[tuple[int, float]] = []
    node.create_subscription(JointState, 'joint_states', lambda m: got.append(
        (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, time.monotonic())),
        STATE_QOS)
    env = {'RBLA_STALL_PUBLISH': '3.0:0.3'}
    with NodeProcess(node_command('mode_controller', params_file=RIG_YAML),
                     log_path=tmp_path / 'controller.log') as ctl, \
            NodeProcess(node_command('plant_emulator', params_file=RIG_YAML, overrides={
                'wait_for_controller': True, 'start_subscribers': 2}, scratch_dir=tmp_path),
                log_path=tmp_path / 'plant.log', env=env) as plant:
        end = time.monotonic() + 40
        while time.monotonic() < end and (not got or got[-1][1] - got[0][1] < 6.0):
            executor.spin_once(timeout_sec=0.01)  # type: ignore[attr-defined]
        ctl.close()
        plant.close()
    summary = summaries(plant.log())['plant_emulator']
    figures = {k: summary.get(k) for k in (
        'middleware_blocked_max_ms', 'middleware_stalls', 'missed_deadlines',
        'host_missed_deadlines', 'skipped_steps', 'ring_overflows', 'host_steal_ms',
        'period_error_max_us')}
    assert float(summary['middleware_blocked_max_ms']) >= 300.0, figures  # it did stall
    # The 300 ms sleep inside the timed call is a blocked publish, not a collection: one
    # middleware stall at least (the plant's own publishes may add some), none put on the GC.
    assert int(summary['middleware_stalls']) >= 1, summary
    assert int(summary['gc_slowed_publishes']) == 0, summary
    # No miss of the rig's own: a miss the host's steal on the loop's CPU explains is named as
    # the host's (host_missed_deadlines), and none may skip a step.
    assert summary['missed_deadlines'] == summary['host_missed_deadlines'], figures
    assert summary['skipped_steps'] == '0', figures
    assert summary['ring_overflows'] == '0', figures
    stamps = np.array([s for s, _ in got])
    arrivals = np.array([a for _, a in got])
    steps = sorted(set(np.diff(stamps).tolist()))
    assert len(stamps) > 1000 and steps == [5 * MS], (len(stamps), steps[:5])  # every sample
    assert np.max(np.diff(arrivals)) >= 0.25  # and the node really was held up
