"""Snapshot recording: an injected fault makes the controller say ERROR, and the logger writes
the seconds before and after it to a bag that rosbags and mcap_ros2 both read.

The rig runs on wall time; its strap snaps at 3 s of model time.  The logger keeps 1.5 s before
a trigger and writes 1.0 s after it.  Its ~/pause, ~/resume and ~/snapshot services, and the
controller's ~/clear_faults, are called by a plain std_srvs client.
"""

from __future__ import annotations

from pathlib import Path
import re

from conftest import RIG_YAML, spin_until
import pytest

from rbla_ros.apps.processes import node_command, NodeProcess

BEFORE_S, AFTER_S = 1.5, 1.0


def call(node: object, executor: object, name: str) -> tuple[bool, str]:
    from std_srvs.srv import Trigger

    client = node.create_client(Trigger, name)  # type: ignore[attr-defined]
    assert spin_until(executor, client.service_is_ready, 10), name
    future = client.call_async(Trigger.Request())
    assert spin_until(executor, future.done, 10), name
    result = future.result()
    node.destroy_client(client)  # type: ignore[attr-defined]
    return bool(result.success), str(result.message)


def _logged_at(log: str, fragment: str) -> float:
    """The ROS log time [s] of the first line that holds ``fragment``."""
    line = next(ln for ln in log.splitlines() if fragment in ln)
    found = re.search(r'\[(\d+\.\d+)\]', line)
    assert found is not None, line
    return float(found.group(1))


