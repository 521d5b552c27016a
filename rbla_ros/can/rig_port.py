"""The emulated rig's own CAN port: the plant puts its frames on the bus as the rig firmware would.

Everything runs in the plant's timing thread, once per tick, with no ROS hop and no thread of
its own: the gear commands queued on the bus are taken without blocking, the model steps, and
the sample goes out as the four RigState frames.  GearStatus follows the DBC's cycle and goes out
at once when the engaged gear changes; the heartbeat follows its cycle.  The checks, counters
and heartbeat states are :class:`rbla_ros.can.link.CanLink`'s, the same as ``can_bridge``'s.
A bus that fails is closed and reopened once a second, and the plant keeps running meanwhile.

With a fault schedule attached (:meth:`RigCanPort.attach_faults`), every frame goes out
through :class:`rbla_ros.faults.bus.BusFaults` (lost, delayed, duplicated, reordered,
corrupted), delayed frames and the babbler's go out on each tick, and while bus-off the port
neither sends nor acts on what it receives.
"""

from __future__ import annotations

from typing import Any, Protocol

import can

from rbla_ros.can.bus import open_bus, OPEN_ERRORS, shutdown_quietly
from rbla_ros.can.codec import CanCodec, Frame, RigState
from rbla_ros.can.failsafe import FAILSAFE_HOLDING, RigFailSafe, SENDER_FAULT
from rbla_ros.can.link import CanLink
from rbla_ros.errors import ConfigError
from rbla_ros.faults.bus import BusFaults, BusFrame
from rbla_ros.faults.injector import FaultInjector
from rbla_ros.params.paths import config_file
from rbla_ros.params.settings import CanPortSettings

#: Most frames taken from the bus per tick.
POLL_LIMIT = 32
#: Wait between attempts to reopen a failed bus [s].
REOPEN_S = 1.0
#: Longest wait for room to send one frame [s]: the rig's tick must go on.
SEND_TIMEOUT_S = 0.001


def _send_frame(bus: can.BusABC, frame_id: int, data: bytes) -> None:
    """One standard-ID data frame on ``bus``, waiting at most ``SEND_TIMEOUT_S``.

    Raises:
        can.CanError or OSError if it could not be sent.

    """
    bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False),
             timeout=SEND_TIMEOUT_S)


class PlantSide(Protocol):
    """What the port needs from the plant node."""

    def apply_gear_command(self, gear: int) -> None:
        """A gear command that passed every check."""

    def rig_sample(self) -> tuple[RigState, int]:
        """The current sample, and the engaged gear."""

    @property
    def model_time_s(self) -> float:
        """The plant's model time [s] (the fault schedule's clock)."""

    def get_logger(self) -> Any:
        """The node's logger."""


