"""One side of the rig's CAN link: receive checks, the link timeout, heartbeats, what to send.

Pure (no python-can, no rclpy): frames come in as identifier and payload with the caller's
monotonic time, and go out as :class:`~rbla_ros.can.codec.Frame`.  The same
:class:`CanLink` serves ``can_bridge`` on either side and the plant emulator when it talks
CAN itself, as the rig's firmware would.

* **Receive checks.**  Every frame is checked (DLC, known ID, E2E profile 2 CRC and counter)
  before it is acted on; a failure is dropped and counted by kind (:data:`DROP_KINDS`).  An
  error frame with the bus-off class sets ``bus_off`` until the next good frame.
* **Link timeout.**  Only the frames this side exists for keep the link alive: rig state on the
  controller side, gear commands on the rig side.  A heartbeat or a gear status alone is no
  sample.  After ``rx_timeout_s`` of silence the link is timed out: the state assembler, the
  counters and the sample clock start afresh.
* **One commander** (the rig side).  GearCommand's counter is told apart from a second
  sender's by :class:`~rbla_ros.control.commander.Sequences` (docs/can.md "One commander on
  the bus"): a frame that continues another sequence once two were seen at once is refused
  and counted as ``second_sender``.  One that continues both contests the link: the rig can
  no longer tell who is who (:meth:`CanLink.take_contest`: its fail-safe idles), and every
  GearCommand is refused (``contested``) until one counter sequence alone has come for
  ``sender_quiet_s``; that one is then the sender's.  :meth:`CanLink.sender_fault`
  names the cause for GearStatus and /diagnostics until the other sequence has been quiet for
  :data:`SENDER_QUIET_CYCLES` controller heartbeats.
* **Heartbeats.**  This side's State is fault on bus-off, starting until the first frame it
  exists for, degraded while timed out or when frames were dropped since the last heartbeat,
  and running otherwise.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from rbla_ros.can.codec import (
    CanCodec,
    CounterCheck,
    encode_state,
    Frame,
    RigState,
    SampleClock,
    STATE_FRAMES,
    StateAssembler,
)
from rbla_ros.control.commander import AMBIGUOUS, OTHER, REPEAT, Sequences
from rbla_ros.errors import ConfigError, FrameError, RblaError

SIDES = ('controller', 'rig')
DROP_KINDS = ('crc', 'counter', 'dlc', 'unknown_id', 'error_frame', 'range', 'second_sender',
              'contested')
#: The frame whose sender the rig side must be sure of.
COMMAND = 'GearCommand'
#: A counter sequence that goes on after the sender's own was silent this many command cycles
#: is the sender after lost frames (which leave at least two cycles of silence), not a second
#: sender beside it (docs/can.md).
RESYNC_CYCLES = 1.5
#: A second sender counts as gone after this many controller heartbeat cycles without a frame.
SENDER_QUIET_CYCLES = 10
#: GearStatus FaultCause, as the DBC's VAL_ table numbers it.
LINK_LOST, CONTROLLER_SILENT, SECOND_SENDER, INDISTINGUISHABLE = 1, 2, 3, 4
#: SocketCAN error class bit for bus-off in an error frame's ID (linux/can/error.h CAN_ERR_BUSOFF).
CAN_ERR_BUSOFF = 0x40
#: Heartbeat State values, as in the DBC's VAL_ table.
STARTING, RUNNING, DEGRADED, FAULT = range(4)
HEARTBEAT_STATES = ('starting', 'running', 'degraded', 'fault')


@dataclass(frozen=True)
class Received:
    """A frame that passed every check: its DBC name and physical values."""

    name: str
    values: Mapping[str, float]


class CanLink:
    """The checks and the state of one side of the link; see the module docstring."""

    def __init__(self, codec: CanCodec, side: str, *, rx_timeout_s: float,
                 counter_tolerance: int = 1) -> None:
        """Raises ConfigError naming ``side`` or ``counter_tolerance`` if either is invalid."""
        if side not in SIDES:
            raise ConfigError('side', f'{side!r} is not one of {", ".join(SIDES)}')
        try:
            self.counters = CounterCheck(counter_tolerance)
        except RblaError as err:
            raise ConfigError('counter_tolerance', str(err).split(': ', 1)[-1]) from err
        self.codec = codec
        self.side = side
        self.rx_timeout_s = rx_timeout_s
        self.own_heartbeat, self.peer_heartbeat = (
            ('ControllerHeartbeat', 'RigHeartbeat') if side == 'controller'
            else ('RigHeartbeat', 'ControllerHeartbeat'))
        #: Frames this side sends; a bus that loops them back must not feed them to the checks.
        self.own_ids = codec.sent_by('CONTROLLER' if side == 'controller' else 'RIG')
        self.expected = (STATE_FRAMES + ('GearStatus',) if side == 'controller'
                         else (COMMAND,))
        #: The rig side's view of who sends GearCommand (None on the controller side).
        self.senders = None if side == 'controller' else Sequences(
            modulo=16, max_step=counter_tolerance, resync=True, repeats=True,
            resync_after_s=RESYNC_CYCLES * (codec.cycle_time_s(COMMAND) or 0.01))
        self.sender_quiet_s = SENDER_QUIET_CYCLES * (
            codec.cycle_time_s('ControllerHeartbeat') or 0.1)
        self.second_sender_s = 0.0  # the last frame of a second sender [s], 0: none
        self.contested_s = 0.0  # the last frame either sender could have sent [s], 0: none
        self._contest = ''
        self._contest_last: int | None = None  # contested: the last counter of any sender
        self._one_since_s = 0.0  # contested: one sequence alone since then
        self.fault_causes = codec.choices('GearStatus', 'FaultCause')
        self.counts = {k: 0 for k in DROP_KINDS} | {
            'rx_frames': 0, 'tx_frames': 0, 'bus_off': 0, 'rx_timeouts': 0, 'echoes': 0}
        self.assembler = StateAssembler()
        # Rig sample time -> the receiver's clock; a step beyond the RX timeout re-anchors.
        self.sample_clock = SampleClock(int(rx_timeout_s * 1e6))
        self.last_rx_s = 0.0
        self.timed_out = True
        self.bus_off = False
        self.peer_state: int | None = None
        self.peer_seen_s = 0.0
        self.error = ''
        self._alive = 0
        self._tx_counter: dict[str, int] = {}
        self._drops_seen = 0

    @property
    def dropped(self) -> int:
        """Frames dropped by a check so far."""
        return sum(self.counts[k] for k in DROP_KINDS)

    @property
    def incomplete_samples(self) -> int:
        """Rig samples given up with a part missing (StateAssembler), over the whole run."""
        return self.assembler.incomplete

    # -- receive ------------------------------------------------------------------------------

    def is_echo(self, frame_id: int, *, error_frame: bool = False) -> bool:
        """True (and counted) for a frame this side sent itself, looped back by the bus."""
        if frame_id in self.own_ids and not error_frame:
            self.counts['echoes'] += 1
            return True
        return False

    def receive(self, frame_id: int, data: bytes, now_s: float, *,
                error_frame: bool = False) -> Received | None:
        """Check one received frame; what it carries if it passed and is for this side."""
        if error_frame:
            self.counts['error_frame'] += 1
            if frame_id & CAN_ERR_BUSOFF:
                self.counts['bus_off'] += 1
                self.bus_off = True
            return None
        try:
            name, values = self.codec.decode(frame_id, data)
            if name == COMMAND and self.senders is not None:
                if not self._one_sender(int(values[f'{name}_Counter']), now_s):
                    return None
            elif self.codec.protected(name):
                self.counters.check(name, int(values[f'{name}_Counter']))
        except FrameError as err:
            self.counts[err.kind] += 1
            self.error = str(err)
            return None
        self.counts['rx_frames'] += 1
        self.bus_off = False
        if name == self.peer_heartbeat:
            self.peer_state = int(values[f'{name}_State'])
            self.peer_seen_s = now_s
            return None
        if name not in self.expected:
            return None
        if name != 'GearStatus':
            self.last_rx_s = now_s
            self.timed_out = False
        return Received(name, values)

    def _one_sender(self, counter: int, now_s: float) -> bool:
        """Whether a GearCommand with ``counter`` is the controller's (see the module docstring).

        Raises:
            FrameError: kind 'counter' for a repeat, or a jump that may yet be the sender's own.

        """
        senders = self.senders
        assert senders is not None
        if self._contest_last is not None:
            return self._contested(counter, now_s)
        last = senders.own
        verdict = senders.classify(counter, now_s)
        if verdict == REPEAT:
            raise FrameError('counter', f'{COMMAND}: counter {counter} repeated')
        if verdict == OTHER and not senders.two_at_once:
            raise FrameError('counter', f'{COMMAND}: counter jumped {last} -> {counter}')
        if verdict == OTHER:
            self.counts['second_sender'] += 1
            self.second_sender_s = now_s
            self.error = (f'{COMMAND}: a second sender on the bus (counter {counter}, the '
                          f"controller's at {senders.own})")
            return False
        if verdict == AMBIGUOUS:
            self.counts['second_sender'] += 1
            self.second_sender_s = self.contested_s = self._one_since_s = now_s
            self._contest_last = counter
            self._contest = (f"{COMMAND} counter {counter} continues both senders' sequences: "
                             'the rig can no longer tell which is the controller')
            self.error = self._contest
            return False
        return True

    def _contested(self, counter: int, now_s: float) -> bool:
        """While contested, whether to take a GearCommand: no, until one sequence alone has come.

        Once one counter sequence alone has come for ``sender_quiet_s``, it is the sender's,
        and this frame is taken.
        """
        senders = self.senders
        assert senders is not None
        last = self._contest_last
        if not (senders.follows(last, counter) or counter == last):
            self._one_since_s = now_s  # a break (a duplicate is none): two sequences still
        self._contest_last = counter
        if now_s - self._one_since_s < self.sender_quiet_s:
            self.counts['contested'] += 1
            self.contested_s = now_s
            return False
        self.contested_s, self._contest_last = 0.0, None
        senders.reset()
        senders.classify(counter, now_s)
        return True

    def take_contest(self) -> str:
        """Why the rig can no longer tell its controller's commands from another's, or ''.

        Given once per contested frame.
        """
        why, self._contest = self._contest, ''
        return why

    def sender_fault(self, now_s: float) -> tuple[int, str]:
        """GearStatus's FaultCause for the senders (0 for none) and a sentence for it."""
        if self._contest_last is not None or (
                self.contested_s and now_s - self.contested_s <= self.sender_quiet_s):
            return INDISTINGUISHABLE, ('two GearCommand senders the rig cannot tell apart: it '
                                       'idles on its own')
        if self.second_sender_s and now_s - self.second_sender_s <= self.sender_quiet_s:
            return SECOND_SENDER, (f'a second GearCommand sender on the bus: '
                                   f'{self.counts["second_sender"]} of its frames refused')
        if self.senders is not None and self.senders.two_at_once:
            self.senders.forget_other()  # quiet long enough: one sender again
        return 0, ''

    def check_timeout(self, now_s: float) -> bool:
        """True if the link has just timed out (once per silence)."""
        if self.timed_out or now_s - self.last_rx_s <= self.rx_timeout_s:
            return False
        self.timed_out = True
        self.counts['rx_timeouts'] += 1
        self.assembler.reset()
        self.counters.reset()
        if self.senders is not None:
            self.senders.reset()
        self.sample_clock.reset()
        return True

    def reset_counters(self) -> None:
        """Forget the E2E counters (after a reconnect)."""
        self.counters.reset()
        if self.senders is not None:
            self.senders.reset()

    # -- send ---------------------------------------------------------------------------------

    def encode(self, name: str, values: Mapping[str, float]) -> Frame | None:
        """Frame ``name`` with its next counter; None (counted as 'range') if it cannot be."""
        counter = self._tx_counter.get(name, 0)
        try:
            frame = self.codec.encode(name, values, counter)
        except FrameError as err:
            self.counts['range'] += 1
            self.error = str(err)
            return None
        self._tx_counter[name] = (counter + 1) % 16
        return frame

    def encode_state(self, state: RigState) -> list[Frame]:
        """The four frames of one sample, on one counter; [] (counted) if out of range."""
        counter = self._tx_counter.get('RigState', 0)
        try:
            frames = encode_state(self.codec, state, counter)
        except FrameError as err:
            self.counts['range'] += 1
            self.error = str(err)
            return []
        self._tx_counter['RigState'] = (counter + 1) % 16
        return frames

    def own_state(self) -> int:
        """The heartbeat State of this side now."""
        if self.bus_off:
            return FAULT
        if self.last_rx_s == 0.0:
            return STARTING
        dropped = self.dropped
        degraded = self.timed_out or dropped != self._drops_seen
        self._drops_seen = dropped
        return DEGRADED if degraded else RUNNING

    def heartbeat(self) -> Frame | None:
        """The next heartbeat frame of this side."""
        name = self.own_heartbeat
        frame = self.encode(name, {f'{name}_Alive': self._alive,
                                   f'{name}_State': self.own_state()})
        self._alive = (self._alive + 1) % 256
        return frame

    def gear_status(self, engaged: int, commanded: int | None, now_s: float, *,
                    fault: bool = False) -> Frame | None:
        """The rig side's GearStatus frame.

        Shifting while the engaged gear is not the commanded one.  A fault, and its cause:
        two senders the rig cannot tell apart or a second sender (:meth:`sender_fault`), the
        rig's fail-safe holding idle on its own (``fault``: the controller silent), or a
        command given and the link since timed out.
        """
        shifting = int(commanded is not None and commanded != engaged)
        cause, _ = self.sender_fault(now_s)
        if not cause and fault:
            cause = CONTROLLER_SILENT
        if not cause and commanded is not None and self.timed_out:
            cause = LINK_LOST
        return self.encode('GearStatus', {'EngagedGear': engaged, 'Shifting': shifting,
                                          'Fault': int(cause != 0), 'FaultCause': cause})

    def peer_description(self) -> str:
        """The other side's last heartbeat State, or 'never'."""
        return 'never' if self.peer_state is None else HEARTBEAT_STATES[self.peer_state]


