"""Bus faults, applied to the frames the emulated rig sends, and a babbling node (pure).

The rig's CAN port hands every frame it would send to :meth:`BusFaults.send` with the model
time and its own monotonic time, and puts on the bus what comes back, now or (delayed frames)
when :meth:`BusFaults.due` releases them.  Per kind, while active:

* ``frame_loss``: each frame is lost with ``probability``; with ``burst_rate`` per frame a
  burst starts in which the next ``burst_frames`` frames are all lost;
* ``delay``: each frame is held ``delay_s`` plus a uniform draw in [0, ``jitter_s``], with its
  own values: a late frame is still a true one, its age is the controller's to judge (and
  one that the jitter lets a newer frame overtake is, to any counter check, the next in
  sequence if the newer one was dropped);
* ``duplicate``: with ``probability`` a frame is followed by a second one with the same
  counter and a valid CRC, carrying another moment's values (a heartbeat, which has no
  counter, by an exact copy);
* ``reorder``: with ``probability`` a frame is held back and sent after the next one.  Behind a
  frame of another identifier it is still in its own stream's order and keeps its values (a
  receiver must take it); behind a newer frame of its own identifier it carries another
  moment's values;
* ``bad_crc``: with ``probability`` the payload of a protected frame is corrupted (random
  bytes after the CRC and counter) and its CRC is left as it was, so it no longer matches;
* ``counter_jump``: with ``probability`` the counter of a protected frame jumps ahead by
  ``jump``, its payload corrupted, with a CRC that is valid for both (``reencode``).  Never
  two frames of one identifier in a row: two jumped frames are in sequence with each other,
  which to any counter check is a stream that resumed after a loss, so the second would be
  taken (E2E cannot tell them from true frames; a real fault of this kind is one frame);
* ``heartbeat_silence``: the RigHeartbeat frames alone are not sent;
* ``bus_off``: nothing is sent, and what arrives is discarded (:meth:`silent`);
* ``second_sender``: a second node sends GearCommand frames for ``gear`` at ``rate_hz``, each
  valid (its own counter sequence from ``counter``, or a seeded draw for -1, and a valid CRC)
  through a bus connection of its own (:meth:`second_sender`), so the rig's receive checks
  see them as a frame from another node: the rig must refuse them, and say so;
* ``babbler``: another node floods the bus with ``frame_id`` at ``rate_hz``
  (:meth:`babble`), and wins arbitration: each of the rig's frames, whose IDs are all higher,
  is lost with ``starve``.

Every kind counts the frames it changed (``affected``, by label).

The frames a receiver must drop carry values that no true sample had at their time, so a
receiver that passed one on shows as a sample the rig never sent then
(``scenario.checks.never_acted_on``), not as a harmless repeat of a true one.  "Another
moment's values" are the payload of the frame of the same identifier sent 3 to 16 frames
before (at least 3 sample periods off, the seeded generator picks how far), with the frame's
own counter and a valid CRC; before there are 3, random bytes.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
import heapq
import itertools
import random

from rbla_ros.faults.spec import BUS, FaultSpec

HEARTBEAT = 'RigHeartbeat'


@dataclass(frozen=True)
class BusFrame:
    """A frame on its way out: its DBC name, identifier and payload."""

    name: str
    frame_id: int
    data: bytes


#: Re-packs a protected frame with a new counter (and so a valid CRC for it).
Reencode = Callable[[BusFrame, int], BusFrame]
#: Packs frame ``name`` from its values with a counter (the codec's encode).
Encode = Callable[[str, dict[str, float], int], BusFrame]
#: The frame a second sender sends.
COMMAND = 'GearCommand'
#: How far back "another moment" reaches: frames of the same identifier.
HISTORY = 16
#: The nearest other moment: this many frames back (sample periods, for a state frame).
NEAREST = 3


class BusFaults:
    """The bus faults of a schedule; see the module docstring."""

    def __init__(self, faults: Sequence[FaultSpec], seed: int, *,
                 protected: Callable[[str], bool], reencode: Reencode,
                 encode: Encode | None = None) -> None:
        self.faults = tuple(f for f in faults if f.fault_class == BUS)
        self._rngs = {f.label: f.rng(seed) for f in self.faults}
        self._protected = protected
        self._reencode = reencode
        self._encode = encode
        self._counters = {f.label: int(f.params['counter']) if f.params['counter'] >= 0
                          else self._rngs[f.label].randrange(16)
                          for f in self.faults if f.kind == 'second_sender'}
        self._burst = {f.label: 0 for f in self.faults}
        self._held: dict[str, BusFrame | None] = {f.label: None for f in self.faults}
        self._delayed: list[tuple[float, int, BusFrame]] = []
        self._order = itertools.count()
        self._babble_due = {f.label: -1.0 for f in self.faults}
        self.affected = {f.label: 0 for f in self.faults}
        #: The payloads sent of each identifier, newest last (another moment's values).
        self._history: dict[int, deque[bytes]] = {}
        #: Identifiers whose last frame had its counter jumped (the next is left alone).
        self._jumped: set[int] = set()

    def __bool__(self) -> bool:
        return bool(self.faults)

    def silent(self, t_s: float) -> bool:
        """True while the rig's controller is bus-off: it neither sends nor receives."""
        for f in self.faults:
            if f.kind == 'bus_off' and f.active(t_s):
                return True
        return False

    def send(self, t_s: float, now_s: float, frame: BusFrame) -> list[BusFrame]:
        """The frames to put on the bus now in place of ``frame`` (delayed ones come later)."""
        history = self._history.setdefault(frame.frame_id, deque(maxlen=HISTORY))
        out = [frame]
        for f in self.faults:
            if f.active(t_s):
                out = self._one(f, now_s, out)
            elif self._held[f.label] is not None:
                held, self._held[f.label] = self._held[f.label], None
                out = out + [held] if held is not None else out
        history.append(frame.data)
        return out

    def _corrupt(self, frame: BusFrame, rng: random.Random) -> bytes:
        """The frame's CRC and counter bytes, then random bytes."""
        return frame.data[:2] + bytes(rng.getrandbits(8) for _ in frame.data[2:])

    def _other_moment(self, frame: BusFrame, rng: random.Random) -> BusFrame:
        """``frame`` with another moment's values, its own counter and a valid CRC.

        Only a protected frame: one without a counter (a heartbeat) cannot tell another
        moment's copy from its own, so it stays as it is.
        """
        if not self._protected(frame.name):
            return frame
        past = list(self._history.get(frame.frame_id, ()))  # the newest is 1 frame back
        earlier = [d for d in past[:max(len(past) - (NEAREST - 1), 0)]
                   if d[2:] != frame.data[2:]]
        data = (frame.data[:2] + rng.choice(earlier)[2:] if earlier
                else self._corrupt(frame, rng))
        return self._reencode(BusFrame(frame.name, frame.frame_id, data), frame.data[1] & 0x0F)

    def _one(self, f: FaultSpec, now_s: float, frames: list[BusFrame]) -> list[BusFrame]:
        label, p, rng = f.label, f.params, self._rngs[f.label]
        kind = f.kind
        out: list[BusFrame] = []
        for frame in frames:
            if kind == 'frame_loss':
                if self._burst[label] > 0:
                    self._burst[label] -= 1
                elif rng.random() < p['burst_rate']:
                    self._burst[label] = int(p['burst_frames']) - 1
                elif rng.random() >= p['probability']:
                    out.append(frame)
                    continue
                self.affected[label] += 1
            elif kind == 'delay':
                release = now_s + p['delay_s'] + rng.uniform(0.0, p['jitter_s'])
                heapq.heappush(self._delayed, (release, next(self._order), frame))
                self.affected[label] += 1
            elif kind == 'duplicate':
                out.append(frame)
                if rng.random() < p['probability']:
                    out.append(self._other_moment(frame, rng))
                    self.affected[label] += 1
            elif kind == 'reorder':
                held = self._held[label]
                if held is not None:
                    self._held[label] = None
                    if held.frame_id == frame.frame_id:  # behind a newer frame of its own
                        held = self._other_moment(held, rng)
                    out += [frame, held]
                elif rng.random() < p['probability']:
                    self._held[label] = frame
                    self.affected[label] += 1
                else:
                    out.append(frame)
            elif kind == 'bad_crc' and self._protected(frame.name):
                if rng.random() < p['probability']:
                    corrupt = BusFrame(frame.name, frame.frame_id, self._corrupt(frame, rng))
                    valid = self._reencode(corrupt, frame.data[1] & 0x0F).data[0]
                    crc = frame.data[0] if frame.data[0] != valid else frame.data[0] ^ 0xFF
                    frame = BusFrame(frame.name, frame.frame_id,
                                     bytes([crc]) + corrupt.data[1:])
                    self.affected[label] += 1
                out.append(frame)
            elif kind == 'counter_jump' and self._protected(frame.name):
                jump = rng.random() < p['probability']
                if frame.frame_id in self._jumped:
                    self._jumped.discard(frame.frame_id)
                elif jump:
                    self._jumped.add(frame.frame_id)
                    counter = (frame.data[1] & 0x0F) + int(p['jump'])
                    corrupt = BusFrame(frame.name, frame.frame_id, self._corrupt(frame, rng))
                    frame = self._reencode(corrupt, counter % 16)
                    self.affected[label] += 1
                out.append(frame)
            elif kind == 'heartbeat_silence' and frame.name == HEARTBEAT:
                self.affected[label] += 1
            elif kind == 'bus_off':
                self.affected[label] += 1
            elif kind == 'babbler' and frame.frame_id > p['frame_id']:
                if rng.random() < p['starve']:
                    self.affected[label] += 1
                else:
                    out.append(frame)
            else:
                out.append(frame)
        return out

    def due(self, now_s: float) -> list[BusFrame]:
        """Delayed frames whose time has come, in release order."""
        out = []
        while self._delayed and self._delayed[0][0] <= now_s:
            out.append(heapq.heappop(self._delayed)[2])
        return out

    def _due(self, f: FaultSpec, t_s: float, now_s: float) -> int:
        """How many of ``f``'s own frames (at its ``rate_hz``) are due by ``now_s``."""
        if not f.active(t_s):
            self._babble_due[f.label] = -1.0
            return 0
        period = 1.0 / f.params['rate_hz']
        due = self._babble_due[f.label]
        if due < 0.0:
            due = now_s
        n = 0
        while due <= now_s:
            n += 1
            due += period
        self._babble_due[f.label] = due
        return n

    def babble(self, t_s: float, now_s: float) -> list[BusFrame]:
        """The babbler's frames due by ``now_s`` (its payload: 8 random bytes each)."""
        out = []
        for f in self.faults:
            if f.kind == 'babbler':
                rng = self._rngs[f.label]
                out += [BusFrame('babbler', int(f.params['frame_id']),
                                 bytes(rng.getrandbits(8) for _ in range(8)))
                        for _ in range(self._due(f, t_s, now_s))]
        return out

    @property
    def has_second_sender(self) -> bool:
        """True if a second sender is scheduled (it needs a bus connection of its own)."""
        return any(f.kind == 'second_sender' for f in self.faults)

    def second_sender(self, t_s: float, now_s: float) -> list[BusFrame]:
        """The second sender's GearCommand frames due by ``now_s``.

        Raises:
            ValueError: if the schedule has a second sender and no ``encode`` was given.

        """
        out = []
        for f in self.faults:
            if f.kind != 'second_sender':
                continue
            for _ in range(self._due(f, t_s, now_s)):
                if self._encode is None:
                    raise ValueError('a second sender needs the codec (encode)')
                counter = self._counters[f.label]
                out.append(self._encode(COMMAND, {'GearIndex': f.params['gear']}, counter))
                self._counters[f.label] = (counter + 1) % 16
                self.affected[f.label] += 1
        return out
