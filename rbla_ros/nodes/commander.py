"""The gear commands a node takes from its commander only: the rclpy shell of the gate.

The plant (wall and follow timing) and the controller-side ``can_bridge`` subscribe
``derailleur/gear`` through :class:`CommandInput`.  Every message is checked by
:class:`rbla_ros.control.commander.CommanderGate` against the topic's publisher endpoints
(read from the graph for each message, about 17 us) and its message info; a refused one never
reaches the node, so the rig holds the last command of its commander.  Discovery runs apart
from the data, so a message can come before the graph names its publisher: while the gate is
undecided, the commands are held in order and decided again every 20 ms, for up to 2 s each
(then refused).  The first refusal, and every change of the gate's level, publishes
/diagnostics at once (``on_change``).

It needs the message info, so the node must spin on rclpy's default executor: this rclpy's
EventsExecutor cannot pass it to a callback (docs/timing.md).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
import time
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt8

from rbla_ros import graph
from rbla_ros.control.commander import CommanderGate, Endpoint, endpoint_node, fully_qualified

#: How long a command waits for the graph to name its publisher before it is refused [s].
UNDECIDED_S = 2.0
#: How often the graph is asked again meanwhile [s].
RETRY_S = 0.02
#: Most commands held meanwhile (the oldest go first).
PENDING = 32

#: derailleur/gear as its readers take it: latched like LATCHED_QOS, but a deep history, so
#: that a flood from another publisher cannot overwrite one of the commander's commands before
#: the callback has seen it (the gate tells writers apart by their unbroken sequence numbers).
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _gid(info: Mapping[str, Any]) -> bytes | None:
    """The publisher's GID from the message info, where this rclpy gives it (rclpy >= 10)."""
    gid = info.get('publisher_gid')
    if gid is None:
        return None
    data = gid.get('data', gid) if isinstance(gid, Mapping) else gid
    return bytes(data)


class CommandInput:
    """``node``'s derailleur/gear subscription, through the gate; see the module docstring."""

    def __init__(self, node: Any, on_command: Callable[[int], None],
                 on_change: Callable[[], None]) -> None:
        """Raises ConfigError naming ``commander`` if it is not a node name."""
        self.node, self.on_command, self.on_change = node, on_command, on_change
        self.gate = CommanderGate('')
        self.configure()
        self.subscription = node.create_subscription(UInt8, graph.GEAR, self._on_message,
                                                     COMMAND_QOS)
        self.topic = self.subscription.topic_name  # as remapped
        self._level = 0
        self._pending: list[tuple[int, int | None, bytes | None, float]] = []
        self._retry: Any = None
        #: Times a command had to wait for the graph to name its publisher.
        self.held = 0

    def configure(self) -> None:
        """A fresh gate for the ``commander`` parameter's value now.

        The value may change while the node is unconfigured.

        Raises:
            ConfigError: naming ``commander`` if it is not a node name.

        """
        name = str(self.node.get_parameter('commander').value)
        self.gate = CommanderGate(fully_qualified(name, self.node.get_namespace()))

    def refresh(self) -> None:
        """Read the topic's publishers from the graph."""
        self.gate.graph([Endpoint(endpoint_node(e.node_name, e.node_namespace),
                                  bytes(e.endpoint_gid))
                         for e in self.node.get_publishers_info_by_topic(self.topic)])

    def _on_message(self, msg: UInt8, info: Mapping[str, Any]) -> None:
        self.refresh()
        self._pending.append((int(msg.data), info.get('publication_sequence_number'),
                              _gid(info), time.monotonic() + UNDECIDED_S))
        del self._pending[:-PENDING]
        self._drain()

    def _drain(self) -> None:
        """Decide the held commands in order; stop at one the graph cannot tell yet."""
        while self._pending:
            gear, seq, gid, until = self._pending[0]
            if self.gate.undecided and time.monotonic() < until:
                if self._retry is None:
                    self.held += 1
                    self._retry = self.node.create_timer(RETRY_S, self._again)
                return
            self._pending.pop(0)
            self._decide(gear, seq, gid)
        if self._retry is not None:
            self.node.destroy_timer(self._retry)
            self._retry = None

    def _again(self) -> None:
        """The retry timer: the held commands, against the graph as it is now."""
        self.refresh()
        self._drain()

    def _decide(self, gear: int, seq: int | None, gid: bytes | None) -> None:
        """Take or refuse one command; /diagnostics at once on a change of level."""
        taken = self.gate.check(seq, gid)
        if taken:
            self.on_command(gear)
        level, _ = self.describe()
        if level != self._level or (not taken and self.gate.refused == 1):
            self._level = level
            self.on_change()

    def describe(self) -> tuple[int, str]:
        """The gate's level and message (see CommanderGate.describe)."""
        return self.gate.describe(self.topic)

    def report(self) -> tuple[int, str, dict[str, object]]:
        """For a /diagnostics tick: the graph read afresh, the level, message and figures."""
        self.refresh()
        level, message = self.describe()
        self._level = level
        return level, message, {**self.gate.values(), 'commands_held_for_the_graph': self.held}


def worse(level: Any, message: str,
          gate: tuple[int, str, dict[str, object]]) -> tuple[Any, str]:
    """A node's own level and message, with the gate's put first where it is as bad or worse.

    A milder gate message goes after the node's own.  The level is an int or rclpy's one-byte
    form, and comes back in the form it was given.
    """
    own = level[0] if isinstance(level, bytes) else int(level)
    g_level, g_message, _ = gate
    if not g_level:
        return level, message
    if g_level < own:
        return level, f'{message}; {g_message}' if message else g_message
    text = g_message + ('' if own == 0 or not message else f'; {message}')
    return (bytes([g_level]) if isinstance(level, bytes) else g_level), text
