"""can_bridge: the rig's topics on CAN frames described by config/rbla_rig.dbc (python-can).

``side: controller`` runs beside mode_controller: rig-state frames -> joint_states, gear-status
frames -> derailleur/engaged, derailleur/gear -> gear-command frames (cyclic, and at once on a
change).  ``side: rig`` is its mirror image and stands in for the rig's microcontroller, so that
plant_emulator can sit behind a real CAN hop.

Every received frame is checked (DLC, known ID, E2E profile 2 CRC and counter) before it is
acted on; failures are dropped and counted per kind on /diagnostics.  Each side also sends a
heartbeat and reports the other side's.
"""

from __future__ import annotations

from dataclasses import astuple
import math
import os
import signal
import sys
import threading
import time
from typing import Any, TYPE_CHECKING

import can
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, UInt8

from rbla_ros import graph
from rbla_ros.can.bus import open_bus, OPEN_ERRORS, shutdown_quietly
from rbla_ros.can.codec import CanCodec, Frame, RigState, STATE_FRAMES
from rbla_ros.can.link import CanLink, DROP_KINDS, INDISTINGUISHABLE, SampleGaps, SECOND_SENDER
from rbla_ros.control import realtime
from rbla_ros.control.timing import BlockedCalls
from rbla_ros.errors import check_injected, injected_fault
from rbla_ros.nodes.commander import CommandInput, worse
from rbla_ros.nodes.common import (
    AS_THE_PROCESS,
    clock_ns,
    current_values,
    declare_all,
    DIAGNOSTICS_QOS,
    guarded_thread,
    joint_state,
    LATCHED_QOS,
    live_view_readers,
    log_summary,
    one_below,
    request_realtime,
    run,
    STATE_QOS,
    status,
    SWITCH_INTERVAL_S,
    take_queued,
    ThreadGuard,
    ThreadScheduling,
)
from rbla_ros.nodes.managed import ManagedNode
from rbla_ros.params import settings
from rbla_ros.params.paths import config_file
from rbla_ros.params.settings import BridgeSettings, RealtimeSettings
from rbla_ros.params.specs import CAN_BRIDGE_PARAMS

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.parameter import Parameter

#: Signals held back while a frame is sent and logged (see ``_send_frame``).
QUIET_SIGNALS = {signal.SIGINT, signal.SIGTERM}
#: The other side's heartbeat is lost after this many of its DBC cycles without one.
HEARTBEAT_LOSS_CYCLES = 3
#: Queued joint_states samples taken per wake-up on the rig side (see ``take_queued``).
DRAIN = 64
#: Name of the receive thread (also what RBLA_FAIL_THREAD names to inject a fault).
RX_THREAD = 'can_rx'


