"""One commander: whose gear commands the rig takes, on DDS and on the bus (pure).

Two pieces, one idea: a command is taken only from the sender the rig is configured for, and
a command that cannot be told apart from another sender's is not taken at all.

* :class:`Sequences` tells one sender's numbered messages from another's by their sequence
  numbers alone: a sender's numbers only move forward, by one, or by a few over lost messages,
  or repeat (a duplicate).  A number that continues neither its last one nor a second sequence
  starts that second sequence.  Once the sender's own sequence has gone on after the second one
  appeared, and the second one has gone on after that, two senders are at work at once (no
  loss or duplicate makes that pattern).  The bus uses it on the E2E counters of GearCommand
  (modulo 16, docs/can.md "One commander on the bus"), DDS on the writers' publication
  sequence numbers.
* :class:`CommanderGate` is the DDS side.  It binds to the commander's publisher endpoint on
  the topic (the graph's ``get_publishers_info_by_topic``, named by the node's fully qualified
  name) and takes a message only from that endpoint.  With rclpy's ``publisher_gid`` in the
  message info (rclpy 10, ROS Kilted and later) the check is exact.  Jazzy's rclpy gives only
  the publication sequence number, so then: while the bound endpoint is the topic's only
  publisher, every message is its own (and its numbers are learned); while another publisher
  is there, a message is taken only if it continues the commander's numbers and no other
  sequence's; so a commander first heard while another publisher is there is not taken until
  that one leaves (docs/security.md "One commander on DDS").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import re

from rbla_ros.errors import ConfigError

OWN, REPEAT, OTHER, AMBIGUOUS = 'own', 'repeat', 'other', 'ambiguous'
#: The node name rmw gives an endpoint whose participant has not yet said its nodes' names.
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
_NAME = re.compile(r'^/?([A-Za-z_][A-Za-z0-9_]*)(/[A-Za-z_][A-Za-z0-9_]*)*$')


def fully_qualified(name: str, namespace: str) -> str:
    """``name`` (a node name, relative or absolute) as a fully qualified node name.

    Raises:
        ConfigError: naming ``commander`` if it is not a valid node name.

    """
    if not _NAME.match(name):
        raise ConfigError('commander', f'{name!r} is not a node name (letters, digits, _ and /, '
                                       'e.g. /mode_controller)')
    return name if name.startswith('/') else _join(namespace, name)


def endpoint_node(name: str, namespace: str) -> str:
    """The fully qualified name of an endpoint's node, as the graph gives the two parts."""
    if name == UNKNOWN_NODE:
        return 'an unnamed node (its participant has not announced its nodes yet)'
    return _join(namespace, name)


def _join(namespace: str, name: str) -> str:
    return namespace.rstrip('/') + '/' + name


class Sequences:
    """Whose numbered stream a message continues; see the module docstring.

    ``modulo`` is the counter's range (16 for an E2E profile 2 counter, None for unbounded
    numbers), ``max_step`` the largest forward step that still counts as the sender's own (1
    plus the lost messages tolerated), ``now_s`` the caller's clock.

    With ``repeats``, the sender's last number again is a duplicate of its own (a CAN frame
    received twice); without, it is another sender's (a DDS writer never repeats a number).

    With ``resync``, a second sequence that goes on twice with none of the sender's own
    numbers between is the sender itself after a jump (a restart, or more lost messages than
    tolerated), as long as no two senders were seen at once and the sender's own sequence has
    been silent for ``resync_after_s``: a sender that lost frames is silent over them, one
    beside a second sender is not.
    """

    def __init__(self, *, modulo: int | None, max_step: int, resync: bool, repeats: bool,
                 resync_after_s: float = 0.0) -> None:
        self.modulo, self.max_step, self.resync, self.repeats = modulo, max_step, resync, repeats
        self.resync_after_s = resync_after_s
        self.own: int | None = None
        self.own_s = 0.0  # when the sender's own sequence last went on
        self.other: int | None = None
        #: Two senders have been seen at once (until :meth:`forget_other`).
        self.two_at_once = False
        self._own_since_other = False

    def _ahead(self, last: int, seq: int) -> int:
        return seq - last if self.modulo is None else (seq - last) % self.modulo

    def follows(self, last: int | None, seq: int) -> bool:
        """Whether ``seq`` is one of the next ``max_step`` numbers after ``last``."""
        return last is not None and 1 <= self._ahead(last, seq) <= self.max_step

    def classify(self, seq: int, now_s: float = 0.0) -> str:
        """OWN, REPEAT (a duplicate), OTHER or AMBIGUOUS (the next of either sequence)."""
        if self.own is None:
            self.own, self.own_s = seq, now_s
            return OWN
        mine = self.follows(self.own, seq)
        theirs = self.follows(self.other, seq)
        if mine and theirs:
            return AMBIGUOUS  # neither sequence moves: the next message may still tell
        if mine:
            self.own, self.own_s = seq, now_s
            self._own_since_other = self.other is not None
            return OWN
        if seq == self.own and self.repeats and not theirs:
            return REPEAT
        if theirs:
            self.other = seq
            if self._own_since_other:
                self.two_at_once = True
            elif (self.resync and not self.two_at_once
                  and now_s - self.own_s >= self.resync_after_s):
                self.own, self.own_s, self.other = seq, now_s, None  # the sender jumped
                return OWN
            return OTHER
        if seq == self.other:
            return OTHER  # the other sender's last number again
        self.other, self._own_since_other = seq, False
        return OTHER

    def forget_other(self) -> None:
        """The second sequence has been quiet long enough: one sender again."""
        self.other, self.two_at_once, self._own_since_other = None, False, False

    def reset(self) -> None:
        """Forget everything (a new sender, a link that timed out)."""
        self.own = None
        self.forget_other()