def test_a_fault_triggers_a_snapshot_of_the_seconds_around_it(
        tmp_path: Path, ros: tuple[object, object]) -> None:
    from rclpy.node import Node

    context, executor = ros
    faults = tmp_path / 'faults.yaml'
    faults.write_text('faults:\n  - {kind: strap_break, start_s: 3.0}\n', encoding='utf-8')
    out = tmp_path / 'snaps'
    logger = NodeProcess(node_command('mcap_logger', overrides={
        'output': str(out), 'topics': ['joint_states', '/diagnostics', 'rbla/truth'],
        'snapshot_mode': True, 'snapshot_before_s': BEFORE_S, 'snapshot_after_s': AFTER_S},
        scratch_dir=tmp_path / 'logger'), log_path=tmp_path / 'logger.log')
    controller = NodeProcess(node_command('mode_controller', params_file=RIG_YAML,
                                          scratch_dir=tmp_path / 'controller'),
                             log_path=tmp_path / 'controller.log')
    plant = NodeProcess(node_command('plant_emulator', params_file=RIG_YAML, overrides={
        'fault_file': str(faults), 'run_for_s': 6.0, 'exit_when_finished': True,
        'wait_for_controller': True, 'start_subscribers': 2}, scratch_dir=tmp_path / 'plant'),
        log_path=tmp_path / 'plant.log')
    node = Node('snapshot_client', context=context)  # type: ignore[arg-type]
    executor.add_node(node)  # type: ignore[attr-defined]
    try:
        assert spin_until(executor, lambda: not plant.alive(), 60), plant.log()
        assert call(node, executor, '/mcap_logger/pause') == (True, 'paused')
        assert call(node, executor, '/mcap_logger/pause')[0] is False
        assert call(node, executor, '/mcap_logger/resume') == (True, 'recording')
        ok, path = call(node, executor, '/mcap_logger/snapshot')
        assert ok and path.endswith('snapshot_001'), path
        # The broken strap latched in the controller; an operator clears it by service.
        ok, message = call(node, executor, '/mode_controller/clear_faults')
        assert ok and 'spring broken' in message, message
        spin_until(executor, lambda: False, AFTER_S + 0.5)
    finally:
        executor.remove_node(node)  # type: ignore[attr-defined]
        node.destroy_node()
        controller.close()
        plant.close()
        assert logger.close() == 0, logger.log()
    assert 'snapshot to' in logger.log() and 'spring broken' in logger.log(), logger.log()
    # The plant starts on 2 joint_states readers: they must be the controller and the logger
    # (a reader left in this process by an earlier test would start it before the logger
    # listens, and the window's first second would be missing).
    listening = _logged_at(logger.log(), 'recording /joint_states')
    assert listening <= _logged_at(plant.log(), 'starting:'), logger.log() + plant.log()
    first = next(line for line in logger.log().splitlines() if 'snapshot_000/ at' in line)
    trigger = float(first.split(' at ', 1)[1].split(' s ', 1)[0])

    from rosbags.highlevel import AnyReader

    snap = out / 'snapshot_000'
    times, stamps, detected = [], [], None
    with AnyReader([snap]) as reader:
        for conn, t, raw in reader.messages():
            if conn.topic == '/joint_states':
                times.append(t * 1e-9)
                stamp = reader.deserialize(raw, conn.msgtype).header.stamp
                stamps.append(stamp.sec + stamp.nanosec * 1e-9)
            elif conn.topic == '/diagnostics' and detected is None:
                for st in reader.deserialize(raw, conn.msgtype).status:
                    values = {kv.key: kv.value for kv in st.values}
                    if st.level == 2 and values.get('detected_at_s', 'none') != 'none':
                        detected = float(values['detected_at_s'])
    assert detected is not None and times
    # The trigger is the controller's ERROR arriving at the logger, after the detection.
    assert detected <= trigger <= detected + 1.0
    # The window is [trigger - 1.5 s, trigger + 1.0 s] of log time.  Log time is when the
    # logger received a sample, its stamp when the rig took it, on the same wall clock, so each
    # sample's delay is log time - stamp.  At the start: the sample before the first kept one
    # was received before the cut (l_p < cut) and taken one period earlier, so the first kept
    # one came at most one period plus its own delay after the cut.  At the end: the sample
    # after the last kept one came after the cut, one period later, with a delay no larger than
    # the window's largest (taken as its bound), so the last kept one came at most one period
    # plus that delay before the cut.
    period = 0.005
    delays = [t - s for t, s in zip(times, stamps, strict=True)]
    start, end = trigger - BEFORE_S, trigger + AFTER_S
    assert start <= min(times) <= start + period + delays[0], (min(times), delays[0])
    assert end - period - max(delays) <= max(times) <= end, (max(times), max(delays))
    # Nothing in the window is lost.  The plant's stamps step 5 ms (a late arrival moves a
    # sample's log time, never its stamp), on its 5 ms grid, except where the rig itself
    # skipped steps: a stall of its own timing thread, which it reports with the stamp of the
    # last step before each skip (skip_episodes).  Each gap in the window must be one of those
    # skips, at its place, and no longer than it: 5 model steps (1 kHz) to a sample (200 Hz).
    summary = re.search(r'skip_episodes=([^;]*)', plant.log())
    assert summary is not None, plant.log()
    from rbla_ros.ecu.wall import parse_skips

    skips = parse_skips(summary.group(1))
    missing = 0
    for a, b in zip(stamps, stamps[1:], strict=False):
        samples = round((b - a) / period)
        assert samples >= 1 and abs(b - a - samples * period) < period / 2, (a, b)
        if samples > 1:
            steps = [n for stamp, n in skips if abs(stamp - a) < period / 2]
            assert steps and 5 * (samples - 1) <= steps[0], (a, b, skips)
        missing += samples - 1
    # 200 Hz joint_states: the 2.5 s window holds about 500 samples, less those skipped.
    assert len(times) == pytest.approx(200 * (BEFORE_S + AFTER_S) - missing, rel=0.05)

    from mcap_ros2.reader import read_ros2_messages

    count = sum(1 for m in read_ros2_messages(str(snap / 'snapshot_000_0.mcap'))
                if m.channel.topic == '/joint_states')
    assert count == len(times)