class CanBridge(ThreadGuard, ManagedNode):
    """Maps topics to DBC frames and back; never acts on a frame that fails a check.

    A managed node (:mod:`.managed`): configure opens the bus and starts the receive thread;
    activate lets frames and topics through; deactivate sends the derailleur to idle (the
    controller side a GearCommand frame, the rig side derailleur/gear) and then sends and
    publishes nothing, the bus kept open and every frame still checked and counted; cleanup
    closes the bus.
    """

    _link: CanLink

    def __init__(self, *, context: Context | None = None, name: str = 'can_bridge',
                 namespace: str | None = None,
                 parameter_overrides: list[Parameter] | None = None) -> None:
        super().__init__(name, context=context, namespace=namespace,
                         parameter_overrides=parameter_overrides)
        declare_all(self, CAN_BRIDGE_PARAMS, managed=True)
        self._diag_pub = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS, DIAGNOSTICS_QOS)
        period = float(self.get_parameter('diagnostics_period_s').value)
        self._diag_timer = self.create_timer(period, self._publish_diagnostics,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._made = False  # configure has run once (there is a link and counts to report)
        self._rx_thread: threading.Thread | None = None
        self._bus: can.BusABC | None = None
        self._raw_log: can.Listener | None = None
        self.lock_parameters()
        self.autostart()

    def configure(self) -> None:
        """Check the parameters and the DBC, open the bus, start the receive thread."""
        v = current_values(self, CAN_BRIDGE_PARAMS)
        s = settings.build(BridgeSettings, v)
        self._side, self._idle_gear = s.side, s.idle_gear
        dbc = s.dbc_file or str(config_file('rbla_rig.dbc'))
        codec = CanCodec(dbc)  # a ConfigError names dbc_file
        self._rx_timeout = s.rx_timeout_s
        self._link = CanLink(codec, self._side, rx_timeout_s=self._rx_timeout,
                             counter_tolerance=s.counter_tolerance)
        self._made = True
        self._bus_args: dict[str, Any] = {'interface': s.interface, 'channel': s.channel}
        if s.bitrate:
            self._bus_args['bitrate'] = s.bitrate
        self._tx_period = s.tx_period_s
        self._backoff = (s.reconnect_min_s, s.reconnect_max_s)
        self._raw_log_path = s.raw_log
        self._kernel_filters = s.kernel_filters
        self._peer_fault = 0
        self._peer_cause = 0  # GearStatus FaultCause (the DBC's VAL_ table)
        self._reported: dict[str, int] = {}
        self._gaps = SampleGaps()
        self._frame_rx_ns = 0  # the kernel's receive time of the frame in hand [wall ns]
        #: Time the receive thread lost inside DDS publish calls (see BlockedCalls).
        self._dds = BlockedCalls()
        self._bus_lock = threading.Lock()
        self._log_lock = threading.Lock()  # the RX thread and the executor both log
        # Both threads send too (the executor its event frames, the RX thread the cyclic
        # ones): a frame's send and its log line go together, so the log is in bus order.
        self._tx_lock = threading.Lock()
        self._counts = {'tx_errors': 0, 'reconnects': 0, 'published': 0, 'peer_faults': 0,
                        'connect_failures': 0, 'clock_reanchors': 0}
        self._gear: int | None = None
        self._engaged: int | None = None
        self._shifting = 0
        self._demand = 0.0
        self._last_demand: float | None = None
        # The receive thread alone takes realtime_priority (SCHED_FIFO, in _rx_loop); the rest
        # of the process, DDS's threads among them, runs one below under SCHED_RR.  At one
        # priority a DDS thread that spins held the receive thread off its CPU for a whole
        # 100 ms round-robin slice (docs/benchmarks.md, fourth stop, run 5).
        wanted = settings.build(RealtimeSettings, v)
        self._rx_priority = wanted.realtime_priority
        self._grant = request_realtime(self, one_below(wanted))
        self._rx_scheduling: ThreadScheduling | None = None
        self._min_readers = s.start_subscribers
        self._released = self._side == 'rig'
        self._commands: CommandInput | None = None
        pub, sub, own = self.create_lifecycle_publisher, self.create_subscription, self.owned
        if self._side == 'controller':
            self._js_pub = own(pub(JointState, graph.JOINT_STATES, STATE_QOS))
            self._demand_pub = own(pub(Float64, graph.DEMAND, STATE_QOS))
            self._engaged_pub = own(pub(UInt8, graph.ENGAGED, LATCHED_QOS))
            self._commands = CommandInput(self, self._on_gear,
                                          on_change=self._publish_diagnostics)
            own(self._commands.subscription)
            self._js = joint_state([graph.AXLE, graph.SPRING, graph.HANDLE, graph.DERAILLEUR])
        else:
            self._gear_pub = own(pub(UInt8, graph.GEAR, LATCHED_QOS))
            self._state_sub = own(sub(JointState, graph.JOINT_STATES, self._on_state, STATE_QOS))
            own(sub(UInt8, graph.ENGAGED, self._on_engaged, LATCHED_QOS))
            own(sub(Float64, graph.DEMAND, self._on_demand, STATE_QOS))
        self._diag_timer.timer_period_ns = int(s.diagnostics_period_s * 1e9)
        self._heartbeat_period = s.heartbeat_period_s
        self._peer_cycle_s = self._link.codec.cycle_time_s(self._link.peer_heartbeat) or 0.1
        # The receive thread and the executor share the GIL: at CPython's default 5 ms switch
        # interval a frame can wait that long behind a callback.
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        self._running = True
        if not self._connect():
            self.get_logger().warning(f'{self._link.error}; retrying with backoff')
        self._rx_thread = guarded_thread(self, self._rx_loop, RX_THREAD, self._on_failure)
        self.get_logger().info(f'can bridge, side {self._side}, {self._bus_args}, DBC {dbc}')

    def deactivate(self) -> None:
        """The derailleur to idle once more, then silence; the bus stays open."""
        self._gear = self._idle_gear
        if self._side == 'controller':
            self._send(self._link.encode('GearCommand', {'GearIndex': self._idle_gear}))
        else:
            self._gear_pub.publish(UInt8(data=self._idle_gear))
        # Under the send lock: a frame the receive thread is making now goes out before this
        # returns, or not at all (it checks again under the lock).
        with self._tx_lock:
            self.active = False
        self._gaps.pause()  # the silence is the operator's, not a gap in the stream

    def release(self) -> None:
        """Stop the receive thread, close the bus and the raw log."""
        self._running = False
        if self._rx_thread is not None and self._rx_thread.is_alive():
            self._rx_thread.join(timeout=1.0)
        self._rx_thread = None
        if self._made:
            self._drop_bus('closed')
        if self._raw_log is not None:
            with self._log_lock:
                self._raw_log.stop()
            self._raw_log = None

    # -- bus --------------------------------------------------------------------------------

    def _connect(self) -> bool:
        try:
            bus = open_bus(self._bus_args, self._link.codec, kernel_filters=self._kernel_filters)
        except OPEN_ERRORS as err:
            self._link.error = f'cannot open {self._bus_args}: {err}'
            self._counts['connect_failures'] += 1
            return False
        if self._raw_log_path and self._raw_log is None:  # a reconfigure appends to it
            self._raw_log = can.Logger(self._raw_log_path,
                                       append=os.path.exists(self._raw_log_path))
        with self._bus_lock:
            self._bus = bus
        self._link.error = ''
        return True

    def _drop_bus(self, why: str) -> None:
        with self._bus_lock:
            bus, self._bus = self._bus, None
        shutdown_quietly(bus)
        self._link.error = why
        self._link.reset_counters()
        if self._running:
            self.get_logger().warning(f'{why}; reconnecting with backoff')

    def _send(self, frame: Frame | None) -> None:
        if frame is not None:
            self._send_frame(frame.frame_id, frame.data)

    def _send_frame(self, frame_id: int, data: bytes) -> None:
        message = can.Message(timestamp=time.time(), arbitration_id=frame_id, data=data,
                              is_extended_id=False, is_rx=False,
                              channel=self._bus_args['channel'])
        if not self.active:
            return  # inactive (lifecycle): nothing goes on the bus (checked again below)
        with self._bus_lock:
            bus = self._bus
        if bus is None:
            self._counts['tx_errors'] += 1
            return
        # With a raw log, a frame on the bus and its line in the log go together: SIGINT and
        # SIGTERM wait until both are done (the interrupt they raise could otherwise land
        # between the two, and the log would miss the last frame sent).
        logging = self._raw_log is not None
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, QUIET_SIGNALS) if logging else None
        try:
            with self._tx_lock:
                if not self.active:  # deactivate went quiet while this frame was made
                    return
                try:
                    bus.send(message, timeout=0.01)
                except (can.CanError, OSError) as err:
                    self._counts['tx_errors'] += 1
                    self._drop_bus(f'send failed: {err}')
                    return
                self._link.counts['tx_frames'] += 1
                self._log(message)
        finally:
            if mask is not None:
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)

    def _log(self, message: can.Message) -> None:
        if self._raw_log is not None:
            with self._log_lock:
                self._raw_log.on_message_received(message)

    def _rx_loop(self) -> None:
        """Receive, and send the cyclic frames when they are due.

        The cyclic gear command (or gear status) and the heartbeat go out from this thread, on
        its own clock: as executor timers they would wake the executor 110 times a second, and
        each wake-up of rclpy's executor costs hundreds of microseconds.
        """
        with self._log_lock:
            self._rx_scheduling = ThreadScheduling(self, self._rx_priority, self._grant,
                                                   'receive thread')
        delay = self._backoff[0]
        started, fail_after = time.monotonic(), injected_fault(RX_THREAD)
        next_cyclic = next_beat = started
        while self._running:
            check_injected(RX_THREAD, started, fail_after)
            now = time.monotonic()
            if now >= next_cyclic:
                next_cyclic = max(next_cyclic + self._tx_period, now)
                if self.active:  # inactive: not even encoded (the E2E counters stand still)
                    self._cyclic()
            if now >= next_beat:
                next_beat = max(next_beat + self._heartbeat_period, now)
                if self.active:
                    self._heartbeat()
            with self._bus_lock:
                bus = self._bus
            if bus is None:
                self._check_timeout()
                time.sleep(delay)
                if self._connect():
                    self._counts['reconnects'] += 1
                    delay = self._backoff[0]
                    self.get_logger().info(f'bus open again: {self._bus_args}')
                else:
                    delay = min(2 * delay, self._backoff[1])
                continue
            try:
                message = bus.recv(timeout=max(min(next_cyclic, next_beat) - now, 0.0))
            except (can.CanError, OSError) as err:
                if bus is self._bus:  # not one that a failed send has just closed
                    self._drop_bus(f'receive failed: {err}')
                continue
            if message is None:
                self._check_timeout()
                continue
            if self._link.is_echo(message.arbitration_id, error_frame=message.is_error_frame):
                continue
            self._log(message)
            self._on_frame(message)
            self._check_timeout()

    def _check_timeout(self) -> None:
        self._link.check_timeout(time.monotonic())

    # -- frames -> topics ---------------------------------------------------------------------

    def _on_frame(self, message: can.Message) -> None:
        self._frame_rx_ns = round(message.timestamp * 1e9) if message.timestamp else 0
        got = self._link.receive(message.arbitration_id, bytes(message.data), time.monotonic(),
                                 error_frame=message.is_error_frame)
        if got is None or not self.active:  # inactive: checked and counted, not acted on
            return
        name, values = got.name, got.values
        if name in STATE_FRAMES:
            state = self._link.assembler.add(name, values)
            if state is not None:
                self._publish_state(state)
        elif name == 'GearStatus':
            if values['Fault'] and not self._peer_fault:
                self._counts['peer_faults'] += 1
            self._peer_fault = int(values['Fault'])
            self._peer_cause = int(values['FaultCause'])
            self._shifting = int(values['Shifting'])
            engaged = int(values['EngagedGear'])
            if engaged != self._engaged:
                self._engaged = engaged
                self._dds.call(self._engaged_pub.publish, UInt8(data=engaged))
        elif name == 'GearCommand':
            gear = int(values['GearIndex'])
            if gear != self._gear:
                self._gear = gear
                self._dds.call(self._gear_pub.publish, UInt8(data=gear))

    def _sample_bridged(self, stamp_ns: int, rx_ns: int) -> None:
        if self._link.timed_out:
            self._gaps.pause()
        self._gaps.add(time.monotonic_ns(), stamp_ns, rx_ns, time.time_ns())

    def _publish_state(self, s: RigState) -> None:
        js = self._js
        now_ns = clock_ns(self)
        stamp = self._link.sample_clock.stamp_ns(s.sample_time_us, now_ns)
        js.header.stamp.sec, js.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        # The derailleur joint: the last GearStatus (NaN until one has arrived).
        engaged = math.nan if self._engaged is None else float(self._engaged)
        pos, vel, eff = js.position, js.velocity, js.effort  # filled in place
        pos[0], pos[1], pos[2], pos[3] = s.axle_angle, s.spring_angle, s.axle_angle, engaged
        vel[0], vel[1], vel[2], vel[3] = (s.axle_speed, s.spring_speed, s.axle_speed,
                                          float(self._shifting))
        eff[0], eff[1], eff[2] = s.axle_torque, s.spring_torque, s.handle_torque
        self._dds.call(self._js_pub.publish, js)
        self._counts['published'] += 1
        self._sample_bridged(stamp, self._frame_rx_ns)
        if s.demand != self._last_demand:
            self._last_demand = s.demand
            self._dds.call(self._demand_pub.publish, Float64(data=s.demand))

    # -- topics -> frames ---------------------------------------------------------------------

    def _on_gear(self, gear: int) -> None:
        """A command from the commander (the gate dropped everyone else's)."""
        changed = gear != self._gear
        self._gear = gear
        if changed and self._may_command():
            self._send(self._link.encode('GearCommand', {'GearIndex': self._gear}))

    def _may_command(self) -> bool:
        """Controller side: gear commands wait for ``start_subscribers`` joint_states readers.

        A rig that is held until its first command then starts with everyone listening.
        """
        if not self._released:
            wanted = self._min_readers + live_view_readers(self, graph.JOINT_STATES)
            self._released = self._js_pub.get_subscription_count() >= wanted
        return self._released

    def _on_engaged(self, msg: UInt8) -> None:
        changed = msg.data != self._engaged
        self._engaged = int(msg.data)
        if changed:
            self._send_status()

    def _send_status(self) -> None:
        if self._engaged is not None:
            self._send(self._link.gear_status(self._engaged, self._gear, time.monotonic()))

    def _heartbeat(self) -> None:
        self._send(self._link.heartbeat())

    def _on_demand(self, msg: Float64) -> None:
        self._demand = float(msg.data)

    def _on_state(self, msg: JointState) -> None:
        self._bridge_state(msg)
        for queued, _ in take_queued(self._state_sub, DRAIN):
            self._bridge_state(queued)

    def _bridge_state(self, msg: JointState) -> None:
        try:
            axle, spring = msg.name.index(graph.AXLE), msg.name.index(graph.SPRING)
        except ValueError:
            self._link.counts['range'] += 1
            return
        handle = msg.name.index(graph.HANDLE) if graph.HANDLE in msg.name else None
        state = RigState(axle_speed=msg.velocity[axle], spring_angle=msg.position[spring],
                         axle_torque=msg.effort[axle], axle_angle=msg.position[axle],
                         spring_torque=msg.effort[spring], spring_speed=msg.velocity[spring],
                         handle_torque=msg.effort[handle] if handle is not None else 0.0,
                         demand=self._demand,
                         sample_time_us=(msg.header.stamp.sec * 1_000_000
                                         + msg.header.stamp.nanosec // 1000))
        if not all(math.isfinite(x) for x in astuple(state)):
            self._link.counts['range'] += 1
            return
        for frame in self._link.encode_state(state):
            self._send_frame(frame.frame_id, frame.data)
        self._sample_bridged(state.sample_time_us * 1000, 0)

    def _cyclic(self) -> None:
        if self._side == 'controller':
            if self._gear is not None and self._may_command():
                self._send(self._link.encode('GearCommand', {'GearIndex': self._gear}))
        else:
            self._send_status()

    # -- diagnostics --------------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        if not self.configured:  # unconfigured, or a transition failed
            self._diag_pub.publish(status(self, *self.lifecycle_status()))
            return
        link = self._link
        dropped = link.dropped
        peer_age = time.monotonic() - link.peer_seen_s if link.peer_seen_s else None
        if self._failure is not None:
            level, text = DiagnosticStatus.ERROR, str(self._failure)
        elif not self.active:
            level, text = DiagnosticStatus.OK, 'inactive (lifecycle): nothing sent or published'
        elif self._bus is None or link.timed_out:
            level, text = DiagnosticStatus.ERROR, (link.error or
                                                  f'nothing received for {self._rx_timeout} s')
        elif link.bus_off:
            level, text = DiagnosticStatus.ERROR, 'bus-off'
        elif link.senders is not None and link.sender_fault(time.monotonic())[0]:
            level, text = DiagnosticStatus.ERROR, link.sender_fault(time.monotonic())[1]
        elif self._peer_fault and self._peer_cause in (SECOND_SENDER, INDISTINGUISHABLE):
            level, text = DiagnosticStatus.ERROR, (
                'the rig refuses GearCommand frames: a second sender on the bus (ours are '
                'still taken)' if self._peer_cause == SECOND_SENDER else
                'the rig refuses GearCommand frames: two senders on the bus that it cannot '
                'tell apart, so it idles on its own')
        elif self._peer_fault or link.peer_state == 3:
            cause = link.fault_causes.get(self._peer_cause, '') if self._peer_cause else ''
            level, text = DiagnosticStatus.WARN, ('the other side reports a fault'
                                                  + (f': {cause}' if cause else ''))
        elif peer_age is not None and peer_age > HEARTBEAT_LOSS_CYCLES * self._peer_cycle_s:
            level, text = DiagnosticStatus.WARN, (f'{link.peer_heartbeat} silent for '
                                                  f'{peer_age:.2f} s')
        elif dropped or link.counts['bus_off']:
            level, text = DiagnosticStatus.WARN, f'{dropped} frames dropped'
        else:
            level, text = DiagnosticStatus.OK, 'ok'
        self._counts['clock_reanchors'] = link.sample_clock.reanchors
        counts = link.counts | self._counts
        new = {k: counts[k] - self._reported.get(k, 0) for k in DROP_KINDS + ('rx_timeouts',)}
        if any(new.values()):
            self.get_logger().warning(
                'dropped since the last report: '
                + ', '.join(f'{n} {k}' for k, n in new.items() if n)
                + (f' (last error: {link.error})' if link.error else ''))
            self._reported = dict(counts)
        values: dict[str, object] = {**counts, **self.lifecycle_values()}
        values['incomplete_samples'] = link.incomplete_samples
        values['peer_heartbeat'] = link.peer_description()
        values['peer_heartbeat_age_s'] = 'never' if peer_age is None else f'{peer_age:.3f}'
        values['max_sample_gap_ms'] = f'{self._gaps.worst_ns * 1e-6:.2f}'
        values['max_sample_gap'] = self._gaps.describe()
        values['middleware_blocked_max_ms'] = f'{self._dds.worst_ns * 1e-6:.1f}'
        values['middleware_stalls'] = self._dds.stalls
        values['gc_slowed_publishes'] = self._dds.gc_slowed
        values['scheduling'] = self._grant.describe()
        values['receive_thread_scheduling'] = self._rx_described()
        values['gc_pauses'] = realtime.GC.describe()
        if self._side == 'controller':
            values['rig_shifting'] = self._shifting
            values['rig_fault'] = self._peer_fault
            values['rig_fault_cause'] = link.fault_causes.get(self._peer_cause, 'unknown')
        if self._commands is not None and self.active and self._failure is None:
            gate = self._commands.report()
            level, text = worse(level, text, gate)
            values.update(gate[2])
        self._diag_pub.publish(status(self, level, text, values))

    def _rx_described(self) -> str:
        return AS_THE_PROCESS if self._rx_scheduling is None else self._rx_scheduling.describe()

    def report_now(self) -> None:
        """/diagnostics now (the error state's reason)."""
        self._publish_diagnostics()

    def destroy_node(self) -> None:
        """Log the figures, shut down (idle, then the bus and the raw log closed)."""
        if self._made:
            log_summary(self, {'dropped': self._link.dropped,
                               'rx_timeouts': self._link.counts['rx_timeouts'],
                               'max_sample_gap_ms': f'{self._gaps.worst_ns * 1e-6:.2f}',
                               'max_sample_gap': self._gaps.describe(),
                               'middleware_blocked_max_ms': f'{self._dds.worst_ns * 1e-6:.1f}',
                               'middleware_stalls': self._dds.stalls,
                               'scheduling': self._grant.describe(),
                               'receive_thread_scheduling': self._rx_described(),
                               'failure': str(self._failure) if self._failure else 'none'})
        self.finish()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``can_bridge``."""
    return run(CanBridge, args)


if __name__ == '__main__':
    raise SystemExit(main())
