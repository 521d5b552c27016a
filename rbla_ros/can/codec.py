"""The rig's CAN frames: the DBC through cantools, E2E profile 2, and the receive checks.

No rclpy and no python-can here: the bridge node hands this module frame IDs and payloads.
Every signal is packed and unpacked by cantools with ``strict`` encoding; nothing is packed by
hand.  Protected frames (those with ``<Frame>_CRC`` and ``<Frame>_Counter`` signals) use
AUTOSAR E2E profile 2 as ``cantools.autosar`` defines it: byte 0 is the CRC-8 AUTOSAR
(polynomial 0x2F) over bytes 1..7 and the data ID, the low nibble of byte 1 the sequence
counter, and the data ID is the entry of the frame's DataIDList at that counter,
``(E2EDataIdBase + counter) mod 256`` with ``E2EDataIdBase`` a DBC attribute of the frame.
The CRC goes through a 256-entry table that crccheck's own CRC-8 AUTOSAR fills at import
(:func:`profile2_crc`): cantools computes it bit by bit in Python, 4.6 us a frame, and at 1 kHz
eight frames a sample pass the check or the computation, 3.5 % of a core; the table takes
0.2 us.  The tests hold it to ``cantools.autosar``'s ``compute_profile2_crc``.

The four RigState frames (A-D) make one sample and share one counter; GearCommand, GearStatus
and the two heartbeats are the rest.  :class:`~rbla_ros.can.link.CanLink` supervises a link
on top of this (timeouts, echo, heartbeats); ``can_bridge`` and the plant's CAN port use it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any

import cantools
from cantools.database.can import Message
from cantools.database.errors import EncodeError, UnsupportedDatabaseFormatError
import crccheck

from rbla_ros.errors import ConfigError, FrameError

#: The frames that make up one rig-state sample; they carry the same counter.
STATE_FRAMES = ('RigStateA', 'RigStateB', 'RigStateC', 'RigStateD')
#: joint_states value -> signal, per state frame.
STATE_SIGNALS = {
    'RigStateA': ('AxleSpeed', 'SpringAngle', 'AxleTorque'),
    'RigStateB': ('AxleTurnAngle', 'AxleTurns', 'SpringTorque'),
    'RigStateC': ('SpringSpeed', 'HandleTorque'),
    'RigStateD': ('Demand', 'SampleTimeUs'),
}
COUNTER_MODULO = 16
#: AxleTurns wraps at this count.
TURNS_MODULO = 1 << 16
TWO_PI = 2.0 * math.pi


def _crc8_autosar_table() -> tuple[int, ...]:
    """Entry ``x``: the CRC-8 AUTOSAR register after the byte ``x`` from a register of 0.

    crccheck's Crc8Autosar starts from 0xFF and ends with an XOR of 0xFF, so the register
    after one byte ``y`` from 0xFF is ``calc([y]) ^ 0xFF``; from 0 that byte is ``x ^ 0xFF``.
    """
    crc8 = crccheck.crc.Crc8Autosar
    return tuple(crc8.calc(bytes([x ^ 0xFF])) ^ 0xFF for x in range(256))


_CRC8_TABLE = _crc8_autosar_table()


def profile2_crc(payload: bytes | bytearray, data_id: int) -> int:
    """E2E profile 2's CRC of ``payload`` (byte 0, the CRC itself, left out) and ``data_id``."""
    table, crc = _CRC8_TABLE, 0xFF
    for byte in payload[1:]:
        crc = table[crc ^ byte]
    return table[crc ^ data_id] ^ 0xFF


@dataclass(frozen=True)
class Frame:
    """One CAN frame: identifier and payload."""

    frame_id: int
    data: bytes


