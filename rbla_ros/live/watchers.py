"""The live view's bookkeeping, without ROS: watchers, the bind address, the drops.

The Foxglove server calls back from its own threads, per client and channel; the node's
executor makes and drops the DDS subscriptions.  :class:`Watchers` is what they share: a
topic gets its subscription with its first watcher and loses it with its last, as
foxglove_bridge does, so a topic no client shows costs nothing.  :class:`OutboxDrops` counts
what the server's bounded per-client queue (its outbox, drop-oldest) threw away, as far as
the server's own reports say.
"""

from __future__ import annotations

from collections import defaultdict
import ipaddress
import re
import threading

from rbla_ros.errors import ConfigError


def check_bind(host: str, allow_remote: bool) -> None:
    """Refuse a non-loopback listen address unless ``allow_remote`` asks for one.

    Raises:
        ConfigError: naming ``host``.

    """
    if host == 'localhost' or allow_remote:
        return
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError as err:
        raise ConfigError('host', f'{host!r} is not an IP address ({err})') from err
    if not loopback:
        raise ConfigError('host', f'{host} is not a loopback address: the live view serves '
                          'the rig to whoever connects; set allow_remote true to mean it')


class Watchers:
    """Which client watches which topic (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._by_topic: dict[str, set[int]] = defaultdict(set)
        self._clients: set[int] = set()

    def watch(self, client: int, topic: str) -> bool:
        """``client`` subscribed to ``topic``; True if it is the topic's first watcher."""
        with self._lock:
            self._clients.add(client)
            first = not self._by_topic[topic]
            self._by_topic[topic].add(client)
            return first

    def unwatch(self, client: int, topic: str) -> bool:
        """``client`` left ``topic``; True if no one watches it now."""
        with self._lock:
            watching = self._by_topic.get(topic, set())
            watching.discard(client)
            if not any(client in w for w in self._by_topic.values()):
                self._clients.discard(client)
            return not watching

    def topics(self) -> set[str]:
        """The topics someone watches."""
        with self._lock:
            return {t for t, w in self._by_topic.items() if w}

    def count(self, topic: str) -> int:
        """How many clients watch ``topic``."""
        with self._lock:
            return len(self._by_topic.get(topic, ()))

    @property
    def clients(self) -> int:
        """Clients watching anything."""
        with self._lock:
            return len(self._clients)


#: foxglove-sdk 0.30.3's report of a full outbox, the first one and then the rate-limited
#: ones (logger ``foxglove.websocket.connected_client.send_lossy``).
OUTBOX_FULL = re.compile(r'outbox for client (?P<client>\S+) full'
                         r'(?: \((?P<dropped>\d+) dropped since last warning\))?')


class OutboxDrops:
    """Messages the server's per-client outbox dropped, at least, by client (thread-safe).

    foxglove-sdk 0.30.3 gives no count of its own: it logs the first full outbox of a client
    and, rate-limited, how many it dropped since; its Python API exposes neither.  So each
    report counts as one message, or as the number it names: a lower bound, and a client
    that never appears here never lost one.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.by_client: dict[str, int] = {}

    def parse(self, line: str) -> bool:
        """Count one log line of the server's; whether it was a drop report."""
        found = OUTBOX_FULL.search(line)
        if found is None:
            return False
        dropped = int(found['dropped']) if found['dropped'] else 1
        with self._lock:
            self.by_client[found['client']] = self.by_client.get(found['client'], 0) + dropped
        return True

    @property
    def total(self) -> int:
        """Every drop reported so far (at least this many)."""
        with self._lock:
            return sum(self.by_client.values())

    def describe(self) -> str:
        """``addr n, ...`` or ``none``."""
        with self._lock:
            return ', '.join(f'{c} {n}' for c, n in sorted(self.by_client.items())) or 'none'
