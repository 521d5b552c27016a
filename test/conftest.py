"""Test-wide ROS settings: localhost-only discovery, a per-run domain, the source tree first."""

from __future__ import annotations

from collections.abc import Callable, Iterator
import os
from pathlib import Path
import sys
import time
from typing import NoReturn

import pytest

ROOT = Path(__file__).resolve().parents[1]
RIG_YAML = str(ROOT / 'config' / 'rig.yaml')

os.environ['PYTHONPATH'] = os.pathsep.join(
    [str(ROOT)] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p])
sys.path.insert(0, str(ROOT))

# Every ROS process of the suite (this one and the nodes it starts) stays on loopback, on the
# UDPv4 loopback profile unless the caller chose otherwise (RBLA_TEST_DISCOVERY_RANGE=LOCALHOST
# runs it on Fast DDS's shared memory), and in a domain of its own, so that parallel runs on one
# machine do not cross-talk.
if os.environ.get('RBLA_TEST_DISCOVERY_RANGE'):
    for _name in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'ROS_LOCALHOST_ONLY'):
        os.environ.pop(_name, None)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = os.environ['RBLA_TEST_DISCOVERY_RANGE']
from rbla_ros.middleware import environment  # noqa: E402 (needs the source tree on sys.path)

DDS = environment.prepare()
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))



def pytest_sessionstart(session: pytest.Session) -> None:
    """Start without the Fast DDS shared-memory files that earlier, killed processes left."""
    from rbla_ros.apps.processes import clean_shared_memory

    clean_shared_memory()


#: Under ``CI=true`` a bus-level CAN test that cannot run fails the run instead of skipping,
#: unless this variable names its kind (comma-separated: ``netns``, ``vcan0``).  A green CI run
#: then never hides CAN tests that did not run.
ALLOW_CAN_SKIP = 'RBLA_ALLOW_CAN_SKIP'


def skip_bus_test(kind: str, reason: str) -> NoReturn:
    """Skip a bus-level CAN test of ``kind`` for ``reason``; under CI=true, fail unless allowed."""
    allowed = {k.strip() for k in os.environ.get(ALLOW_CAN_SKIP, '').split(',') if k.strip()}
    if os.environ.get('CI') == 'true' and kind not in allowed:
        pytest.fail(f'{reason}; under CI=true a bus-level CAN test may not skip '
                    f'(set {ALLOW_CAN_SKIP}={kind} to allow it)')
    pytest.skip(reason)


@pytest.fixture()
def ros() -> Iterator[object]:
    """A fresh rclpy context with an executor: ``(context, executor)``."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        yield context, executor
    finally:
        executor.shutdown()
        rclpy.try_shutdown(context=context)


def status_messages(node: object, fragment: str = 'plant_emulator') -> list[str]:
    """Subscribe ``node`` to /diagnostics; the returned list fills with the messages of the
    statuses whose name contains ``fragment``."""
    from diagnostic_msgs.msg import DiagnosticArray

    messages: list[str] = []
    node.create_subscription(  # type: ignore[attr-defined]
        DiagnosticArray, '/diagnostics',
        lambda m: messages.extend(s.message for s in m.status if fragment in s.name), 10)
    return messages


def spin_until(executor: object, predicate: Callable[[], bool], timeout_s: float) -> bool:
    """Spin ``executor`` until ``predicate()`` or the timeout; return the predicate's value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.01)  # type: ignore[attr-defined]
    return predicate()