class RigCanPort:
    """The plant's frames on a python-can bus; see the module docstring."""

    def __init__(self, codec: CanCodec, bus_args: dict[str, Any], *,
                 rx_timeout_s: float) -> None:
        """Raises ConfigError naming ``dbc_file`` if the DBC lacks a cycle time it needs."""
        self.link = CanLink(codec, 'rig', rx_timeout_s=rx_timeout_s)
        self.bus_args = bus_args
        self.state_cycle_s = codec.cycle_time_s('RigStateA')
        self._status_cycle_s = codec.cycle_time_s('GearStatus')
        self._heartbeat_cycle_s = codec.cycle_time_s('RigHeartbeat')
        for name, cycle in (('RigStateA', self.state_cycle_s),
                            ('GearStatus', self._status_cycle_s),
                            ('RigHeartbeat', self._heartbeat_cycle_s)):
            if cycle <= 0:
                raise ConfigError('dbc_file', f'{name} has no GenMsgCycleTime')
        self._bus: can.BusABC | None = None
        #: A second node's connection to the bus (the second_sender fault), opened with it.
        self._intruder: can.BusABC | None = None
        self._now_s = 0.0
        self._next_open_s = 0.0
        self._next_status_s = 0.0
        self._next_heartbeat_s = 0.0
        self._commanded: int | None = None
        self._engaged: int | None = None
        self.counts = {'tx_errors': 0, 'bus_opens': 0, 'bus_failures': 0}
        self.error = ''
        self._names = {frame_id: m.name for frame_id, m in codec.by_id.items()}
        self.faults: BusFaults | None = None
        #: The rig's own fail-safe (None: the port follows every valid command).
        self.failsafe: RigFailSafe | None = None

    def attach_faults(self, injector: FaultInjector) -> None:
        """Send every frame through the bus faults of ``injector``'s schedule."""
        codec = self.link.codec

        def reencode(frame: BusFrame, counter: int) -> BusFrame:
            return BusFrame(frame.name, frame.frame_id,
                            codec.with_counter(frame.name, frame.data, counter))

        def encode(name: str, values: dict[str, float], counter: int) -> BusFrame:
            frame = codec.encode(name, values, counter)
            return BusFrame(name, frame.frame_id, frame.data)

        schedule = injector.schedule
        faults = BusFaults(schedule.faults, schedule.seed, protected=codec.protected,
                           reencode=reencode, encode=encode)
        self.faults = faults if faults else None
        injector.external = faults.affected  # the live counts, read when a report is made

    @classmethod
    def from_settings(cls, s: CanPortSettings) -> RigCanPort:
        """The port the plant's ``can_*`` and ``dbc_file`` parameters describe.

        Raises:
            ConfigError: naming ``dbc_file`` for a DBC that cannot be loaded.

        """
        dbc = s.dbc_file or str(config_file('rbla_rig.dbc'))
        codec = CanCodec(dbc)  # a ConfigError names dbc_file
        bus_args: dict[str, Any] = {'interface': s.can_interface, 'channel': s.can_channel}
        if s.can_bitrate:
            bus_args['bitrate'] = s.can_bitrate
        return cls(codec, bus_args, rx_timeout_s=s.can_rx_timeout_s)

    # -- the bus ------------------------------------------------------------------------------

    def _open(self, plant: PlantSide, now_s: float) -> can.BusABC | None:
        if self._bus is not None or now_s < self._next_open_s:
            return self._bus
        try:
            bus = open_bus(self.bus_args, self.link.codec, kernel_filters=True)
        except OPEN_ERRORS as err:
            self._fail(plant, now_s, f'cannot open {self.bus_args}: {err}')
            return None
        self._bus = bus
        self.counts['bus_opens'] += 1
        self.error = ''
        if self.faults is not None and self.faults.has_second_sender and self._intruder is None:
            try:
                self._intruder = open_bus(self.bus_args, self.link.codec, kernel_filters=True)
            except OPEN_ERRORS as err:
                plant.get_logger().warning(f'the second sender cannot open the bus: {err}')
        return bus

    def _fail(self, plant: PlantSide, now_s: float, why: str) -> None:
        bus, self._bus = self._bus, None
        shutdown_quietly(bus)
        self.counts['bus_failures'] += 1
        self.link.reset_counters()
        self._next_open_s = now_s + REOPEN_S
        if why != self.error:
            plant.get_logger().warning(f'{why}; trying again every {REOPEN_S:g} s')
        self.error = why

    def _send(self, plant: PlantSide, frame: Frame | None, now_s: float) -> None:
        faults = self.faults
        if frame is None or self._bus is None:
            return
        if faults is None:
            self._put(plant, frame, now_s)
            return
        name = self._names.get(frame.frame_id, '')
        for out in faults.send(plant.model_time_s, now_s,
                               BusFrame(name, frame.frame_id, frame.data)):
            self._put(plant, Frame(out.frame_id, out.data), now_s)

    def _put(self, plant: PlantSide, frame: Frame, now_s: float) -> None:
        bus = self._bus
        if bus is None:
            return
        try:
            _send_frame(bus, frame.frame_id, frame.data)
        except (can.CanError, OSError) as err:
            self.counts['tx_errors'] += 1
            self._fail(plant, now_s, f'send failed: {err}')
            return
        self.link.counts['tx_frames'] += 1

    def _intrude(self, plant: PlantSide, frame: BusFrame) -> None:
        """One frame of the second sender, on its own connection.

        A failed send closes that connection: the fault's frames stop, the rig's bus goes on.
        """
        intruder = self._intruder
        if intruder is None:
            return
        try:
            _send_frame(intruder, frame.frame_id, frame.data)
        except (can.CanError, OSError) as err:
            plant.get_logger().warning(f'the second sender stops: send failed: {err}')
            self._intruder = None
            shutdown_quietly(intruder)

    # -- once per tick ------------------------------------------------------------------------

    def poll(self, plant: PlantSide, now_s: float) -> None:
        """Take the frames queued on the bus (without waiting) and act on the gear commands."""
        self._now_s = now_s
        bus = self._open(plant, now_s)
        deaf = self.faults is not None and self.faults.silent(plant.model_time_s)
        for _ in range(POLL_LIMIT):
            if bus is None:
                break
            try:
                message = bus.recv(timeout=0.0)
            except (can.CanError, OSError) as err:
                self._fail(plant, now_s, f'receive failed: {err}')
                break
            if message is None:
                break
            if deaf:
                continue  # bus-off: what arrives is never seen
            if self.link.is_echo(message.arbitration_id, error_frame=message.is_error_frame):
                continue
            beat = self.link.peer_seen_s
            got = self.link.receive(message.arbitration_id, bytes(message.data), now_s,
                                    error_frame=message.is_error_frame)
            safe = self.failsafe
            if safe is not None and self.link.peer_seen_s != beat:
                safe.heard_heartbeat(now_s)
            contest = self.link.take_contest()
            if contest and safe is not None and safe.contested(now_s, contest):
                plant.get_logger().warning(f'fail-safe: derailleur to idle ({contest})')
                self._commanded = safe.config.idle_gear
                plant.apply_gear_command(safe.config.idle_gear)
            if got is not None and got.name == 'GearCommand':
                gear = int(got.values['GearIndex'])
                if safe is not None:
                    safe.heard_command(now_s)
                    if not safe.allow(gear, plant.rig_sample()[0].spring_angle):
                        continue
                self._commanded = gear
                plant.apply_gear_command(gear)
        self.link.check_timeout(now_s)

    def send_state(self, plant: PlantSide, now_s: float) -> None:
        """The sample of this tick, and GearStatus and the heartbeat when they are due."""
        if self._bus is None:
            return
        faults = self.faults
        if faults is not None:
            t_s = plant.model_time_s
            extra = faults.due(now_s) + faults.babble(t_s, now_s)
            for out in ([] if faults.silent(t_s) else extra):
                self._put(plant, Frame(out.frame_id, out.data), now_s)
            for out in faults.second_sender(t_s, now_s):  # another node: its own connection
                self._intrude(plant, out)
        state, engaged = plant.rig_sample()
        safe = self.failsafe
        if safe is not None:
            forced = safe.tick(now_s, state.spring_angle, engaged)
            if forced is not None and forced != self._commanded:
                plant.get_logger().warning(f'fail-safe: derailleur to idle ({safe.describe()})')
                self._commanded = forced
                plant.apply_gear_command(forced)
        for frame in self.link.encode_state(state):
            self._send(plant, frame, now_s)
        if engaged != self._engaged or now_s >= self._next_status_s:
            self._engaged = engaged
            self._next_status_s = now_s + self._status_cycle_s
            self._send(plant, self.link.gear_status(
                engaged, self._commanded, now_s, fault=safe is not None and safe.active), now_s)
        if now_s >= self._next_heartbeat_s:
            self._next_heartbeat_s = now_s + self._heartbeat_cycle_s
            self._send(plant, self.link.heartbeat(), now_s)

    def diagnostics(self) -> dict[str, object]:
        """The port's counts for the plant's /diagnostics, each key prefixed with ``can_``."""
        values: dict[str, object] = {f'can_{k}': v for k, v in self.link.counts.items()}
        values.update({f'can_{k}': v for k, v in self.counts.items()})
        values['can_link'] = ('timed out' if self.link.timed_out else 'up')
        values['can_peer_heartbeat'] = self.link.peer_description()
        values['can_error'] = self.error or 'none'
        values[SENDER_FAULT] = self.link.sender_fault(self._now_s)[1]
        if self.failsafe is not None:
            values['can_failsafe'] = self.failsafe.describe()
            values[FAILSAFE_HOLDING] = self.failsafe.active
            values['can_failsafe_trips'] = self.failsafe.trips
        return values

    def close(self) -> None:
        """Close the bus (and the second sender's connection); idempotent."""
        bus, self._bus = self._bus, None
        if bus is not None:
            bus.shutdown()
        intruder, self._intruder = self._intruder, None
        shutdown_quietly(intruder)