class CanCodec:
    """Encodes and decodes the DBC's frames, with E2E protection where the DBC asks for it."""

    def __init__(self, dbc_path: str | Path) -> None:
        try:
            db = cantools.database.load_file(str(dbc_path), strict=True)
        except (OSError, UnsupportedDatabaseFormatError, ValueError) as err:
            # ValueError: a file whose extension names no database format cantools reads.
            raise ConfigError('dbc_file', f'cannot load {dbc_path}: {err}') from err
        if not isinstance(db, cantools.database.can.Database):
            raise ConfigError('dbc_file', f'{dbc_path} is not a CAN database')
        self.db = db
        self.by_name: dict[str, Message] = {m.name: m for m in self.db.messages}
        self.by_id: dict[int, Message] = {m.frame_id: m for m in self.db.messages}
        self.data_ids: dict[str, list[int]] = {}
        for message in self.db.messages:
            signals = {s.name for s in message.signals}
            if {f'{message.name}_CRC', f'{message.name}_Counter'} <= signals:
                attribute = message.dbc.attributes.get('E2EDataIdBase') if message.dbc else None
                if attribute is None:
                    raise ConfigError('dbc_file', f'{message.name} has a CRC but no E2EDataIdBase')
                base = int(attribute.value)
                self.data_ids[message.name] = [(base + i) % 256 for i in range(COUNTER_MODULO)]

    @property
    def frame_ids(self) -> list[int]:
        """Every identifier the DBC describes (the receive filters)."""
        return sorted(self.by_id)

    def sent_by(self, node: str) -> set[int]:
        """The identifiers of the frames that DBC node ``node`` transmits."""
        return {m.frame_id for m in self.db.messages if node in m.senders}

    def cycle_time_s(self, name: str) -> float:
        """Frame ``name``'s cycle time, the DBC's GenMsgCycleTime [s] (0: not cyclic)."""
        attribute = self.by_name[name].dbc
        value = attribute.attributes.get('GenMsgCycleTime') if attribute else None
        return 0.0 if value is None else int(value.value) * 1e-3

    def choices(self, name: str, signal: str) -> dict[int, str]:
        """The DBC's value table (VAL_) of ``signal`` in frame ``name``: number -> name."""
        table: Mapping[Any, Any] = self.by_name[name].get_signal_by_name(signal).choices or {}
        return {int(k): str(v) for k, v in table.items()}

    def protected(self, name: str) -> bool:
        """True if ``name`` carries an E2E CRC and counter."""
        return name in self.data_ids

    def encode(self, name: str, values: Mapping[str, float], counter: int = 0) -> Frame:
        """Pack ``values`` (physical units) into frame ``name``.

        Raises:
            FrameError: kind 'range' naming the signal, for a value outside its DBC range.

        """
        message = self.by_name[name]
        full = dict(values)
        if self.protected(name):
            full[f'{name}_Counter'] = counter % COUNTER_MODULO
            full[f'{name}_CRC'] = 0
        try:
            data = message.encode(full, scaling=True, strict=True)
        except (EncodeError, KeyError) as err:
            raise FrameError('range', f'{name}: {err}') from err
        if self.protected(name):
            data_id = self.data_ids[name][counter % COUNTER_MODULO]
            return Frame(message.frame_id, bytes((profile2_crc(data, data_id),)) + data[1:])
        return Frame(message.frame_id, bytes(data))

    def with_counter(self, name: str, data: bytes, counter: int) -> bytes:
        """A protected frame's payload with another counter, and the CRC valid for it."""
        counter %= COUNTER_MODULO
        raw = bytearray(data)
        raw[1] = (raw[1] & 0xF0) | counter
        raw[0] = profile2_crc(raw, self.data_ids[name][counter])
        return bytes(raw)

    def decode(self, frame_id: int, data: bytes) -> tuple[str, dict[str, float]]:
        """Unpack a received frame after checking its identifier, length and CRC.

        Raises:
            FrameError: kind 'unknown_id', 'dlc' or 'crc'.

        """
        message = self.by_id.get(frame_id)
        if message is None:
            raise FrameError('unknown_id', f'frame 0x{frame_id:03X} is not in the DBC')
        if len(data) != message.length:
            raise FrameError('dlc', f'{message.name}: {len(data)} bytes, the DBC says '
                                    f'{message.length}')
        if self.protected(message.name):
            counter = data[1] & 0x0F
            if data[0] != profile2_crc(data, self.data_ids[message.name][counter]):
                raise FrameError('crc', f'{message.name}: E2E CRC does not match')
        decoded = message.decode(data, scaling=True, decode_choices=False)
        assert isinstance(decoded, dict)
        # decode_choices=False: every value is a number.
        return message.name, {k: float(v) for k, v in decoded.items()
                              if isinstance(v, (int, float))}


