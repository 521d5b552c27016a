"""Start rbla_ros nodes as separate OS processes, as ``ros2 run`` would, without launch."""

from __future__ import annotations

from collections.abc import Sequence
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from types import TracebackType

from rbla_ros.middleware import environment
from rbla_ros.middleware.security import enclave, security_enabled

#: Executable name -> module, the same mapping as setup.py's console_scripts.
EXECUTABLES = {
    'plant_emulator': 'rbla_ros.nodes.plant_emulator',
    'mode_controller': 'rbla_ros.nodes.mode_controller',
    'mcap_logger': 'rbla_ros.nodes.mcap_logger',
    'bag_replay': 'rbla_ros.nodes.bag_replay',
    'can_bridge': 'rbla_ros.nodes.can_bridge',
    'can_hop': 'rbla_ros.apps.can_hop',
    'live_view': 'rbla_ros.apps.live_view',
    'stray_commander': 'rbla_ros.apps.stray_commander',
}


def node_command(executable: str, *, params_file: str | None = None,
                 overrides: dict[str, object] | None = None,
                 scratch_dir: Path | None = None) -> list[str]:
    """The argv that runs ``executable`` with this interpreter and ``--ros-args``.

    ``overrides`` go into a second params file, ``<scratch_dir>/<executable>.overrides.yaml``,
    under the node's own name.  A plain ``-p name:=value`` would not do: rcl ranks it with the
    ``/**`` wildcard, below the node-specific section of ``params_file``.  Later params files
    win at equal rank, so the overrides file comes last.  With ``ROS_SECURITY_ENABLE=true`` the
    process runs in its enclave, ``/rbla/<executable>`` (docs/security.md).
    """
    argv = [sys.executable, '-m', EXECUTABLES[executable], '--ros-args']
    if security_enabled(dict(os.environ)):  # SROS 2: each process in its own enclave
        argv += ['--enclave', enclave(executable)]
    if params_file:
        argv += ['--params-file', params_file]
    if overrides:
        import yaml

        folder = scratch_dir if scratch_dir is not None else Path(tempfile.mkdtemp())
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f'{executable}.overrides.yaml'
        path.write_text(yaml.safe_dump({executable: {'ros__parameters': overrides}}),
                        encoding='utf-8')
        argv += ['--params-file', str(path)]
    return argv


def new_bag_path(folder: Path, stem: str) -> Path:
    """A bag directory name in ``folder`` that does not exist yet (bags are never overwritten)."""
    folder.mkdir(parents=True, exist_ok=True)
    stem = stem.replace('.', 'p')
    path, n = folder / stem, 1
    while path.exists():
        path, n = folder / f'{stem}_{n}', n + 1
    return path


def clean_shared_memory() -> str | None:
    """Remove the shared-memory files that Fast DDS participants of dead processes left behind.

    A participant removes its /dev/shm segment and ports when it is destroyed.  A process that
    dies without that (SIGKILL, a crash) leaves them, each with an exclusive-lock file no live
    process holds, and later participants then stumble on them: with a day's 900 such files
    here, 6 of 10 runs of the HIL-over-CAN test saw a stale stream, and 1 of 7 after a clean.  This
    runs Fast DDS's own ``fastdds shm clean``, which removes only the files whose lock is free,
    so it is safe while other nodes run.  Returns its report, or None if the tool is not
    installed (it ships with the pip wheels in ``<venv>/bin``; a ROS install has it on PATH).
    """
    tool = Path(sys.prefix) / 'bin' / 'fastdds'
    found = str(tool) if tool.exists() else shutil.which('fastdds')
    if found is None:
        return None
    done = subprocess.run([found, 'shm', 'clean'], capture_output=True, text=True, timeout=30,
                          check=False)
    return done.stdout.strip()


