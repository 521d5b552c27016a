"""Helpers for the bench scripts: environment, pinned processes, /diagnostics, RSS."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
import os
from pathlib import Path
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
os.environ['PYTHONPATH'] = str(ROOT)
from rbla_ros.middleware import environment  # noqa: E402 (needs ROOT on sys.path)

#: The DDS set-up of every process a bench starts: the UDPv4 loopback profile unless chosen.
DDS = environment.prepare()

#: The two DDS set-ups a bench compares side by side: rmw_fastrtps's own shared-memory transport
#: (under LOCALHOST), and the project's default (None: the variable is removed).
DDS_SETUPS: dict[str, dict[str, str | None]] = {
    'shared memory': {environment.RANGE: 'LOCALHOST', environment.PROFILE: None},
    'UDPv4 profile': {environment.RANGE: 'SYSTEM_DEFAULT',
                      environment.PROFILE: str(environment.config_file(environment.PROFILE_NAME))},
}


@contextmanager
def dds_setup(name: str) -> Iterator[None]:
    """Run the block (this process's new participants and the processes it starts) on the
    DDS set-up ``name`` of :data:`DDS_SETUPS`; the environment is restored after."""
    def put(values: dict[str, str | None]) -> None:
        for key, value in values.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value

    wanted = DDS_SETUPS[name]
    saved = {k: os.environ.get(k) for k in wanted}
    try:
        put(wanted)
        yield
    finally:
        put(saved)


def pinned(argv: list[str], cpu: int | None, log: Path) -> subprocess.Popen[bytes]:
    """Start ``argv`` with its CPU affinity set to ``cpu`` (None: any)."""
    def affinity() -> None:
        if cpu is not None:
            os.sched_setaffinity(0, {cpu})
    handle = open(log, 'wb')  # noqa: SIM115 - lives as long as the process
    return subprocess.Popen(argv, stdout=handle, stderr=subprocess.STDOUT, preexec_fn=affinity)


def hog(cpu: int) -> subprocess.Popen[bytes]:
    """A busy loop pinned to ``cpu``: the 'CPU hog on the other core'."""
    return subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                            preexec_fn=lambda: os.sched_setaffinity(0, {cpu}))


def rss_kib(pid: int) -> tuple[int, int]:
    """(VmRSS, VmHWM) of ``pid`` [KiB]; (0, 0) once it is gone."""
    try:
        text = Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return (0, 0)
    fields = dict(line.split(':', 1) for line in text.splitlines() if ':' in line)
    def kib(key: str) -> int:
        return int(fields.get(key, '0 kB').split()[0])
    return kib('VmRSS'), kib('VmHWM')


class DiagnosticsReader:
    """Collects the latest /diagnostics values per status name, in its own rclpy context."""

    def __init__(self, domain: int | None = None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self.context = Context()
        if domain is None:
            rclpy.init(context=self.context)
        else:
            rclpy.init(context=self.context, domain_id=domain)
        self.node = Node('bench_diagnostics', context=self.context)
        self.latest: dict[str, dict[str, str]] = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on, 10)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on(self, msg: object) -> None:
        for st in msg.status:  # type: ignore[attr-defined]
            self.latest[st.name] = {kv.key: kv.value for kv in st.values}

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def find(self, fragment: str) -> dict[str, str]:
        for name, values in self.latest.items():
            if fragment in name:
                return values
        return {}

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    import socket

    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def layout_topics() -> list[str]:
    """Every topic that config/foxglove/rig_layout.json shows, in the layout's order."""
    from rbla_ros.live.layout import layout_topics as of
    from rbla_ros.live.layout import read_layout

    return of(read_layout(ROOT / 'config' / 'foxglove' / 'rig_layout.json'))


def in_own_netns(script: str) -> int | None:
    """Re-run this script in a network namespace of its own (udp_multicast, ROS-ON-PIP.md).

    Returns None inside the namespace (go on), else the re-run's exit status, or 2 with the
    reason printed if no namespace can be made.
    """
    from rbla_ros.apps.processes import netns_command, NETNS_MARK, netns_unavailable

    if os.environ.get(NETNS_MARK) == '1':
        return None
    reason = netns_unavailable()
    if reason:
        print(f'{script}: needs a network namespace for udp_multicast: {reason}')
        return 2
    return subprocess.run(netns_command([sys.executable, *sys.argv]),
                          env=dict(os.environ, **{NETNS_MARK: '1'})).returncode
