"""A bounded single-producer, single-consumer ring of sample rows in shared memory.

The producer (the rig's process) writes a row and its stamp into the slot ``write % capacity``
and then advances ``write``; the consumer (the ROS node) copies the rows below ``write`` and
then advances ``read``.  Each counter has one writer, and each is stored after the data it
covers, which on x86-64 (stores are not reordered with other stores, nor loads with other
loads) is enough for the reader never to see a counter ahead of its row.  Nothing is pickled:
both sides see the same numpy arrays.

A full ring never blocks the producer: the row is dropped and counted (``overflows``), so a
stalled node costs samples it can see were lost, never a step of the rig.  At 1 kHz the default
4096 rows hold 4 s of samples.

Python 3.11's ``multiprocessing.shared_memory`` registers a segment with the resource tracker
on attach as well as on create (cpython #82300), and an attaching process that exits would
unlink the creator's segment.  Only the creator unlinks here: the attaching side unregisters
at once, and the creator removes segments a killed creator left behind (:func:`clean_stale`).
"""

from __future__ import annotations

from collections.abc import Iterator
from multiprocessing import resource_tracker, shared_memory
import os
from pathlib import Path

import numpy as np

from rbla_ros.errors import ConfigError

#: Every segment's name starts so: ``rbla_ecu_<creator pid>_<tag>``.
PREFIX = 'rbla_ecu_'
#: Header int64 words: write count, read count, overflows, capacity, width.
HEADER = 5
WRITE, READ, OVERFLOWS, CAPACITY, WIDTH = range(HEADER)


class ShmRing:
    """The ring; :meth:`create` on the consumer's side, :meth:`attach` on the producer's."""

    def __init__(self, shm: shared_memory.SharedMemory, *, owner: bool,
                 view: bool = False) -> None:
        self.shm = shm
        self.owner = owner
        self.view = view
        self.header = np.ndarray((HEADER,), dtype=np.int64, buffer=shm.buf)
        capacity, width = int(self.header[CAPACITY]), int(self.header[WIDTH])
        self.capacity, self.width = capacity, width
        offset = HEADER * 8
        self.stamps = np.ndarray((capacity,), dtype=np.int64, buffer=shm.buf, offset=offset)
        self.rows = np.ndarray((capacity, width), dtype=np.float64, buffer=shm.buf,
                               offset=offset + capacity * 8)
        self.spare = np.zeros(width)  # where a row goes when the ring is full
        self._write = int(self.header[WRITE])
        self._read = int(self.header[READ])

    @classmethod
    def create(cls, tag: str, width: int, capacity: int = 4096) -> ShmRing:
        """A new, empty ring named after this process and ``tag``.

        Raises:
            ConfigError: for a capacity or width below 1.

        """
        if capacity < 1 or width < 1:
            raise ConfigError('ring', f'capacity {capacity} and width {width} must be >= 1')
        size = HEADER * 8 + capacity * 8 + capacity * width * 8
        shm = shared_memory.SharedMemory(f'{PREFIX}{os.getpid()}_{tag}', create=True, size=size)
        header = np.ndarray((HEADER,), dtype=np.int64, buffer=shm.buf)
        header[:] = (0, 0, 0, capacity, width)
        del header
        return cls(shm, owner=True)

    @classmethod
    def attach(cls, name: str) -> ShmRing:
        """The ring ``name`` another process made; this side never unlinks it."""
        shm = shared_memory.SharedMemory(name)
        try:
            resource_tracker.unregister(shm._name, 'shared_memory')  # type: ignore[attr-defined]
        except (AttributeError, KeyError, ValueError):  # pragma: no cover - tracker absent
            pass
        return cls(shm, owner=False)

    def other_side(self) -> ShmRing:
        """The other side's ring in this same process (the rig in a thread of the node).

        The same mapping, with cursors of its own; it never closes the mapping.
        """
        return ShmRing(self.shm, owner=False, view=True)

    @property
    def name(self) -> str:
        """The segment's name, to hand to the other side."""
        return self.shm.name

    # -- producer -------------------------------------------------------------------------

    def slot(self) -> np.ndarray:
        """The row to fill next (the spare row if the ring is full: it will be dropped)."""
        if self._write - int(self.header[READ]) >= self.capacity:
            return self.spare
        row: np.ndarray = self.rows[self._write % self.capacity]
        return row

    def commit(self, stamp_ns: int) -> bool:
        """Publish the row :meth:`slot` gave, stamped; False if it was dropped (ring full)."""
        if self._write - int(self.header[READ]) >= self.capacity:
            self.header[OVERFLOWS] += 1
            return False
        self.stamps[self._write % self.capacity] = stamp_ns
        self._write += 1
        self.header[WRITE] = self._write  # after the row: see the module docstring
        return True

    def push(self, stamp_ns: int, values: np.ndarray | list[float]) -> bool:
        """Copy one row in and commit it (for small rings such as commands)."""
        self.slot()[:] = values
        return self.commit(stamp_ns)

    # -- consumer -------------------------------------------------------------------------

    def pending(self) -> int:
        """Rows written and not read yet."""
        return int(self.header[WRITE]) - self._read

    def drain(self, limit: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """``(stamp, row)`` for each unread row, oldest first; each row is a copy."""
        end = int(self.header[WRITE])
        if limit is not None:
            end = min(end, self._read + limit)
        while self._read < end:
            i = self._read % self.capacity
            stamp, row = int(self.stamps[i]), self.rows[i].copy()
            self._read += 1
            self.header[READ] = self._read  # the slot may be written again from now on
            yield stamp, row

    @property
    def overflows(self) -> int:
        """Rows the producer dropped because the ring was full."""
        return int(self.header[OVERFLOWS])

    def close(self) -> None:
        """Detach; the creator also unlinks the segment.  Idempotent."""
        if self.shm.buf is None or not hasattr(self, 'header'):
            return
        del self.header, self.stamps, self.rows
        if self.view:
            return  # the mapping is the creator's to close
        self.shm.close()
        if self.owner:
            try:
                self.shm.unlink()
            except FileNotFoundError:
                pass


def clean_stale(folder: Path = Path('/dev/shm')) -> list[str]:
    """Remove the rings whose creator process is gone (a SIGKILL leaves them); their names."""
    removed = []
    for path in folder.glob(f'{PREFIX}*'):
        pid = path.name[len(PREFIX):].split('_', 1)[0]
        if pid.isdigit() and not Path(f'/proc/{pid}').exists():
            try:
                path.unlink()
                removed.append(path.name)
            except OSError:
                pass
    return removed
