"""Snapshot recording: a bounded ring of recent messages, written out around a trigger (pure).

rosbag2's snapshot mode keeps a buffer and writes it on request.  :class:`SnapshotRecorder`
does that and more: a trigger at time T writes every buffered message logged since
T - ``before_ns`` to a new bag, keeps writing what arrives until T + ``after_ns``, then closes
it (``snapshot_000``, ``snapshot_001``, ... under ``folder``) once :meth:`poll` finds its end
plus ``grace_ns`` past.  A trigger while a snapshot is
still being written is counted and ignored (its seconds are in the one being written).

The ring is bounded twice: by age (nothing older than ``before_ns`` behind the newest message
is kept) and by size (``max_bytes``, payloads plus :data:`ENTRY_OVERHEAD` each; the oldest go
first).  So its memory stays bounded however long the recording runs.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rbla_ros.bag.format import BagWriter, Qos

#: Bytes counted per buffered message on top of its payload (the tuple and its integers).
ENTRY_OVERHEAD = 120


@dataclass(frozen=True)
class TopicInfo:
    """What a snapshot bag needs to declare a topic."""

    name: str
    type_name: str
    definition: str
    qos: tuple[Qos, ...]
    type_hash: str


class SnapshotRecorder:
    """The ring and the snapshots; see the module docstring."""

    def __init__(self, folder: Path, *, before_ns: int, after_ns: int, max_bytes: int,
                 chunk_size: int = 256 * 1024, grace_ns: int = 0) -> None:
        self.folder = folder
        self.before_ns = before_ns
        self.after_ns = after_ns
        self.max_bytes = max_bytes
        self._chunk_size = chunk_size
        #: How long after its end :meth:`poll` still waits for messages logged before the end
        #: (a logger that takes its messages in batches hands them over that late).
        self.grace_ns = grace_ns
        self._topics: list[TopicInfo] = []
        self._ring: deque[tuple[int, bytes, int, int]] = deque()
        self.bytes = 0
        self._writer: BagWriter | None = None
        self._indexes: dict[int, int] = {}
        self._end_ns = 0
        self.snapshots: list[Path] = []
        self.counts = {'snapshots': 0, 'busy_triggers': 0, 'evicted': 0, 'written': 0}

    def add_topic(self, name: str, type_name: str, definition: str, qos: list[Qos],
                  type_hash: str = '') -> int:
        """Declare a topic, as :meth:`BagWriter.add_topic` does; returns its index."""
        self._topics.append(TopicInfo(name, type_name, definition, tuple(qos), type_hash))
        return len(self._topics) - 1

    def flush(self) -> None:
        """Write out the open chunk of the snapshot in progress."""
        if self._writer is not None:
            self._writer.flush()

    def abandon(self) -> None:
        """Give up the snapshot in progress after a write error; what was flushed stays."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.abandon()
        self._ring.clear()
        self.bytes = 0

    @property
    def busy(self) -> bool:
        """True while a snapshot is being written (its after-trigger seconds)."""
        return self._writer is not None

    def write(self, index: int, data: bytes, log_ns: int, publish_ns: int = 0) -> None:
        """Buffer one message, and write it to the snapshot in progress.

        Raises:
            BagError: if the snapshot bag cannot be written (it is then abandoned).

        """
        self._ring.append((index, data, log_ns, publish_ns))
        self.bytes += len(data) + ENTRY_OVERHEAD
        self._evict(log_ns)
        if self._writer is not None and log_ns <= self._end_ns:
            self._put(index, data, log_ns, publish_ns)

    def _evict(self, newest_ns: int) -> None:
        ring = self._ring
        while ring and (self.bytes > self.max_bytes or ring[0][2] < newest_ns - self.before_ns):
            _, data, _, _ = ring.popleft()
            self.bytes -= len(data) + ENTRY_OVERHEAD
            self.counts['evicted'] += 1

    def _put(self, index: int, data: bytes, log_ns: int, publish_ns: int) -> None:
        assert self._writer is not None
        if index not in self._indexes:
            t = self._topics[index]
            self._indexes[index] = self._writer.add_topic(t.name, t.type_name, t.definition,
                                                          list(t.qos), t.type_hash)
        self._writer.write(self._indexes[index], data, log_ns, publish_ns)
        self.counts['written'] += 1

    def trigger(self, now_ns: int) -> Path | None:
        """Start a snapshot of [now - before, now + after]; None if one is being written.

        Raises:
            BagError: if the snapshot bag cannot be created.

        """
        if self._writer is not None:
            self.counts['busy_triggers'] += 1
            return None
        path = self.folder / f'snapshot_{len(self.snapshots):03d}'
        self._writer = BagWriter(path, chunk_size=self._chunk_size)
        self._indexes = {}
        self._end_ns = now_ns + self.after_ns
        self.snapshots.append(path)
        self.counts['snapshots'] += 1
        for index, data, log_ns, publish_ns in self._ring:
            if log_ns >= now_ns - self.before_ns:
                self._put(index, data, log_ns, publish_ns)
        return path

    def poll(self, now_ns: int) -> None:
        """Close the snapshot in progress once its after-trigger seconds have passed."""
        if self._writer is not None and now_ns > self._end_ns + self.grace_ns:
            self.finish()

    def finish(self) -> None:
        """Close the snapshot in progress, if any (summary and metadata.yaml)."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()

    def close(self) -> dict[str, Any]:
        """Finish the snapshot in progress and drop the ring; idempotent.  Returns a summary."""
        self.finish()
        self._ring.clear()
        self.bytes = 0
        return {'message_count': self.counts['written'],
                'topics_with_message_count': self._topics,
                'snapshots': [str(p) for p in self.snapshots]}
