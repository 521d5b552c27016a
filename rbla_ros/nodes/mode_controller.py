"""mode_controller: chooses the derailleur gear with the core RB / idle / LA policy."""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header, String, UInt8
from std_srvs.srv import Trigger

from rbla_ros import graph
from rbla_ros.control import realtime
from rbla_ros.control.commander import endpoint_node
from rbla_ros.control.lockstep import Pair, StampPairer
from rbla_ros.control.policy import Decision, FAULT_REASONS, ModePolicy, PolicyInput, Reason
from rbla_ros.control.samples import JointReader
from rbla_ros.control.supervision import Detection, Sample, Supervisor
from rbla_ros.control.watchdog import FOREIGN_STAMP_NS, Staleness, StalenessWatchdog, Taken
from rbla_ros.errors import ConfigError
from rbla_ros.model.drivetrain import Mode
from rbla_ros.model.vehicle import VehicleConfig
from rbla_ros.nodes.common import (
    clock_ns,
    declare_all,
    declare_model,
    DIAGNOSTICS_QOS,
    LATCHED_QOS,
    log_summary,
    one_below,
    plain,
    request_realtime,
    run,
    stamp_ns,
    STATE_QOS,
    status,
    take_queued,
    ThreadScheduling,
    Unconvertible,
)
from rbla_ros.params import settings
from rbla_ros.params.settings import ControllerSettings, RealtimeSettings
from rbla_ros.params.specs import (
    build_policy,
    build_supervision,
    build_transmission,
    build_vehicle,
    controller_specs,
    ParamValue,
)

READY_PERIOD_S = 0.05
"""How often a lock-step controller checks its endpoints (wall time).  It announces itself at
the first check that finds all three matched, and again after each whole period in which no
sample arrived.  The announcement needs no margin: the ack writer is matched to the plant's
reader, so it is delivered (reliable), and the plant sends only once its own writers are
matched too."""
#: Unmatched lock-step halves kept per side.
PAIRING_CAPACITY = 64
#: joint_states samples taken per wake-up: the whole queue (STATE_QOS depth) at most.
DRAIN = 100