class CounterCheck:
    """E2E sequence counters per frame: a repeat, or a jump of more than ``max_delta``, fails.

    ``max_delta`` 1 accepts only the next counter; 2 tolerates one lost frame, and so on.
    The first frame of a stream, and the first after a failure, are accepted as they come.
    """

    def __init__(self, max_delta: int = 1) -> None:
        if not 1 <= max_delta < COUNTER_MODULO:
            raise ConfigError('counter_tolerance',
                              f'{max_delta} is not in 1..{COUNTER_MODULO - 1}')
        self.max_delta = max_delta
        self._last: dict[str, int] = {}

    def check(self, name: str, counter: int) -> None:
        """Accept ``counter`` for frame ``name`` or raise FrameError of kind 'counter'."""
        last = self._last.get(name)
        self._last[name] = counter
        if last is None:
            return
        delta = (counter - last) % COUNTER_MODULO
        if delta == 0:
            raise FrameError('counter', f'{name}: counter {counter} repeated')
        if delta > self.max_delta:
            raise FrameError('counter', f'{name}: counter jumped {last} -> {counter} '
                                        f'({delta - 1} frames missing)')

    def reset(self) -> None:
        """Forget every stream (after an RX timeout or a reconnect)."""
        self._last.clear()


@dataclass(frozen=True)
class RigState:
    """One rig sample, in the units of joint_states."""

    axle_speed: float
    spring_angle: float
    axle_torque: float
    axle_angle: float
    spring_torque: float
    spring_speed: float
    handle_torque: float
    demand: float = 0.0
    sample_time_us: int = 0

    def signals(self) -> dict[str, dict[str, float]]:
        """The values of each state frame."""
        return {
            'RigStateA': {'AxleSpeed': self.axle_speed, 'SpringAngle': self.spring_angle,
                          'AxleTorque': self.axle_torque},
            'RigStateB': {**split_turns(self.axle_angle), 'SpringTorque': self.spring_torque},
            'RigStateC': {'SpringSpeed': self.spring_speed, 'HandleTorque': self.handle_torque},
            'RigStateD': {'Demand': self.demand,
                          'SampleTimeUs': self.sample_time_us % (1 << 32)},
        }


def split_turns(angle_rad: float) -> dict[str, float]:
    """An absolute axle angle as the AxleTurns counter and AxleTurnAngle."""
    turns = math.floor(angle_rad / TWO_PI)
    within = angle_rad - turns * TWO_PI
    if within >= 6.5535:  # rounds up to a whole turn at the signal's 0.1 mrad scale
        turns, within = turns + 1, 0.0
    return {'AxleTurns': turns % TURNS_MODULO, 'AxleTurnAngle': max(within, 0.0)}


class TurnUnwrapper:
    """The AxleTurns counter, unwrapped: a step is taken modulo 2^16, as the shortest way round.

    The first count after a reset is read as a signed 16-bit number, so a rig that has turned
    back a little from its start reads a small negative angle, not 65535 turns.
    """

    def __init__(self) -> None:
        self._last: int | None = None
        self._turns = 0

    def unwrap(self, count: int) -> int:
        """The unwrapped number of turns for the counter value ``count``."""
        if self._last is None:
            self._turns = count - TURNS_MODULO if count >= TURNS_MODULO // 2 else count
        else:
            step = (count - self._last) % TURNS_MODULO
            self._turns += step - TURNS_MODULO if step >= TURNS_MODULO // 2 else step
        self._last = count
        return self._turns


#: A sample whose counter is this many or more behind the newest state frame's can no longer
#: complete: its missing part was lost or dropped (a frame arrives at most a few samples out of
#: order).  Its parts are forgotten, or 16 samples later (the counter's wrap, 80 ms) the next
#: sample with that counter would complete it: one sample's stamp with another's values.
STALE_BEHIND = 5


#: Each frame's E2E counter signal.
_COUNTER_KEYS = {name: f'{name}_Counter' for name in STATE_FRAMES}


