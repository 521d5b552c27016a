"""Which transports a process's DDS participant really uses, read from the process itself.

Not from the environment: a profile that failed to load, a variable set behind the launcher's
back or an rmw that appends its own transport would all be invisible there.  Two facts of the
running process are read instead:

* its mapped Fast DDS shared-memory files (``/proc/<pid>/maps``): the shared-memory transport
  maps a segment of its own (``/dev/shm/fastrtps_<id>``) and the ports it talks through
  (``fastrtps_port<N>``), and data sharing maps ``fast_datasharing_*``;
* its UDP sockets: the socket inodes of ``/proc/<pid>/fd`` matched against ``/proc/net/udp`` and
  ``/proc/net/udp6``, with the local address each is bound to.

:func:`probe` is cheap enough for a 1 Hz diagnostics timer (a few hundred lines of maps, a
directory listing of fds), never for a per-sample path.
"""

from __future__ import annotations

from dataclasses import dataclass
import ipaddress
import os
from pathlib import Path

#: Substrings of a mapped path that are Fast DDS shared memory.
SHM_MARKS = ('/dev/shm/fastrtps_', '/dev/shm/fast_datasharing')


@dataclass(frozen=True)
class Transports:
    """What one process uses: shared-memory files mapped, and UDP sockets by local address."""

    shm_segments: int
    udp_sockets: tuple[tuple[str, int], ...]  # (local address, port)

    @property
    def shared_memory(self) -> bool:
        """True if a Fast DDS shared-memory file is mapped."""
        return self.shm_segments > 0

    @property
    def non_loopback(self) -> tuple[tuple[str, int], ...]:
        """The UDP sockets bound to anything but a loopback address (the wildcard included)."""
        return tuple(s for s in self.udp_sockets if not ipaddress.ip_address(s[0]).is_loopback)

    def describe(self) -> str:
        """'UDPv4 loopback', 'shared memory + UDPv4 loopback', ... for /diagnostics."""
        parts = []
        if self.shared_memory:
            parts.append('shared memory')
        if self.udp_sockets:
            parts.append('UDP ' + ('loopback' if not self.non_loopback else
                                   'on ' + ', '.join(sorted({a for a, _ in self.non_loopback}))))
        return ' + '.join(parts) or 'none'

    def values(self) -> dict[str, object]:
        """The key/values a node puts on /diagnostics."""
        return {'dds_transports': self.describe(), 'dds_shm_segments': self.shm_segments,
                'dds_udp_sockets': len(self.udp_sockets),
                'dds_udp_non_loopback': ' '.join(f'{a}:{p}' for a, p in self.non_loopback)
                or 'none'}


def _address(hex_address: str) -> tuple[str, int]:
    """'0100007F:1CE4' (or the 32-digit IPv6 form) as ('127.0.0.1', 7396)."""
    host, port = hex_address.split(':')
    raw = bytes.fromhex(host)
    # /proc/net/udp prints each 32-bit word in host (little-endian) order.
    words = b''.join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
    return str(ipaddress.ip_address(words)), int(port, 16)


def udp_table(proc: Path = Path('/proc'), pid: int | str = 'self') -> dict[int, tuple[str, int]]:
    """Socket inode -> local (address, port) of every UDP socket in ``pid``'s network namespace."""
    table: dict[int, tuple[str, int]] = {}
    for name in ('udp', 'udp6'):
        try:
            lines = (proc / str(pid) / 'net' / name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 9:
                table[int(fields[9])] = _address(fields[1])
    return table


def socket_inodes(proc: Path = Path('/proc'), pid: int | str = 'self') -> set[int]:
    """The inodes of the sockets ``pid`` holds open."""
    found: set[int] = set()
    folder = proc / str(pid) / 'fd'
    try:
        names = os.listdir(folder)
    except OSError:
        return found
    for name in names:
        try:
            target = os.readlink(folder / name)
        except OSError:
            continue  # closed meanwhile
        if target.startswith('socket:['):
            found.add(int(target[8:-1]))
    return found


def shm_segments(proc: Path = Path('/proc'), pid: int | str = 'self') -> int:
    """How many distinct Fast DDS shared-memory files ``pid`` has mapped."""
    try:
        text = (proc / str(pid) / 'maps').read_text()
    except OSError:
        return 0
    return len({line.split(None, 5)[-1] for line in text.splitlines()
                if any(mark in line for mark in SHM_MARKS)})


def probe(pid: int | str = 'self', proc: Path = Path('/proc')) -> Transports:
    """What ``pid`` (this process by default) uses now."""
    table = udp_table(proc, pid)
    sockets = sorted(table[i] for i in socket_inodes(proc, pid) if i in table)
    return Transports(shm_segments(proc, pid), tuple(sockets))


class CachedProbe:
    """:func:`probe` of this process at most once per ``max_age_ns``.

    Every node's diagnostics timer asks; the process's participant is shared, so one answer
    serves them all.
    """

    def __init__(self, max_age_ns: int = 1_000_000_000) -> None:
        self.max_age_ns = max_age_ns
        self._at_ns: int | None = None
        self._last = Transports(0, ())

    def get(self, now_ns: int) -> Transports:
        """The last probe, taken again if it is older than ``max_age_ns``."""
        if self._at_ns is None or now_ns - self._at_ns >= self.max_age_ns:
            self._last, self._at_ns = probe(), now_ns
        return self._last


#: The process-wide probe the nodes' /diagnostics read.
PROCESS = CachedProbe()