class ModeController(Node):
    """Feeds joint_states and demand to :class:`~.policy.ModePolicy` and publishes the gear.

    Edges: a joint_states message without the ``axle`` and ``spring`` joints is counted and
    ignored; one with non-finite values is counted and sends the derailleur to idle at once.

    Staleness (wall time) is judged on the newest sample's *stamp*, after the queue has been
    drained, by :class:`~.watchdog.StalenessWatchdog`, which names the cause: a stale
    stream (the stamps stopped: the plant or the bus is late) or the controller's own overrun
    (a sample waited in its queue for longer than ``stale_timeout_s``).  Both mean idle, and
    each is counted on /diagnostics.  A watchdog timer with period ``stale_timeout_s`` is
    re-armed by every valid sample, so it fires only when the stream has been silent for the
    whole timeout, at no cost while samples keep coming.  A stamp more than 1 s away from the
    controller's clock is not on it (a bag played without /clock); such samples are judged by
    when they were taken, and counted as ``foreign_stamps``.

    With ``lockstep`` the controller answers every joint_states sample on ``rbla/step_ack``
    (std_msgs/Header: the sample's stamp, and the chosen gear index in ``frame_id``).

    * **Hand-shake.**  DDS matches a writer to a reader on each side separately, so a sample
      sent while only one side knows the other is lost.  The controller therefore announces
      itself with a ``frame_id`` of ``ready`` once its own three endpoints are matched
      (checked every ``READY_PERIOD_S``), and again every period in which no sample arrived;
      the plant starts (or re-sends its pending step) only on that, and only once its own
      writers are matched.  Input from before the first
      announcement is dropped and counted (``early_samples``).
    * **Pairing.**  The plant sends each step's demand stamped on ``rbla/step_demand``
      (sensor_msgs/JointState, one joint ``demand``, its value in ``position``) with the
      sample's stamp; :class:`rbla_ros.control.lockstep.StampPairer` pairs them by stamp, in either
      arrival order, so a lost half costs one step and shifts nothing.
    * **New runs.**  A sample stamped 0 after later ones starts a new run with a fresh policy.
    * **Re-sends.**  A sample at or before the last answered stamp is a re-send: it uses up its
      demand, and a re-send of the last answered stamp is answered again with the same gear
      (the first answer may be what was lost).  It is never decided twice.

    The decisions then depend on the data alone and a lockstep run repeats exactly.  There is
    no watchdog in lockstep: the plant cannot advance without an answer, so its data cannot go
    stale.

    Supervision (``supervision``): every sample also goes through
    :class:`~rbla_ros.control.supervision.Supervisor` (spring torque against angle, spring
    angle against axle speed, the derailleur's engaged gear against the command).  A detection
    sends the derailleur to idle, and /diagnostics says ERROR and names it, with the sample time
    it was confirmed at (``detected_at_s``).  A broken spring and a derailleur fault latch;
    ``~/clear_faults`` (std_srvs/Trigger) clears them once the rig has been looked at.
    """

    def __init__(self) -> None:
        super().__init__('mode_controller')
        #: rclpy's EventsExecutor (common.spin): a fifth of the default's cost per wake-up.
        #: It cannot hand a callback the message info, so the sample that wakes the controller
        #: comes without its delivery time; the drain that follows takes the rest with theirs.
        self.events_executor = True
        model = declare_model(self)
        self._values: dict[str, ParamValue] = declare_all(self, controller_specs(model)[1:])
        self._values['model'] = model
        self._settings = settings.build(ControllerSettings, self._values)
        self._transmission = build_transmission(self._values)
        self._policy = ModePolicy(build_policy(self._values))
        self._vehicle: VehicleConfig | None = (
            build_vehicle(self._values, with_cycle=False) if model == 'sedan' else None)
        self._lockstep = self._settings.lockstep
        wanted = settings.build(RealtimeSettings, self._values)
        if self._lockstep:  # lock-step needs no real-time guarantee: a late answer only waits
            wanted = dataclasses.replace(wanted, realtime_priority=0, lock_memory=False,
                                         cpu_latency_us=-1)
        # The executor thread (this one) takes realtime_priority, the rest of the process
        # (DDS's threads) one below (common.one_below).
        self._grant = request_realtime(self, one_below(wanted))
        self._thread_scheduling = ThreadScheduling(self, wanted.realtime_priority, self._grant,
                                                   'executor thread')
        self._staleness = StalenessWatchdog(self._policy.config.stale_timeout_s)
        #: The executor thread's accounting (opened by its first read, in that thread).
        self._schedstat = realtime.ThreadSchedstat()
        self._supervisor = Supervisor(*build_supervision(self._values))
        self._fault: Detection | None = None
        self._reported_fault: Detection | None = None
        self._overrun = False
        self._pairer: StampPairer[Sample] = StampPairer(PAIRING_CAPACITY)
        self._answered = -1
        self._announced = False
        self._heard = False
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._demand = 0.0
        self._spring = math.nan
        self._speed = math.nan
        self._sample_ns: int | None = None
        self._valid = True
        self._reader = JointReader()
        self._decision = Decision(Mode.IDLE, Reason.NO_DATA, False)
        self._counts = {'samples': 0, 'non_finite': 0, 'stale_events': 0,
                        'mode_changes': 0, 'bad_demand': 0,
                        'resent_samples': 0, 'early_samples': 0, 'foreign_stamps': 0}

        self._gear_pub = self.create_publisher(UInt8, graph.GEAR, LATCHED_QOS)
        self._mode_pub = self.create_publisher(String, graph.MODE, LATCHED_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS, DIAGNOSTICS_QOS)
        self._ack_pub = self.create_publisher(Header, graph.STEP_ACK, STATE_QOS)
        self._ack = Header()
        self._ready = Header(frame_id=graph.encode_ack(None))
        self._js_sub = self.create_subscription(JointState, graph.JOINT_STATES,
                                                self._on_joint_states, STATE_QOS)
        self._demand_sub = (
            self.create_subscription(JointState, graph.STEP_DEMAND, self._on_step_demand,
                                     STATE_QOS)
            if self._lockstep else
            self.create_subscription(Float64, graph.DEMAND, self._on_demand, STATE_QOS))
        self._watchdog = (None if self._lockstep else
                          self.create_timer(self._policy.config.stale_timeout_s,
                                            self._on_watchdog))
        if self._lockstep:
            self.create_timer(READY_PERIOD_S, self._announce,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(self._settings.diagnostics_period_s, self._publish_diagnostics)
        self.create_service(Trigger, '~/clear_faults', self._on_clear_faults)
        self._publish_mode(Mode.IDLE)
        cfg = self._policy.config
        self.get_logger().info(f'mode controller: charge stops at {cfg.full_threshold_rad:.4g} '
                               f'rad (limit {cfg.spring_angle_max_rad:.4g} rad), stale after '
                               f'{cfg.stale_timeout_s * 1e3:g} ms')

    # -- parameters -----------------------------------------------------------------------

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        candidate = dict(self._values)
        for param in params:
            candidate[param.name] = plain(param.value)
        try:
            policy = build_policy(candidate)
            self._settings = settings.build(ControllerSettings, candidate)
        except ConfigError as err:
            return SetParametersResult(successful=False, reason=str(err))
        self._values = candidate
        if (self._watchdog is not None
                and policy.stale_timeout_s != self._policy.config.stale_timeout_s):
            self.destroy_timer(self._watchdog)
            self._watchdog = self.create_timer(policy.stale_timeout_s, self._on_watchdog)
        self._policy.reconfigure(policy)
        self._staleness.reconfigure(policy.stale_timeout_s)
        return SetParametersResult(successful=True)

    # -- inputs ---------------------------------------------------------------------------

    def _on_joint_states(self, msg: JointState) -> None:
        """The sample that woke the controller, then the rest of the queue.

        The woken sample is the oldest queued, and the executor took it without its delivery
        time: its wait in the queue is not measured, but it is at least that of the next one,
        which the drain measures.  So an own overrun is seen once the controller was held up
        for more than ``stale_timeout_s`` plus one sample period (15 + 5 ms by default), not
        from ``stale_timeout_s`` on; the newest stamp's age is judged as before.
        """
        if self._lockstep:
            self._lockstep_sample(msg)
            return
        taken: list[Taken] = []
        self._take(msg, {}, taken)
        self._drain(taken)
        self._judge(taken)

    def _on_watchdog(self) -> None:
        """Silence for a whole timeout: take what is queued, then judge the newest sample."""
        taken: list[Taken] = []
        self._drain(taken)
        self._judge(taken)

    def _drain(self, taken: list[Taken]) -> None:
        try:
            for queued, info in take_queued(self._js_sub, DRAIN):
                self._take(queued, info, taken)
        except RuntimeError as err:
            if not Unconvertible.is_one(err):
                raise
            Unconvertible.drop(self, err)

    def _read(self, msg: JointState) -> Sample | None:
        """The sample a message carries (None: malformed, counted)."""
        return self._reader.sample(msg.name, msg.position, msg.velocity, msg.effort,
                                   stamp_ns(msg.header))

    def _take(self, msg: JointState, info: dict[str, Any], taken: list[Taken]) -> None:
        """One wall-time sample: the newest valid one sets what the policy sees."""
        sample = self._read(msg)
        if sample is None:
            return
        speed, angle, stamp = sample.axle_speed_rad_s, sample.spring_angle_rad, sample.stamp_ns
        now_ns = clock_ns(self)
        if abs(now_ns - stamp) > FOREIGN_STAMP_NS:
            self._counts['foreign_stamps'] += 1
            stamp = now_ns
            sample = dataclasses.replace(sample, stamp_ns=stamp)
        if self._sample_ns is None or stamp >= self._sample_ns:
            self._fault = self._supervisor.update(sample)
        if not (math.isfinite(speed) and math.isfinite(angle)):
            self._counts['non_finite'] += 1
            self._valid = False
            return
        self._counts['samples'] += 1
        self._valid = True
        if self._sample_ns is None or stamp >= self._sample_ns:
            self._speed, self._spring, self._sample_ns = speed, angle, stamp
        taken.append(Taken(stamp, int(info.get('received_timestamp', 0) or 0)))
        if self._watchdog is not None:
            self._watchdog.reset()

    def _judge(self, taken: list[Taken]) -> None:
        now_ns = clock_ns(self)
        verdict = self._staleness.evaluate(now_ns, time.time_ns(), taken,
                                           host=realtime.host_view(self._schedstat))
        # Late data mean idle whoever was late: the controller, or the host that took its CPU.
        self._overrun = verdict in (Staleness.OWN_OVERRUN, Staleness.HOST_STALL)
        self._decide(now_ns)

    def _lockstep_sample(self, msg: JointState) -> None:
        sample = self._read(msg)
        if sample is None:
            return
        if not self._announced:
            self._counts['early_samples'] += 1
            return
        self._heard = True
        self._answer(self._pairer.add_state(sample.stamp_ns, sample))

    def _on_demand(self, msg: Float64) -> None:
        if not math.isfinite(msg.data):
            self._counts['bad_demand'] += 1
        self._demand = msg.data

    def _on_step_demand(self, msg: JointState) -> None:
        value = msg.position[0] if len(msg.position) else math.nan
        if not math.isfinite(value):
            self._counts['bad_demand'] += 1
        if self._announced:
            self._answer(self._pairer.add_demand(stamp_ns(msg.header), value))

    def _answer(self, pairs: list[Pair[Sample]]) -> None:
        """Lockstep: decide each completed step on the sample's stamp, then answer."""
        for pair in pairs:
            stamp, demand, sample = pair.stamp_ns, pair.demand, pair.state
            speed, angle = sample.axle_speed_rad_s, sample.spring_angle_rad
            valid = math.isfinite(speed) and math.isfinite(angle)
            if stamp == 0 and self._answered > 0:
                # Stamp 0 after later ones: a new lock-step run (a restarted plant, or a bag
                # replayed for regression).  It starts from a fresh policy, as the first did.
                self._policy = ModePolicy(self._policy.config)
                self._supervisor = Supervisor(*build_supervision(self._values))
                self._fault = None
                self._decision = Decision(Mode.IDLE, Reason.NO_DATA, False)
                self._answered = -1
                self._pairer.reset()
            if stamp <= self._answered:
                self._counts['resent_samples'] += 1
                if stamp == self._answered:
                    self._ack_pub.publish(self._ack)
                continue
            self._demand = demand
            self._valid = valid
            self._fault = self._supervisor.update(sample)
            if valid:
                self._counts['samples'] += 1
                self._speed, self._spring, self._sample_ns = speed, angle, stamp
            else:
                self._counts['non_finite'] += 1
            self._decide(stamp)
            self._ack.stamp.sec, self._ack.stamp.nanosec = divmod(stamp, 1_000_000_000)
            self._ack.frame_id = graph.encode_ack(self._transmission.gear_for(self._decision.mode))
            self._ack_pub.publish(self._ack)
            self._answered = stamp

    def _announce(self) -> None:
        """Lockstep: tell the plant we listen, once matched and whenever it has gone quiet."""
        matched = (self._js_sub.get_publisher_count() > 0
                   and self._demand_sub.get_publisher_count() > 0
                   and self._ack_pub.get_subscription_count() > 0)
        if matched and not self._heard:
            self._announced = True
            self._ready.stamp.sec, self._ready.stamp.nanosec = divmod(
                max(self._answered, 0), 1_000_000_000)
            self._ack_pub.publish(self._ready)
        self._heard = False

    def _reach(self, mode: Mode) -> float | None:
        """What the spring alone would do in ``mode``'s gear now (limit_to_demand)."""
        if self._vehicle is None or not self._settings.limit_to_demand or not self._valid:
            return None
        if not math.isfinite(self._spring):
            return None
        return self._vehicle.spring_acceleration(self._transmission.gear_for(mode), self._spring)

    def _on_clear_faults(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        del request
        was = self._supervisor.clear()
        self._fault = None
        response.success = was is not None
        response.message = f'cleared: {was}' if was is not None else 'no fault to clear'
        self.get_logger().info(response.message)
        self._publish_diagnostics()
        return response

    # -- decisions ------------------------------------------------------------------------

    def _decide(self, now_ns: int | None = None) -> None:
        if now_ns is None:
            now_ns = clock_ns(self)
        previous = self._decision
        self._decision = self._policy.decide(PolicyInput(
            now_ns=now_ns, demand=self._demand, spring_angle_rad=self._spring,
            axle_speed_rad_s=self._speed, sample_time_ns=self._sample_ns,
            sample_valid=self._valid, overrun=self._overrun,
            spring_brake_accel=self._reach(Mode.BRAKE),
            spring_launch_accel=self._reach(Mode.LAUNCH),
            fault=None if self._fault is None else str(self._fault)))
        self._supervisor.command(self._transmission.gear_for(self._decision.mode), now_ns)
        if self._fault is not self._reported_fault:
            self._reported_fault = self._fault
            if self._fault is not None:
                self.get_logger().error(f'fault detected, derailleur to idle: {self._fault}')
                self._publish_diagnostics()
        if self._decision.changed:
            self._counts['mode_changes'] += 1
            self._publish_mode(self._decision.mode)
        entered_fault = (self._decision.reason in FAULT_REASONS
                         and self._decision.reason is not previous.reason)
        if entered_fault:
            if self._decision.reason in (Reason.STALE, Reason.OVERRUN):
                self._counts['stale_events'] += 1
            self.get_logger().warning(
                f'derailleur to idle: {self._decision.reason.value} ('
                f'{self._staleness.describe(now_ns, time.time_ns())})')
            self._publish_diagnostics()

    def _publish_mode(self, mode: Mode) -> None:
        self._gear_pub.publish(UInt8(data=self._transmission.gear_for(mode)))
        self._mode_pub.publish(String(data=mode.value))

    def _staleness_figures(self) -> dict[str, object]:
        """The watchdog's counts by cause, and how long, for /diagnostics and the summary."""
        w = self._staleness
        return {'stale_streams': w.stale_streams, 'own_overruns': w.own_overruns,
                'host_stalls': w.host_stalls, 'drained_backlogs': w.backlogs,
                'worst_queue_wait_ms': f'{w.worst_queue_wait_ns * 1e-6:.2f}',
                'longest_gap_ms': f'{w.longest_gap_ns * 1e-6:.2f}'}

    def _publish_diagnostics(self) -> None:
        decision = self._decision
        fault = decision.reason in FAULT_REASONS
        detected = self._fault
        level = DiagnosticStatus.WARN if fault else DiagnosticStatus.OK
        message = decision.reason.value
        if detected is not None or decision.reason is Reason.NON_FINITE:
            level = DiagnosticStatus.ERROR
            message += '' if detected is None else f': {detected}'
        age = ('none' if self._sample_ns is None else
               f'{(self.get_clock().now().nanoseconds - self._sample_ns) * 1e-6:.2f}')
        values: dict[str, object] = {
            'mode': decision.mode.value,
            'reason': decision.reason.value,
            'gear': self._transmission.gear_for(decision.mode),
            'sample_age_ms': age,
            'spring_angle_rad': f'{self._spring:.5f}',
            'full_threshold_rad': f'{self._policy.config.full_threshold_rad:.5f}',
            **self._staleness_figures(),
            'backlog_samples': self._staleness.backlog_samples,
            'unconvertible_messages': Unconvertible.count,
            'gc_pauses': realtime.GC.describe(),
            'scheduling': self._grant.describe(),
            'executor_thread_scheduling': self._thread_scheduling.describe(),
            'malformed': self._reader.malformed, 'missing_samples': self._reader.missing,
            'detection': 'none' if detected is None else str(detected),
            'detected_at_s': 'none' if detected is None else f'{detected.since_ns * 1e-9:.4f}',
            'detections': ', '.join(f'{k} x{n}' for k, n in
                                    sorted(self._supervisor.counts.items())) or 'none',
        }
        values.update(self._counts)
        others = self._other_commanders()
        values['other_gear_publishers'] = ', '.join(others) or 'none'
        if others and level == DiagnosticStatus.OK:
            level = DiagnosticStatus.WARN
            message += (f'; another publisher on {self._gear_pub.topic_name}: '
                        f'{", ".join(others)} (a plant that takes commands from this node '
                        'refuses it)')
        self._diag_pub.publish(status(self, level, message, values))

    def _other_commanders(self) -> list[str]:
        """The other nodes that publish derailleur/gear: a second controller, a stray publisher.

        Read from the graph's endpoints of the topic.
        """
        me = self.get_fully_qualified_name()
        nodes = [endpoint_node(e.node_name, e.node_namespace)
                 for e in self.get_publishers_info_by_topic(self._gear_pub.topic_name)]
        twins = nodes.count(me) - 1
        return [n for n in nodes if n != me] + [f'a second node named {me}'] * (twins > 0)

    def destroy_node(self) -> None:
        """Log the run's staleness figures before the node goes."""
        log_summary(self, {
            **self._staleness_figures(),
            'mode_changes': self._counts['mode_changes'],
            'gc_pauses': realtime.GC.describe(),
            'unconvertible_messages': Unconvertible.count,
            'scheduling': self._grant.describe(),
            'executor_thread_scheduling': self._thread_scheduling.describe()})
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rbla_ros mode_controller``."""
    return run(ModeController, args)


if __name__ == '__main__':
    raise SystemExit(main())