class StateAssembler:
    """Puts the A, B, C and D frames of one sample together by their common counter.

    The parts of a sample that can no longer complete (``STALE_BEHIND``) are dropped as newer
    frames arrive, and counted (``incomplete``).
    """

    def __init__(self) -> None:
        self._parts: dict[int, dict[str, Mapping[str, float]]] = {}
        self._turns = TurnUnwrapper()
        #: Samples given up with parts missing.
        self.incomplete = 0

    def add(self, name: str, values: Mapping[str, float]) -> RigState | None:
        """Add one decoded state frame; the whole sample once its four frames are in.

        ``values`` is kept as it is, not copied (a decoded frame's own dict).
        """
        counter = int(values[_COUNTER_KEYS[name]])
        if len(self._parts) > 1 or counter not in self._parts:
            self._give_up(counter, STALE_BEHIND)  # only another sample's parts can be stale
        parts = self._parts.setdefault(counter, {})
        parts[name] = values
        if len(parts) < len(STATE_FRAMES):
            return None
        del self._parts[counter]
        self._give_up(counter, 1)  # a sample older than this one can no longer complete in order
        a, b, c, d = (parts[n] for n in STATE_FRAMES)
        axle = self._turns.unwrap(int(b['AxleTurns'])) * TWO_PI + b['AxleTurnAngle']
        return RigState(a['AxleSpeed'], a['SpringAngle'], a['AxleTorque'], axle,
                        b['SpringTorque'], c['SpringSpeed'], c['HandleTorque'], d['Demand'],
                        int(d['SampleTimeUs']))

    def reset(self) -> None:
        """Forget the waiting parts and the turn count (after an RX time-out); keep the count."""
        self._parts.clear()
        self._turns = TurnUnwrapper()

    def _give_up(self, counter: int, behind: int) -> None:
        """Forget (and count) the samples ``behind`` or more counts behind ``counter``."""
        old = [k for k in self._parts
               if behind <= (counter - k) % COUNTER_MODULO <= COUNTER_MODULO // 2]
        for k in old:
            del self._parts[k]
        self.incomplete += len(old)


def encode_state(codec: CanCodec, state: RigState, counter: int) -> list[Frame]:
    """The four frames of one sample, all with ``counter``."""
    return [codec.encode(name, values, counter) for name, values in state.signals().items()]


class SampleClock:
    """The rig's 32-bit microsecond sample time (RigStateD.SampleTimeUs) on the receiver's clock.

    A sample is stamped with its own sample time (unwrapped: the step from the last sample is
    taken modulo 2^32, so the wrap every 71.6 min is seamless) plus an offset between the two
    clocks.  The offset tends to the smallest ``arrival - sample time`` seen: the sample that
    came through fastest, so one delayed by a busy bus or host does not shift the stamps of
    the ones after it.  It moves there by at most ``slew`` of each sample step, so the stamp
    intervals stay within that fraction of the rig's own (a consumer that judges lost samples
    from stamp intervals is not misled), and it may rise by ``drift_ppm`` of elapsed time,
    which follows a rig clock that runs slow.  A step of more than ``max_step_us`` either way
    is not a step of a running rig (it restarted, or its clock was set) and starts afresh, as
    does ``reset()`` after an RX timeout.
    """

    WRAP = 1 << 32

    def __init__(self, max_step_us: int, drift_ppm: float = 200.0, slew: float = 0.1) -> None:
        self.max_step_us = max_step_us
        self.drift = drift_ppm * 1e-6
        self.slew = slew
        self._last_raw: int | None = None
        self._unwrapped_us = 0
        self._offset_ns = 0
        self.reanchors = 0

    def reset(self) -> None:
        """Forget the rig's clock: the next sample starts afresh."""
        self._last_raw = None

    def stamp_ns(self, sample_us: int, now_ns: int) -> int:
        """The stamp, in ns on the receiver's clock, of the sample taken at ``sample_us``."""
        if self._last_raw is not None:
            step = (sample_us - self._last_raw) % self.WRAP
            if step >= self.WRAP // 2:
                step -= self.WRAP  # an older sample than the last
            if abs(step) <= self.max_step_us:
                sample_ns = (self._unwrapped_us + step) * 1000
                if step > 0:
                    self._last_raw, self._unwrapped_us = sample_us, self._unwrapped_us + step
                    self._offset_ns += round(step * 1000 * self.drift)
                    excess = self._offset_ns - (now_ns - sample_ns)
                    if excess > 0:
                        self._offset_ns -= min(excess, round(step * 1000 * self.slew))
                return sample_ns + self._offset_ns
            self.reanchors += 1
        self._last_raw, self._unwrapped_us = sample_us, sample_us
        self._offset_ns = now_ns - sample_us * 1000
        return now_ns
