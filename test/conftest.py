"""Test-wide ROS settings: localhost-only discovery, a per-run domain, the source tree first."""

from __future__ import annotations

from collections.abc import Callable, Iterator
import os
from pathlib import Path
import sys
import tempfile
import time
from typing import Any, NoReturn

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

#: How much of a failure's reason is printed where it happens [characters].
FAILURE_LINE = 600


def pytest_sessionstart(session: pytest.Session) -> None:
    """Start without the Fast DDS shared-memory files that earlier, killed processes left."""
    from rbla_ros.apps.processes import clean_shared_memory

    clean_shared_memory()


@pytest.hookimpl(trylast=True)
def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    """A failure's reason on one line where it happens, among the progress dots.

    A CI log that keeps only the head and the tail of a long run then still says why each test
    failed, whatever the tracebacks between push out.
    """
    if not report.failed:
        return
    crash = getattr(report.longrepr, 'reprcrash', None)
    reason = ' '.join(str(crash.message if crash is not None else report.longrepr).split())
    where = f'{report.nodeid} ({report.when})'
    sys.stdout.write(f'\nFAILED {where}: {reason[:FAILURE_LINE]}\n')
    sys.stdout.flush()


class Background:
    """Runs started when the session starts, so that they overlap the core tests.

    Each is a lock-step run or a check (mypy) that does not depend on the clock, so the load of
    the tests beside it cannot change its outcome; each lock-step run is in ROS domains of its
    own (the suite's domain + 50 and on).
    The first test under test/nodes waits until all of them have ended, so that none of them
    loads a test that runs against the clock.  A fixture takes a run's result with
    :meth:`result`, which runs it in place if nobody collected a test for it at the start.
    """

    #: name -> (the fixture that consumes it, the Python arguments, domain offset)
    RUNS: dict[str, tuple[str, list[str], int]] = {}
    started: dict[str, tuple[Any, Path]] = {}
    root = Path(tempfile.mkdtemp(prefix='rbla_background_'))

    @classmethod
    def add(cls, name: str, fixture: str, args: list[str], domain_offset: int) -> None:
        """Declare run ``name``: ``python ARGS`` (``{out}`` in them is where it writes)."""
        cls.RUNS[name] = (fixture, args, domain_offset)

    @classmethod
    def _command(cls, name: str, out: Path) -> tuple[list[str], dict[str, str]]:
        """Run ``name``'s argv writing to ``out``, and its environment (its ROS domain)."""
        _, args, offset = cls.RUNS[name]
        domain = (int(os.environ['ROS_DOMAIN_ID']) + offset) % 100
        return ([sys.executable, *(a.format(out=out) for a in args)],
                dict(os.environ, ROS_DOMAIN_ID=str(domain)))

    @classmethod
    def start(cls, wanted: set[str]) -> None:
        import subprocess

        for name, (fixture, _, _) in cls.RUNS.items():
            if fixture not in wanted or name in cls.started:
                continue
            out = cls.root / name
            out.mkdir(parents=True)
            argv, env = cls._command(name, out / 'run')
            log = open(out / 'output.txt', 'w', encoding='utf-8')  # noqa: SIM115 (kept open)
            proc = subprocess.Popen(argv, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                                    text=True, env=env)
            cls.started[name] = (proc, out)

    @classmethod
    def wait_all(cls) -> None:
        for proc, _ in cls.started.values():
            proc.wait(timeout=900)

    @classmethod
    def result(cls, name: str, folder: Path) -> tuple[int, str, Path]:
        """The run's exit status, output and where it wrote: the background run's, once it has
        ended, or, if it was not started, the same run here, writing under ``folder``."""
        import subprocess

        if name in cls.started:
            proc, out = cls.started[name]
            code = proc.wait(timeout=900)
            return code, (out / 'output.txt').read_text(encoding='utf-8'), out / 'run'
        argv, env = cls._command(name, folder / 'run')
        done = subprocess.run(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, env=env, timeout=900)
        return done.returncode, done.stdout, folder / 'run'


def pytest_collection_finish(session: pytest.Session) -> None:
    """Start the background runs that a collected test will read."""
    wanted = {f for item in session.items for f in getattr(item, 'fixturenames', ())}
    Background.start(wanted)


def pytest_unconfigure(config: pytest.Config) -> None:
    """No background run outlives the session (an interrupted one, say)."""
    del config
    for proc, _ in Background.started.values():
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=60)


def pytest_runtest_setup(item: pytest.Item) -> None:
    """Before the first test that runs nodes, the background runs have ended."""
    if Background.started and (ROOT / 'test' / 'nodes') in Path(str(item.path)).parents:
        Background.wait_all()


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
    """A fresh rclpy context with an executor: ``(context, executor)``.

    At the end every node made in the context is destroyed, whether the test did or not.  A
    context's shutdown alone leaves its nodes' DDS endpoints alive as long as the node objects
    are: a reader the test forgot would count as a joint_states reader of every later plant
    in this process (a plant told to wait for 2 readers then starts before its logger listens),
    and would receive every later stream.
    """
    import gc

    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        yield context, executor
    finally:
        for node in executor.get_nodes():
            executor.remove_node(node)
        for obj in gc.get_objects():
            if isinstance(obj, Node) and obj.context is context:
                obj.destroy_node()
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
