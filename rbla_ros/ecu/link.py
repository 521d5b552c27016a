"""The node's side of the rig's process: start it, feed it commands, collect rows and status.

:class:`EcuLink` creates the two rings (it is their owner, and removes the ones a killed node
left), the notify and status pipes, and starts ``python -m rbla_ros.ecu.process`` with the
same interpreter, writing its set-up as one JSON line on its stdin.  The process's stdout and
stderr are the node's, so its lines land in the node's log.  :meth:`EcuLink.wait` blocks until
the rig wakes it (or the timeout) and returns the rows and status lines that came.
"""

from __future__ import annotations

from collections.abc import Mapping
import json
import os
import select
import subprocess
import sys
import threading
import time

import numpy as np

from rbla_ros.ecu import record as rec
from rbla_ros.ecu.process import GEAR, QUIET, START, STOP
from rbla_ros.ecu.ring import clean_stale, ShmRing
from rbla_ros.params.specs import ParamValue

#: Rows the sample ring holds (4 s at 1 kHz: a node stalled that long loses nothing).
SAMPLE_ROWS = 4096


class EcuLink:
    """The rig's process and the channels to it; see the module docstring."""

    def __init__(self, values: Mapping[str, ParamValue], *, priority: int,
                 cpus: list[int] | None, lock_memory: bool, wall_stamps: bool,
                 cpu_latency_us: int = -1,
                 fail_after_s: float | None = None, in_process: bool = False) -> None:
        """Start the rig's process.

        With ``in_process`` the rig runs in a thread of this process instead: a python-can
        ``virtual`` bus reaches only its own process.
        """
        clean_stale()
        self.samples = ShmRing.create('samples', rec.WIDTH, SAMPLE_ROWS)
        self.commands = ShmRing.create('commands', 2, 256)
        self._notify_r, notify_w = os.pipe()
        self._status_r, status_w = os.pipe()
        self._buffer = b''
        setup = {'values': dict(values), 'samples': self.samples.name,
                 'commands': self.commands.name, 'notify_fd': notify_w, 'status_fd': status_w,
                 'priority': priority, 'cpus': cpus or [], 'lock_memory': lock_memory,
                 'wall_stamps': wall_stamps, 'fail_after_s': fail_after_s,
                 'cpu_latency_us': cpu_latency_us}
        self.final: dict[str, object] | None = None
        self._closed = False
        #: The command ring has one producer: the node's threads take turns through this.
        self._command_lock = threading.Lock()
        self.thread: threading.Thread | None = None
        self.process: subprocess.Popen[bytes] | _ThreadProcess
        if in_process:
            self._start_thread(setup, (notify_w, status_w))
            return
        self.process = subprocess.Popen([sys.executable, '-m', 'rbla_ros.ecu.process'],
                                        stdin=subprocess.PIPE, pass_fds=(notify_w, status_w))
        os.close(notify_w)
        os.close(status_w)
        assert self.process.stdin is not None
        self.process.stdin.write(json.dumps(setup).encode() + b'\n')
        self.process.stdin.flush()

    def _start_thread(self, setup: dict[str, object], fds: tuple[int, int]) -> None:
        from rbla_ros.ecu.process import Ecu

        ecu = Ecu({**setup, 'in_process': True,
                   'rings': (self.samples.other_side(), self.commands.other_side())})
        result: list[int] = []

        def body() -> None:
            try:
                result.append(ecu.run())
            finally:
                for fd in fds:
                    os.close(fd)

        self.thread = threading.Thread(target=body, name='rbla_plant_rt', daemon=True)
        self.process = _ThreadProcess(self.thread, result)
        self.thread.start()

    def _command(self, kind: int, value: int) -> None:
        with self._command_lock:
            if not self._closed:
                self.commands.push(time.monotonic_ns(), [kind, value])

    def gear(self, gear: int) -> None:
        """Command the derailleur."""
        self._command(GEAR, gear)

    def start(self) -> None:
        """The node's readers are there: the rig may leave t = 0 (see ``wait_for_controller``)."""
        self._command(START, 0)

    def quiet(self, inactive: bool) -> None:
        """A lifecycle deactivate (True: idle, nothing out) or activate; see PlantRunner.quiet."""
        self._command(QUIET, int(inactive))

    def wait(self, timeout_s: float) -> tuple[list[tuple[int, np.ndarray]],
                                               list[dict[str, object]]]:
        """The rows and status lines that arrived by ``timeout_s``."""
        ready, _, _ = select.select([self._notify_r, self._status_r], [], [], timeout_s)
        if self._notify_r in ready:
            os.read(self._notify_r, 65536)
        lines: list[dict[str, object]] = []
        if self._status_r in ready:
            chunk = os.read(self._status_r, 1 << 20)
            if not chunk:  # the process closed it: it has exited
                self._status_r_closed()
            self._buffer += chunk
            *complete, self._buffer = self._buffer.split(b'\n')
            for line in complete:
                message = json.loads(line)
                if message.get('final'):
                    self.final = message
                lines.append(message)
        return list(self.samples.drain()), lines

    def _status_r_closed(self) -> None:
        if self.final is None and self.process.poll() is not None:  # gone without a word
            self.final = {'type': 'status', 'final': True,
                          'failure': f'the rig process exited with status '
                                     f'{self.process.returncode} and no report'}

    def alive(self) -> bool:
        """True while the rig's process runs."""
        return self.process.poll() is None

    def request_stop(self) -> None:
        """Ask the rig to stop; its final status line follows (see :meth:`wait`)."""
        if self.alive():
            self._command(STOP, 0)

    def close(self, timeout_s: float = 3.0) -> int:
        """Stop the rig, collect its last status, remove the rings; its exit status.

        Call it once nothing else calls :meth:`wait` (the node joins its relay thread first).
        Idempotent.  The rows still in the ring are dropped: the node is going.
        """
        if self._closed:
            return self.process.returncode
        self.request_stop()
        with self._command_lock:
            self._closed = True
        try:
            self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        while self.final is None:
            _, lines = self.wait(0.1)
            if not lines and self.final is None:
                self._status_r_closed()
        stdin = getattr(self.process, 'stdin', None)
        if stdin is not None:
            stdin.close()
        for fd in (self._notify_r, self._status_r):
            os.close(fd)
        self.samples.close()
        self.commands.close()
        return self.process.returncode


class _ThreadProcess:
    """The few ``subprocess.Popen`` calls :class:`EcuLink` makes, for the rig in a thread."""

    def __init__(self, thread: threading.Thread, result: list[int]) -> None:
        self.thread, self.result, self.stdin = thread, result, None

    @property
    def returncode(self) -> int:
        return self.result[0] if self.result else 1

    def poll(self) -> int | None:
        return None if self.thread.is_alive() else self.returncode

    def wait(self, timeout: float | None = None) -> int:
        self.thread.join(timeout)
        if self.thread.is_alive():
            raise subprocess.TimeoutExpired('rbla_plant_rt', timeout or 0.0)
        return self.returncode

    def kill(self) -> None:
        """A thread cannot be killed; the rig's loop was told to stop."""
