"""What a recorder records, and how it subscribes: rosbag2's rules, without rclpy.

:class:`TopicSelection` is ``mcap_logger``'s ``topics`` / ``regex`` / ``exclude_regex`` /
``include_hidden_topics``: an exclusion wins, hidden topics (a name part that starts with
``_``) are left out unless asked for, and with neither a list nor a pattern every topic is
taken.  :func:`subscription_qos` adapts to the publishers as ``ros2 bag record`` does:
reliable only if every publisher is, transient local only if every publisher is.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
import re

from rbla_ros.bag.format import Qos
from rbla_ros.errors import ConfigError

#: rmw enum values, as rosbag2 stores them in offered_qos_profiles.
RELIABLE = 1
TRANSIENT_LOCAL = 1


def _compile(name: str, pattern: str) -> re.Pattern[str] | None:
    if not pattern:
        return None
    try:
        return re.compile(pattern)
    except re.error as err:
        raise ConfigError(name, f'{pattern!r} is not a regular expression: {err}') from err


@dataclass(frozen=True)
class TopicSelection:
    """Which topics to record; topic names are absolute."""

    topics: frozenset[str]
    regex: re.Pattern[str] | None
    exclude: re.Pattern[str] | None
    hidden: bool

    @classmethod
    def build(cls, topics: Iterable[str], regex: str, exclude_regex: str,
              include_hidden: bool) -> TopicSelection:
        """From the logger's parameters (``topics`` already absolute).

        Raises:
            ConfigError: naming ``regex`` or ``exclude_regex`` if it does not compile.

        """
        return cls(frozenset(topics), _compile('regex', regex),
                   _compile('exclude_regex', exclude_regex), include_hidden)

    def wanted(self, topic: str) -> bool:
        """True if ``topic`` is to be recorded."""
        if self.exclude and self.exclude.search(topic):
            return False
        if not self.hidden and any(p.startswith('_') for p in topic.split('/')):
            return False
        if not self.topics and self.regex is None:
            return True
        return topic in self.topics or bool(self.regex and self.regex.search(topic))

    def describe(self) -> str:
        """The selection in words, for the log."""
        parts = ([', '.join(sorted(self.topics))] if self.topics else []) + (
            [f'regex {self.regex.pattern!r}'] if self.regex else [])
        return ' + '.join(parts) if parts else 'all topics'


def subscription_qos(offered: Sequence[Qos]) -> tuple[bool, bool]:
    """(reliable, transient local) for a recorder of a topic with these publishers."""
    reliable = bool(offered) and all(q.reliability == RELIABLE for q in offered)
    latched = bool(offered) and all(q.durability == TRANSIENT_LOCAL for q in offered)
    return reliable, latched