class NodeProcess:
    """A node in its own process; stdout and stderr go to ``log_path``.

    ``close()`` sends SIGINT, waits, and escalates to SIGKILL after ``timeout_s``; it is
    idempotent.  The exit code is in ``returncode``.  A process that a signal ended (SIGKILL, a
    crash) leaves Fast DDS shared-memory files behind, which ``close()`` then removes
    (:func:`clean_shared_memory`).
    """

    def __init__(self, argv: list[str], *, log_path: Path, env: dict[str, str] | None = None,
                 timeout_s: float = 10.0) -> None:
        self.argv = argv
        self.log_path = log_path
        self.timeout_s = timeout_s
        log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(log_path, 'wb')  # noqa: SIM115 - closed in close()
        full_env = dict(os.environ)
        full_env.update(env or {})
        environment.prepare(full_env)  # DDS on loopback unless the caller chose (docs/running.md)
        self.process = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT,
                                        env=full_env)
        self.started_s = time.monotonic()
        self.returncode: int | None = None
        #: SIGINT has been sent (by :meth:`close_all`): ``close()`` only waits.
        self.signalled = False

    def alive(self) -> bool:
        """True while the process runs."""
        return self.process.poll() is None

    def send(self, sig: signal.Signals) -> None:
        """Deliver ``sig`` if the process still runs."""
        if self.alive():
            self.process.send_signal(sig)

    @staticmethod
    def close_all(procs: Sequence[NodeProcess]) -> None:
        """Stop every one of ``procs`` at once: the signals first, then the waits."""
        for proc in procs:
            if proc.returncode is None and not proc.signalled:
                proc.send(signal.SIGINT)
                proc.signalled = True
        for proc in procs:
            proc.close()

    def close(self, sig: signal.Signals = signal.SIGINT) -> int:
        """Stop the process with ``sig`` (SIGKILL after the timeout); return its exit code."""
        if self.returncode is None:
            if not self.signalled:
                self.send(sig)
            try:
                self.returncode = self.process.wait(self.timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.returncode = self.process.wait()
            self._log.close()
            if self.returncode < 0:
                clean_shared_memory()
        return self.returncode

    def cpu_seconds(self) -> float:
        """User + system CPU time the process and its children have used so far [s].

        The children count too: the wall-time plant's rig runs in a process of its own.  0 once
        the process is gone.
        """
        return process_cpu_seconds(self.process.pid)

    def log(self) -> str:
        """What the process printed so far."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(encoding='utf-8', errors='replace')

    def __enter__(self) -> NodeProcess:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def summaries(log: str) -> dict[str, dict[str, str]]:
    """The ``rbla summary:`` lines the nodes of a process logged when they stopped, by node."""
    found: dict[str, dict[str, str]] = {}
    for line in log.splitlines():
        head, mark, text = line.partition(': rbla summary: ')
        if mark:
            name = head.rsplit('[', 1)[-1].rstrip(']')
            found[name] = dict(item.split('=', 1) for item in text.split('; ') if '=' in item)
    return found


def process_cpu_seconds(pid: int) -> float:
    """User + system CPU of ``pid``, its reaped children and its live ones (recursively) [s]."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return 0.0
    ticks = sum(int(fields[i]) for i in (11, 12, 13, 14))  # utime stime cutime cstime
    children: list[int] = []
    for task in Path(f'/proc/{pid}/task').glob('*/children'):
        try:
            children += [int(c) for c in task.read_text().split()]
        except OSError:
            continue
    return ticks / os.sysconf('SC_CLK_TCK') + sum(process_cpu_seconds(c) for c in children)


#: Set in the environment of a command that ``netns_command`` wraps.
NETNS_MARK = 'RBLA_IN_NETNS'
#: The namespace's CAN link: one end of a veth pair that carries the udp_multicast bus alone.
#: CAN has an interface of its own, as on a rig, so that a CAN outage (the link taken down) is
#: not a DDS outage: DDS stays on ``lo``.
CAN_LINK = 'rblacan0'
#: Bring the CAN link (back) up with the multicast route (taking a link down drops its route).
CAN_LINK_UP = (f'ip link set {CAN_LINK} up && ip link set {CAN_LINK}peer up && '
               f'ip link set {CAN_LINK} multicast on && '
               f'ip route replace 239.0.0.0/8 dev {CAN_LINK}')
#: Inside the new namespace: loopback up for DDS, and the CAN link for udp_multicast.
NETNS_SETUP = (f'ip link set lo up && ip link add {CAN_LINK} type veth peer name {CAN_LINK}peer'
               f' && {CAN_LINK_UP} && exec "$@"')


def netns_command(argv: list[str]) -> list[str]:
    """``argv`` run in a network namespace of its own: ``lo`` for DDS, ``CAN_LINK`` for CAN.

    ROS-ON-PIP.md: CAN between processes (udp_multicast) goes only through a namespace that
    the caller makes, so that no frame reaches the machine's network.  ``unshare -n`` needs
    root (or CAP_SYS_ADMIN); the caller sets ``NETNS_MARK`` in the environment.
    """
    return ['unshare', '-n', 'bash', '-c', NETNS_SETUP, 'bash', *argv]


def netns_unavailable() -> str | None:
    """Why ``netns_command`` cannot work here, or None if it can."""
    try:
        done = subprocess.run(['unshare', '-n', 'true'], capture_output=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired) as err:
        return f'unshare unavailable: {err}'
    if done.returncode:
        return f'unshare -n refused: {done.stderr.decode(errors="replace").strip()}'
    return None


#: The live view's default port (Foxglove's own default).
LIVE_PORT = 8765


def start_live_view(out_dir: Path, port: int = LIVE_PORT, *,
                    env: dict[str, str] | None = None) -> NodeProcess:
    """``live_view`` beside a demo's or a runner's graph, on 127.0.0.1:``port``; says where."""
    out_dir.mkdir(parents=True, exist_ok=True)
    proc = NodeProcess(node_command('live_view', overrides={'port': port},
                                    scratch_dir=out_dir / 'live_view'),
                       log_path=out_dir / 'live_view.log', env=env)
    print(f'live view: ws://127.0.0.1:{port} (Foxglove: Open connection -> Foxglove WebSocket; '
          f'layout config/foxglove/rig_layout.json; log {proc.log_path})', flush=True)
    return proc
