"""A thread of the emulator that dies is an emulator fault: ERROR on /diagnostics with the
exception, and a non-zero exit, never a silent OK.

The fault is injected with RBLA_FAIL_THREAD=NAME:DELAY_S (rbla_ros.nodes.common), which makes
the thread of that name raise after DELAY_S; the observer is a plain rclpy subscriber.
"""

from __future__ import annotations

from pathlib import Path

from conftest import ROOT, spin_until
import pytest

from rbla_ros.apps.processes import node_command, NodeProcess

RIG_YAML = str(ROOT / 'config' / 'rig.yaml')
#: When the thread dies.  The test must see the node report before that, so this must outlast
#: discovery: Fast DDS announces a new participant 5 times 0.1 s apart, then every 3 s, so an
#: observer that misses the first announcements matches it up to 3 s later (seen once in CI
#: with 1.0 s: only the ERROR arrived).
FAIL_AFTER_S = 4.0


@pytest.mark.parametrize(('executable', 'thread', 'params', 'overrides'), [
    ('plant_emulator', 'rbla_plant_rt', RIG_YAML, {'diagnostics_period_s': 0.2}),
    ('can_bridge', 'can_rx', None, {'interface': 'virtual', 'channel': 'fault_test',
                                    'diagnostics_period_s': 0.2}),
])
def test_a_dying_thread_reports_error_and_exits_non_zero(
        executable: str, thread: str, params: str | None, overrides: dict[str, object],
        ros: tuple[object, object], tmp_path: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.node import Node

    context, executor = ros
    node = Node('fault_watch', context=context)  # type: ignore[arg-type]
    executor.add_node(node)  # type: ignore[attr-defined]
    seen: list[tuple[bytes, str]] = []
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: seen.extend(
        (s.level, s.message) for s in m.status if executable in s.name), 10)
    proc = NodeProcess(node_command(executable, params_file=params, overrides=overrides,
                                    scratch_dir=tmp_path), log_path=tmp_path / 'node.log',
                       env={'RBLA_FAIL_THREAD': f'{thread}:{FAIL_AFTER_S}'})
    try:
        # The bridge alone on its bus is already in ERROR (nothing received): the test waits
        # for the ERROR that names the thread.
        assert spin_until(executor, lambda: any(
            level == DiagnosticStatus.ERROR and 'died' in m for level, m in seen), 20), \
            (seen, proc.log())
        error = next(m for level, m in seen if level == DiagnosticStatus.ERROR and 'died' in m)
        assert f'thread {thread} died: InjectedFaultError' in error
        assert len(seen) > 1  # it reported before the fault: it was running
        proc.process.wait(20)
    finally:
        code = proc.close()
    assert code == 1, proc.log()
    assert 'Traceback' in proc.log()
