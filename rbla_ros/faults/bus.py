"""Bus faults, applied to the frames the emulated rig sends, and a babbling node (pure).

The rig's CAN port hands every frame it would send to :meth:`BusFaults.send` with the model
time and its own monotonic time, and puts on the bus what comes back, now or (delayed frames)
when :meth:`BusFaults.due` releases them.  Per kind, while active:

* ``frame_loss``: each frame is lost with ``probability``; with ``burst_rate`` per frame a
  burst starts in which the next ``burst_frames`` frames are all lost;
* ``delay``: each frame is held ``delay_s`` plus a uniform draw in [0, ``jitter_s``];
* ``duplicate``: a frame is sent twice with ``probability``;
* ``reorder``: with ``probability`` a frame is held back and sent after the next one;
* ``bad_crc``: with ``probability`` the CRC byte of a protected frame is inverted;
* ``counter_jump``: with ``probability`` the counter of a protected frame jumps ahead by
  ``jump``, with a CRC that is valid for the new counter (``reencode``);
* ``heartbeat_silence``: the RigHeartbeat frames alone are not sent;
* ``bus_off``: nothing is sent, and what arrives is discarded (:meth:`silent`);
* ``babbler``: another node floods the bus with ``frame_id`` at ``rate_hz``
  (:meth:`babble`), and wins arbitration: each of the rig's frames, whose IDs are all higher,
  is lost with ``starve``.

Every kind counts the frames it changed (``affected``, by label).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import heapq
import itertools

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


class BusFaults:
    """The bus faults of a schedule; see the module docstring."""

    def __init__(self, faults: Sequence[FaultSpec], seed: int, *,
                 protected: Callable[[str], bool], reencode: Reencode) -> None:
        self.faults = tuple(f for f in faults if f.fault_class == BUS)
        self._rngs = {f.label: f.rng(seed) for f in self.faults}
        self._protected = protected
        self._reencode = reencode
        self._burst = {f.label: 0 for f in self.faults}
        self._held: dict[str, BusFrame | None] = {f.label: None for f in self.faults}
        self._delayed: list[tuple[float, int, BusFrame]] = []
        self._order = itertools.count()
        self._babble_due = {f.label: -1.0 for f in self.faults}
        self.affected = {f.label: 0 for f in self.faults}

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
        out = [frame]
        for f in self.faults:
            if f.active(t_s):
                out = self._one(f, now_s, out)
            elif self._held[f.label] is not None:
                held, self._held[f.label] = self._held[f.label], None
                out = out + [held] if held is not None else out
        return out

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
                    out.append(frame)
                    self.affected[label] += 1
            elif kind == 'reorder':
                held = self._held[label]
                if held is not None:
                    self._held[label] = None
                    out += [frame, held]
                elif rng.random() < p['probability']:
                    self._held[label] = frame
                    self.affected[label] += 1
                else:
                    out.append(frame)
            elif kind == 'bad_crc' and self._protected(frame.name):
                if rng.random() < p['probability']:
                    frame = BusFrame(frame.name, frame.frame_id,
                                     bytes([frame.data[0] ^ 0xFF]) + frame.data[1:])
                    self.affected[label] += 1
                out.append(frame)
            elif kind == 'counter_jump' and self._protected(frame.name):
                if rng.random() < p['probability']:
                    counter = (frame.data[1] & 0x0F) + int(p['jump'])
                    frame = self._reencode(frame, counter % 16)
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

    def babble(self, t_s: float, now_s: float) -> list[BusFrame]:
        """The babbler's frames due by ``now_s`` (its payload: 8 random bytes each)."""
        out = []
        for f in self.faults:
            if f.kind != 'babbler':
                continue
            if not f.active(t_s):
                self._babble_due[f.label] = -1.0
                continue
            period = 1.0 / f.params['rate_hz']
            due = self._babble_due[f.label]
            if due < 0.0:
                due = now_s
            rng = self._rngs[f.label]
            while due <= now_s:
                out.append(BusFrame('babbler', int(f.params['frame_id']),
                                    bytes(rng.getrandbits(8) for _ in range(8))))
                due += period
            self._babble_due[f.label] = due
        return out