class SampleGaps:
    """The largest gap between bridged samples, and where the time of its last sample went.

    Before the bridge's socket had it (the sender, the wire, the kernel), or after (the
    bridge's own thread).  Pure: the caller passes its clocks.

    ``add(now_ns, stamp_ns, rx_ns, wall_now_ns)``: the monotonic time of the publish, the
    sample's stamp and the kernel's receive time of its last frame (both on the wall clock, 0
    if not known) and the wall clock now.
    """

    def __init__(self) -> None:
        self.worst_ns = 0
        #: For the sample that ended the worst gap: stamp to kernel receipt, receipt to publish.
        self.upstream_ns = 0
        self.in_bridge_ns = 0
        self._last_ns = 0

    def add(self, now_ns: int, stamp_ns: int, rx_ns: int, wall_now_ns: int) -> None:
        """One bridged sample."""
        if self._last_ns and now_ns - self._last_ns > self.worst_ns:
            self.worst_ns = now_ns - self._last_ns
            self.upstream_ns = rx_ns - stamp_ns if rx_ns else 0
            self.in_bridge_ns = wall_now_ns - rx_ns if rx_ns else 0
        self._last_ns = now_ns

    def pause(self) -> None:
        """The link timed out: the silence that follows is not a gap between samples."""
        self._last_ns = 0

    def describe(self) -> str:
        """For /diagnostics: the gap, and its last sample's time before and in the bridge."""
        return (f'{self.worst_ns * 1e-6:.2f} ms (its last sample: {self.upstream_ns * 1e-6:.2f}'
                f' ms from its stamp to the socket, {self.in_bridge_ns * 1e-6:.2f} ms in the '
                'bridge)')