@dataclass(frozen=True)
class Endpoint:
    """One publisher endpoint of the topic: its node's fully qualified name and its GID."""

    node: str
    gid: bytes


class CommanderGate:
    """Takes a topic's messages from one publisher endpoint only; see the module docstring."""

    def __init__(self, commander: str) -> None:
        self.commander = commander
        self.bound: bytes | None = None
        self.foreign: tuple[Endpoint, ...] = ()
        self.sequences = Sequences(modulo=None, max_step=1, resync=False, repeats=False)
        self.taken = 0
        self.refused = 0
        self.ambiguous = 0
        #: The foreign nodes that were on the topic when a command was refused.
        self.refused_from: tuple[str, ...] = ()

    def graph(self, endpoints: Sequence[Endpoint]) -> None:
        """The topic's publisher endpoints now."""
        gids = {e.gid for e in endpoints}
        if self.bound not in gids:  # not bound yet, or the commander's endpoint went
            mine = [e.gid for e in endpoints if e.node == self.commander]
            bound = mine[0] if len(mine) == 1 else None
            if bound != self.bound:
                self.bound = bound
                self.sequences.reset()
        self.foreign = tuple(e for e in endpoints if e.gid != self.bound)
        if not self.foreign and self.sequences.other is not None:
            self.sequences.forget_other()
        self.sequences.resync = not self.foreign

    @property
    def undecided(self) -> bool:
        """True while the graph cannot yet say who the commander is: it is not bound.

        Discovery runs apart from the data: a message can come before the graph shows its
        writer, or before the writer's participant has named its node.  Until
        the commander's endpoint is bound, a message is neither taken nor refused; the caller
        holds it and asks again (``CommandInput``, for up to 2 s).
        """
        return self.bound is None

    def check(self, seq: int | None, gid: bytes | None = None) -> bool:
        """Whether to take the message (counted either way); call :meth:`graph` first.

        A DDS writer's numbers go up by one per message and never repeat, so only OWN is
        taken.  With no other publisher in the graph, a number that does not continue the
        commander's is refused once; if the next continues it, the commander's numbers jumped
        (its reader missed some) and are learned afresh.  A writer that is not in the graph
        yet is refused the same way, and is named once the graph has it.
        """
        if gid is not None:
            ok = self.bound is not None and gid == self.bound
        elif self.bound is None or seq is None:
            ok = False  # no commander endpoint, or nothing to tell writers apart by
        elif self.sequences.own is None and self.foreign:
            ok = False  # the first number, with another writer there: either's
            self.ambiguous += 1
        else:
            verdict = self.sequences.classify(seq)
            ok = verdict == OWN
            self.ambiguous += verdict == AMBIGUOUS
        if ok:
            self.taken += 1
        else:
            self.refused += 1
            self.refused_from = self.intruders() or ('a publisher not in the graph',)
        return ok

    def intruders(self) -> tuple[str, ...]:
        """The fully qualified names of the other publishers on the topic now."""
        return tuple(e.node + (' (a second node of that name)' if e.node == self.commander
                               else '') for e in self.foreign)

    def describe(self, topic: str) -> tuple[int, str]:
        """The level (0 OK, 1 WARN, 2 ERROR) and a message for /diagnostics."""
        if self.foreign and self.refused:
            n = self.refused
            why = (f"; {self.ambiguous} of them numbered as either sender's next, so not taken"
                   if self.ambiguous else '')
            return 2, (f'refusing {topic} from {", ".join(self.refused_from)}: not the '
                       f'commander {self.commander} ({n} command{"s" * (n != 1)} dropped, '
                       f'holding the last of {self.commander}{why})')
        if self.foreign:
            return 1, (f'{len(self.foreign) + (self.bound is not None)} publishers on {topic}: '
                       f'{", ".join(self.intruders())} besides the commander {self.commander}')
        if self.bound is None and self.refused:
            return 2, (f'refusing {topic}: the commander {self.commander} is not on it '
                       f'({self.refused} commands dropped)')
        return 0, ''

    def values(self) -> dict[str, object]:
        """The gate's figures for /diagnostics."""
        return {'commander': self.commander, 'commander_bound': self.bound is not None,
                'commands_taken': self.taken, 'refused_commands': self.refused,
                'ambiguous_commands': self.ambiguous,
                'other_publishers': ', '.join(self.intruders()) or 'none',
                'last_refused_from': ', '.join(self.refused_from) or 'none'}
