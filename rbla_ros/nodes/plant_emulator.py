"""plant_emulator: steps the rig or sedan model and publishes what the sensors would."""

from __future__ import annotations

import array
import ctypes
import dataclasses
import sys
import threading
import time
from typing import TYPE_CHECKING

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, Header, MultiArrayDimension, UInt8

from rbla_ros import graph
from rbla_ros.can.codec import RigState
from rbla_ros.can.rig_port import RigCanPort
from rbla_ros.control import realtime
from rbla_ros.control.lockstep import StepSender
from rbla_ros.control.timing import (
    BlockedCalls,
    DeadlineSchedule,
    FollowClock,
    PeriodHistogram,
    StampAnchor,
    wait_until,
)
from rbla_ros.errors import ConfigError, FrameError
from rbla_ros.faults.injector import FaultInjector
from rbla_ros.faults.schedule import FaultSchedule
from rbla_ros.model.drivetrain import check_gear
from rbla_ros.model.plant import Plant
from rbla_ros.model.rig import OperatedRig
from rbla_ros.model.vehicle import ACCOUNT_LABELS, VehicleModel
from rbla_ros.nodes.common import (
    check_injected,
    dds_transports,
    declare_all,
    declare_model,
    DIAGNOSTICS_QOS,
    guarded_thread,
    injected_fault,
    LATCHED_QOS,
    log_summary,
    request_realtime,
    run,
    stamp_ns,
    STATE_QOS,
    status,
    status_item,
    step_demand,
    SWITCH_INTERVAL_S,
    ThreadGuard,
)
from rbla_ros.params import settings
from rbla_ros.params.settings import CanPortSettings, PlantSettings, RealtimeSettings
from rbla_ros.params.specs import (
    build_profile,
    build_rig,
    build_transmission,
    build_vehicle,
    plant_specs,
)

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.parameter import Parameter

#: prctl option that sets this thread's timer slack [ns] (linux/prctl.h).
PR_SET_TIMERSLACK = 29
#: Name of the wall timing thread (also what RBLA_FAIL_THREAD names to inject a fault).
WALL_THREAD = 'rbla_plant_rt'
#: Largest |stamp - wall clock| before the stamps are re-anchored on the wall clock [ns].
STAMP_SLACK_NS = 1_000_000


def joint_state(names: list[str]) -> JointState:
    """A JointState of ``names`` with its three arrays allocated once, filled in place."""
    msg = JointState()
    msg.name = list(names)
    msg.position = array.array('d', [0.0] * len(names))
    msg.velocity = array.array('d', [0.0] * len(names))
    msg.effort = array.array('d', [0.0] * len(names))
    return msg


class PlantEmulator(ThreadGuard, Node):
    """Runs the rig or the sedan model and publishes its state.

    Timing (parameter ``timing``):

    * ``wall``: a dedicated thread wakes on absolute deadlines of the monotonic clock, one per
      sensor period (1/publish_rate_hz; with ``can_interface``, the DBC's RigState cycle), and
      integrates the rate_hz steps of that period (:class:`~.timing.DeadlineSchedule`).
      The thread has 1 ns timer slack and SCHED_FIFO ``realtime_priority`` where allowed.  It
      sleeps until ``spin_margin_us`` before each deadline and spins for the rest, because a
      sleeping thread wakes up tens of microseconds late.  A late wake-up runs the steps that
      fell due (at most ``max_catchup_steps``; the rest are skipped, and the stamps skip with
      them), and every missed deadline is counted on /diagnostics with the period-error
      p50/p99/max.  If the thread dies, /diagnostics says ERROR with the exception and the
      process exits non-zero.
    * ``lockstep``: model time is the sim time.  The plant publishes /clock, demand and
      joint_states for one control period, waits for the controller's ``rbla/step_ack`` for that
      stamp (which carries its gear), applies the gear and steps the next period at once.  A run
      is deterministic and as fast as the graph allows.  With no answer within
      ``lockstep_timeout_s`` the state is sent again and the timeout counted.  It starts only
      once its writers are matched and a controller has announced itself on rbla/step_ack
      (``frame_id`` ``ready``, see :class:`~rbla_ros.nodes.mode_controller.ModeController`);
      an announcement while a step is pending, from a restarted controller, gets that step
      re-sent at once.
    * ``follow``: steps on the node clock from a timer, e.g. under ``use_sim_time`` with an
      external /clock.

    With ``can_interface`` set (wall timing only) the plant is the rig's firmware on the bus:
    its timing thread sends the RigState frames, GearStatus and its heartbeat itself and polls
    the gear commands once per tick (:class:`rbla_ros.can.rig_port.RigCanPort`), and it
    publishes no joint_states or demand on ROS.

    With ``fault_file`` the plant injects that scenario's faults (:mod:`rbla_ros.faults`): on
    the model before each step, on the sensor values it reports, and over CAN on the frames it
    sends.  It then also publishes the model's own state on ``rbla/truth`` with each sample, and
    every fault's state on ``rbla/faults`` whenever one starts or ends.  ``run_for_s`` ends a run
    at that model time; ``exit_when_finished`` then exits once the last messages are acknowledged.

    Every parameter is read-only: rclpy itself refuses a change at run time.
    """

    def __init__(self, *, context: Context | None = None,
                 parameter_overrides: list[Parameter] | None = None) -> None:
        super().__init__('plant_emulator', context=context,
                         parameter_overrides=parameter_overrides)
        model = declare_model(self)
        values = declare_all(self, plant_specs(model)[1:])
        values['model'] = model
        s = settings.build(PlantSettings, values)
        self._timing = s.timing
        self.events_executor = self._timing == 'lockstep'
        self._publish_divider = s.publish_divider
        self._demand_divider = s.demand_divider
        self._dt_ns = s.dt_ns
        self._dt_s = self._dt_ns * 1e-9
        self._steps_per_control = s.steps_in(s.control_period_s, 'control_period_s')
        self._max_catchup = s.max_catchup_steps
        self._port = (RigCanPort.from_settings(settings.build(CanPortSettings, values))
                      if s.can_interface else None)
        # The wall loop wakes once per sensor period and integrates that period's steps.
        if self._port is not None:
            self._steps_per_tick = s.steps_in(self._port.state_cycle_s, 'can_interface')
        else:
            self._steps_per_tick = s.steps_in(1.0 / s.publish_rate_hz, 'publish_rate_hz')
        # Real-time scheduling only where time matters: lock-step and follow run unprivileged.
        # The timing thread takes realtime_priority, the rest of the process one below it.
        wanted = settings.build(RealtimeSettings, values)
        self._priority = wanted.realtime_priority
        wall = self._timing == 'wall'
        self._grant = request_realtime(self, dataclasses.replace(
            wanted, realtime_priority=max(self._priority - 1, 0) if wall else 0,
            lock_memory=wanted.lock_memory and wall))
        self._thread_grant: realtime.RealtimeGrant | None = None
        self._fail_after_s = injected_fault(WALL_THREAD)
        self._wall_stamps = not self.get_parameter('use_sim_time').value
        self._anchor = StampAnchor(slack_ns=STAMP_SLACK_NS)
        self._steal0_ns: int | None = None
        self._spin_margin_ns = int(s.spin_margin_us * 1000)
        self._sender = StepSender(int(s.lockstep_timeout_s * 1e9))
        self._waiting = s.wait_for_controller
        # Over CAN the plant has no joint_states readers to wait for; the first gear command
        # starts it (and, with faults, the first reader of rbla/truth: see _held).
        self._hold_for_readers = self._waiting
        self._min_subscribers = s.start_subscribers
        if model == 'rig':
            self._plant: Plant = OperatedRig(build_rig(values), build_profile(values))
            names = [graph.AXLE, graph.SPRING, graph.HANDLE, graph.DERAILLEUR]
        else:
            self._plant = VehicleModel(build_vehicle(values))
            names = [graph.AXLE, graph.SPRING, graph.DERAILLEUR]
        self._model = model
        self._run_for_steps = round(s.run_for_s * s.rate_hz)
        self._exit_when_finished = s.exit_when_finished
        self._exiting = False
        self._faults: FaultInjector | None = None
        if s.fault_file:
            trans = build_transmission(values)
            self._faults = FaultInjector(FaultSchedule.from_file(s.fault_file),
                                         idle_gear=trans.idle_gear, brake_gear=trans.brake_gear,
                                         mechanism=model == 'rig', bus=self._port is not None)
            if self._port is not None:
                self._port.attach_faults(self._faults)

        self._steps = 0
        self._t0_ns: int | None = None
        self._pending_gear: int | None = None
        self._counts = {'overrun_ticks': 0, 'missed_deadlines': 0, 'skipped_steps': 0,
                        'gear_commands': 0, 'rejected_gear_commands': 0, 'published_states': 0}
        self._hist = PeriodHistogram()
        #: Time lost inside DDS publish calls, and the wall loop's overruns that explains.
        self._dds = BlockedCalls()
        self._schedule: DeadlineSchedule | None = None
        self._controller_seen = False
        self._last_engaged = -1
        self._done_reported = False

        self._js = joint_state(names)
        self._demand_msg = Float64()
        self._energy = Float64MultiArray()
        self._energy.layout.dim = [MultiArrayDimension(label=','.join(ACCOUNT_LABELS),
                                                       size=len(ACCOUNT_LABELS), stride=1)]
        self._js_pub = self.create_publisher(JointState, graph.JOINT_STATES, STATE_QOS)
        self._truth = joint_state(names)
        self._truth_pub = (self.create_publisher(JointState, graph.TRUTH, STATE_QOS)
                           if self._faults is not None else None)
        self._faults_pub = (self.create_publisher(DiagnosticArray, graph.FAULTS, STATE_QOS)
                            if self._faults is not None else None)
        self._demand_pub = self.create_publisher(Float64, graph.DEMAND, STATE_QOS)
        self._energy_pub = (self.create_publisher(Float64MultiArray, graph.ENERGY, STATE_QOS)
                            if model == 'sedan' else None)
        self._engaged_pub = self.create_publisher(UInt8, graph.ENGAGED, LATCHED_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.create_subscription(UInt8, graph.GEAR, self._on_gear, LATCHED_QOS)
        self.create_timer(s.diagnostics_period_s, self._publish_diagnostics)
        if self._exit_when_finished:
            self.create_timer(0.05, self._exit_if_finished,
                              clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self._publish_engaged()

        self._running = True
        self._thread: threading.Thread | None = None
        if self._timing == 'wall':
            self._thread = guarded_thread(self, self._wall_loop, WALL_THREAD, self._on_failure)
        elif self._timing == 'follow':
            self._follow = FollowClock(self._dt_ns, max_catchup=self._max_catchup)
            self.create_timer(self._dt_s, self._follow_tick)
        else:
            self._clock_pub = self.create_publisher(Clock, graph.CLOCK, QoSProfile(depth=10))
            self._clock_msg = Clock()
            self._ack_sub = self.create_subscription(Header, graph.STEP_ACK, self._on_ack,
                                                     STATE_QOS)
            self._step_demand_pub = self.create_publisher(JointState, graph.STEP_DEMAND, STATE_QOS)
            self.create_timer(0.02, self._lockstep_watch)
        self.get_logger().info(f'{model} plant, {s.rate_hz:g} Hz, timing {self._timing}'
                               + (' (waiting for the controller)' if self._waiting else ''))

    # -- inputs ---------------------------------------------------------------------------

    def _on_gear(self, msg: UInt8) -> None:
        self._counts['gear_commands'] += 1
        self._controller_seen = True
        gear = int(msg.data)
        try:
            check_gear(gear, self._plant.derailleur.gear_count)
        except ConfigError as err:
            self._counts['rejected_gear_commands'] += 1
            self.get_logger().warning(f'rejected derailleur/gear command: {err}')
            return
        self._waiting = False
        if self._timing == 'lockstep':
            return  # in lockstep the gear arrives with the step_ack
        self._pending_gear = gear  # applied by the stepping thread at its next tick

    def apply_gear_command(self, gear: int) -> None:
        """A gear command from the plant's own CAN port (the timing thread)."""
        self._counts['gear_commands'] += 1
        self._controller_seen = True
        try:
            check_gear(gear, self._plant.derailleur.gear_count)
        except ConfigError as err:
            self._counts['rejected_gear_commands'] += 1
            self.get_logger().warning(f'rejected GearCommand frame: {err}')
            return
        self._waiting = False
        self._pending_gear = gear

    @property
    def model_time_s(self) -> float:
        """Model time [s]: the fault schedule's clock."""
        return self._steps * self._dt_s

    def rig_sample(self) -> tuple[RigState, int]:
        """The sample the CAN port sends now, stamped like joint_states, and the engaged gear."""
        plant = self._plant
        stamp = self._stamp_now()
        speed, angle = self._measured()
        return (RigState(axle_speed=speed, spring_angle=angle,
                         axle_torque=plant.axle_torque_nm, axle_angle=plant.axle_angle_rad,
                         spring_torque=plant.spring_torque_nm,
                         spring_speed=plant.spring_speed_rad_s,
                         handle_torque=plant.handle_torque_nm,
                         demand=float(plant.demand), sample_time_us=stamp // 1000),
                plant.engaged_gear)

    # -- stepping -------------------------------------------------------------------------

    def _held(self) -> bool:
        """True while wait_for_controller holds the plant at t = 0.

        That is, no gear command yet, or fewer joint_states readers matched than
        ``start_subscribers`` (a monitor or logger that started with the controller would
        otherwise miss the first samples); over CAN, where joint_states is not the plant's,
        no reader of rbla/truth yet when there is one (the recording of a fault run needs the
        truth from t = 0).  Once released it stays released: a reader that leaves later does
        not stop the plant.
        """
        if self._port is None:
            readers = self._js_pub.get_subscription_count() < self._min_subscribers
        else:
            readers = (self._truth_pub is not None
                       and self._truth_pub.get_subscription_count() < 1)
        held = self._waiting or (self._hold_for_readers and readers)
        if not held:
            self._hold_for_readers = False
        return held

    def _advance(self, count: int) -> None:
        if self._pending_gear is not None:
            gear, self._pending_gear = self._pending_gear, None
            self._plant.request_gear(gear)
        # Every due state is published, catch-up steps included, so a late tick leaves no gap
        # in the stream (a recording holds every step).  Lock-step sends its one state per
        # control period from _lockstep_send instead.
        streaming = self._timing != 'lockstep' and self._port is None
        faults = self._faults
        for _ in range(count):
            if self.finished:
                break
            if faults is not None:
                faults.before_step(self.model_time_s, self._plant)
            self._plant.step(self._dt_s)
            self._steps += 1
            if streaming and self._steps % self._publish_divider == 0:
                self._publish_state()
            if streaming and self._steps % self._demand_divider == 0:
                self._publish_demand()
        if self._plant.engaged_gear != self._last_engaged:
            self._publish_engaged()
        if faults is not None and faults.changed(self.model_time_s):
            self._publish_faults()

    @property
    def finished(self) -> bool:
        """True once the profile or cycle is over, or ``run_for_s`` of model time has run."""
        return self._plant.finished or (0 < self._run_for_steps <= self._steps)

    def _exit_if_finished(self) -> None:
        """exit_when_finished: once finished, report, wait for the readers' acks, and exit."""
        if not self.finished or self._exiting:
            return
        self._exiting = True
        self.get_logger().info(f'run finished at model time {self.model_time_s:.3f} s; '
                               'exiting')
        # The timing thread has nothing left to do; stopped first, it cannot be held up (and
        # counted late) while this thread waits for the acknowledgements below.
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self._publish_diagnostics()
        if self._faults is not None:
            self._publish_faults()
        for pub in (self._js_pub, self._truth_pub, self._faults_pub, self._diag_pub,
                    self._engaged_pub):
            if pub is not None:
                pub.wait_for_all_acked(Duration(seconds=2.0))
        self.context.try_shutdown()

    def _wall_loop(self) -> None:
        """The real-time thread: one tick per sensor period, on absolute deadlines."""
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_TIMERSLACK, 1, 0, 0, 0)
        except (OSError, AttributeError) as err:
            self.get_logger().warning(f'timer slack left at its default: {err}')
        self._thread_grant = realtime.request(self._priority, lock_memory=False, cpus=None,
                                              whole_process=False)
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        started = time.monotonic()
        port = self._port
        if self._held():
            while self._running and self._held():
                if port is not None:
                    port.poll(self, time.monotonic())
                time.sleep(0.005 if port is not None else 0.01)
            self.get_logger().info(f'starting: {self._js_pub.get_subscription_count()} '
                                   'joint_states readers matched')
        self._t0_ns = self.get_clock().now().nanoseconds
        start_ns = time.monotonic_ns()  # t0 on the deadlines' clock
        self._steal0_ns = realtime.host_steal_ns()
        # The t = 0 sample goes out before the first deadline: the stream starts with the
        # plant's initial state, and the one-off set-up of the first send is not a late tick.
        if port is not None:
            port.send_state(self, time.monotonic())
            self._publish_truth(self._stamp_now())
        else:
            self._publish_state()
            self._publish_demand()
        if self._faults is not None:
            self._faults.changed(0.0)
            self._publish_faults()
        tick_ns = self._dt_ns * self._steps_per_tick
        schedule = DeadlineSchedule(tick_ns, max_catchup=max(self._max_catchup
                                                             // self._steps_per_tick, 1),
                                    start_ns=start_ns, histogram=self._hist)
        self._schedule = schedule
        margin = self._spin_margin_ns
        while self._running and self.context.ok():
            tick = schedule.due(wait_until(schedule.deadline_ns, spin_margin_ns=margin))
            check_injected(WALL_THREAD, started, self._fail_after_s)
            self._dds.judge(tick.late_ns, tick_ns)
            if tick.skipped:
                # The stamps follow the wall clock: the skipped steps are time that passed.
                self._t0_ns = (self._t0_ns or 0) + tick.skipped * tick_ns
                self._counts['skipped_steps'] += tick.skipped * self._steps_per_tick
            try:
                if port is not None:
                    port.poll(self, time.monotonic())
                self._advance(tick.run * self._steps_per_tick)
                if port is not None:
                    port.send_state(self, time.monotonic())
                    if self._truth_pub is not None:
                        self._publish_truth(self._stamp_now())
            except RCLError:
                # SIGINT/SIGTERM shut the context down under us: stop; anything else is real.
                if self.context.ok():
                    raise
                return
            self._keep_stamps_on_wall_clock()
        if port is not None:
            port.close()

    def _keep_stamps_on_wall_clock(self) -> None:
        """Move the stamps' origin with the wall clock if it was stepped (see StampAnchor)."""
        if self._wall_stamps and self._t0_ns is not None:
            self._t0_ns += self._anchor.correction_ns()

    def _host_steal_ms(self) -> int:
        """CPU time the hypervisor took from the machine since the wall loop started [ms]."""
        if self._steal0_ns is None:
            return 0
        return (realtime.host_steal_ns() - self._steal0_ns) // 1_000_000

    def _follow_tick(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        follow = self._follow
        if self._held():
            follow.hold(now_ns, self._steps)
        else:
            due = follow.due(now_ns, self._steps)
            self._counts['overrun_ticks'] = follow.overrun_ticks
            self._counts['skipped_steps'] = follow.skipped_steps
            if due:
                self._t0_ns = follow.origin_ns
                self._advance(due)
        self._t0_ns = follow.origin_ns

    # -- lockstep -------------------------------------------------------------------------

    def _lockstep_watch(self) -> None:
        """Start once the controller listens; re-send a state that got no answer."""
        # Matched endpoints, not the graph cache: count_subscribers() can report a reader
        # before DDS has matched it to our writer, and what is sent then is lost to it.
        action = self._sender.poll(time.monotonic_ns(), matched=self._writers_matched(),
                                   finished=self.finished)
        if action == 'start':
            self._t0_ns = 0
        elif action == 'resend':
            self.get_logger().warning('no rbla/step_ack for the last state; sending it again')
        if action is not None:
            self._lockstep_send()

    def _writers_matched(self) -> bool:
        return (self._js_pub.get_subscription_count() >= self._min_subscribers
                and self._step_demand_pub.get_subscription_count() > 0)

    def _lockstep_send(self) -> None:
        stamp = self._steps * self._dt_ns
        self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(stamp, 1_000_000_000)
        self._clock_pub.publish(self._clock_msg)
        self._publish_demand()
        self._step_demand_pub.publish(step_demand(stamp, float(self._plant.demand)))
        self._publish_state()
        self._sender.sent(stamp, time.monotonic_ns())

    def _on_ack(self, msg: Header) -> None:
        try:
            gear = graph.decode_ack(msg.frame_id)
        except FrameError as err:
            self._counts['rejected_gear_commands'] += 1
            self.get_logger().warning(str(err))
            return
        sender = self._sender
        if gear is None:
            if sender.on_ready(matched=self._writers_matched()):
                self._lockstep_send()
            return
        if not sender.on_answer(stamp_ns(msg)):
            return
        self._controller_seen = True
        try:
            self._plant.request_gear(gear)
        except ConfigError as err:
            self._counts['rejected_gear_commands'] += 1
            self.get_logger().warning(f'rejected gear in rbla/step_ack: {err}')
        if self.finished:
            return
        self._advance(self._steps_per_control)
        if self.finished and not self._done_reported:
            self._done_reported = True
            self.get_logger().info(f'cycle complete at model time {self._plant.time_s:.3f} s')
            self._lockstep_send()  # the final state, answered like any other
            self._publish_diagnostics()
            return
        self._lockstep_send()

    # -- outputs --------------------------------------------------------------------------

    def _stamp_now(self) -> int:
        return (self._t0_ns or 0) + self._steps * self._dt_ns

    def _fill(self, msg: JointState, stamp: int, axle_speed: float,
              spring_angle: float) -> None:
        """One sample: the model's state, with these two sensor readings."""
        plant = self._plant
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        pos, vel, eff = msg.position, msg.velocity, msg.effort
        pos[0] = plant.axle_angle_rad
        vel[0] = axle_speed
        eff[0] = plant.axle_torque_nm
        pos[1] = spring_angle
        vel[1] = plant.spring_speed_rad_s
        eff[1] = plant.spring_torque_nm
        if self._model == 'rig':
            pos[2] = pos[0]
            vel[2] = vel[0]
            eff[2] = plant.handle_torque_nm
        pos[-1] = float(plant.engaged_gear)
        vel[-1] = 1.0 if plant.derailleur.shifting else 0.0

    def _measured(self) -> tuple[float, float]:
        """Axle speed and spring angle as the sensors report them now."""
        plant = self._plant
        speed, angle = plant.axle_speed_rad_s, plant.spring_angle_rad
        if self._faults is None:
            return speed, angle
        return self._faults.measure(self.model_time_s, speed, angle)

    def _publish_truth(self, stamp: int) -> None:
        if self._truth_pub is None:
            return
        self._fill(self._truth, stamp, self._plant.axle_speed_rad_s, self._plant.spring_angle_rad)
        self._dds.call(self._truth_pub.publish, self._truth)

    def _publish_faults(self) -> None:
        if self._faults_pub is None or self._faults is None:
            return
        stamp = self._stamp_now()
        msg = DiagnosticArray()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        for state in self._faults.report(self.model_time_s):
            f = state.fault
            msg.status.append(status_item(
                f.label, DiagnosticStatus.WARN if state.active else DiagnosticStatus.OK,
                'active' if state.active else 'inactive', {
                    'kind': f.kind, 'class': f.fault_class, 'target': f.target,
                    'start_s': f'{f.start_s:g}', 'end_s': f'{f.end_s:g}',
                    'affected': state.affected, **{k: f'{v:g}' for k, v in f.params.items()}}))
        self._dds.call(self._faults_pub.publish, msg)

    def _publish_state(self) -> None:
        stamp = self._stamp_now()
        self._fill(self._js, stamp, *self._measured())
        self._dds.call(self._js_pub.publish, self._js)
        self._publish_truth(stamp)
        self._counts['published_states'] += 1
        plant = self._plant
        accounts = plant.energy_accounts() if self._energy_pub is not None else None
        if accounts is not None and self._energy_pub is not None:
            self._energy.data = array.array('d', accounts)
            self._dds.call(self._energy_pub.publish, self._energy)

    def _publish_demand(self) -> None:
        self._demand_msg.data = float(self._plant.demand)
        self._dds.call(self._demand_pub.publish, self._demand_msg)

    def _publish_engaged(self) -> None:
        self._last_engaged = self._plant.engaged_gear
        self._dds.call(self._engaged_pub.publish, UInt8(data=self._last_engaged))

    def period_errors_us(self) -> tuple[float, float, float, int]:
        """p50, p99 and max of |tick interval - tick period| of the wall loop [us], and count."""
        return self._hist.summary()

    def _publish_diagnostics(self) -> None:
        plant = self._plant
        controllers = self.count_publishers(graph.GEAR)
        lost = self._controller_seen and (
            self._port.link.timed_out if self._port is not None
            else controllers == 0 and self._timing != 'lockstep')
        schedule = self._schedule
        if schedule is not None:
            self._counts['overrun_ticks'] = schedule.overrun_ticks
            self._counts['missed_deadlines'] = schedule.missed_deadlines
        # Fast DDS's shared memory can block a publish 333 ms (docs/timing.md): a wall-time rig
        # on it is a warning, whatever else holds.
        shm = self._timing == 'wall' and dds_transports().shared_memory
        trouble = (self._counts['skipped_steps'] or self._counts['rejected_gear_commands']
                   or plant.limit_events or lost or shm
                   or self._sender.timeouts)
        level = DiagnosticStatus.WARN if trouble else DiagnosticStatus.OK
        if self._failure is not None:
            level, message = DiagnosticStatus.ERROR, str(self._failure)
        elif self._waiting:
            message = 'waiting for the controller'
        elif self._hold_for_readers and self._held():
            message = ('waiting for a reader of rbla/truth' if self._port is not None else
                       f'waiting for {self._min_subscribers} joint_states readers '
                       f'({self._js_pub.get_subscription_count()} matched)')
        elif self.finished:
            message = 'cycle complete'
        elif lost:
            message = 'no controller: running on the last gear'
        else:
            message = 'running' if not trouble else 'running with faults (see values)'
        if shm:
            message += ('; DDS uses Fast DDS shared memory, which can block a publish 333 ms '
                        '(use the UDPv4 loopback profile: docs/running.md)')
        if self._dds.stalls:
            message += (f'; DDS stalled the process {self._dds.stalls} time(s), a publish '
                        f'blocked {self._dds.worst_ns / 1e6:.0f} ms (middleware_stalls)')
        p50, p99, worst, samples = self.period_errors_us()
        values: dict[str, object] = {
            'model_time_s': f'{plant.time_s:.3f}', 'steps': self._steps,
            'timing': self._timing, 'phase': plant.phase, 'demand': plant.demand,
            'engaged_gear': plant.engaged_gear, 'shifting': plant.derailleur.shifting,
            'spring_angle_rad': f'{plant.spring_angle_rad:.5f}',
            'spring_energy_j': f'{plant.spring_energy_j:.4f}',
            'controller_publishers': controllers,
            'period_error_p50_us': f'{p50:.1f}', 'period_error_p99_us': f'{p99:.1f}',
            'period_error_max_us': f'{worst:.1f}', 'period_samples': samples,
            'limit_events': plant.limit_events,
            'tick_period_ms': f'{self._dt_s * self._steps_per_tick * 1e3:g}',
            'host_steal_ms': self._host_steal_ms(),
            'middleware_stalls': self._dds.stalls,
            'middleware_slow_publishes': self._dds.slow_calls,
            'middleware_blocked_max_ms': f'{self._dds.worst_ns / 1e6:.1f}',
            'stamp_reanchors': self._anchor.reanchors,
            'gc_pauses': realtime.GC.describe(),
            'scheduling': self._grant.describe(),
            'timing_thread': ('not started' if self._thread_grant is None
                              else self._thread_grant.describe()),
        }
        values.update(self._counts)
        sender = self._sender
        values.update(lockstep_timeouts=sender.timeouts, stray_acks=sender.stray_answers,
                      ready_resends=sender.ready_resends)
        if self._port is not None:
            values.update(self._port.diagnostics())
        if self._faults is not None:
            values['faults_active'] = ', '.join(
                self._faults.schedule.active_labels(self.model_time_s)) or 'none'
        self._dds.call(self._diag_pub.publish, status(self, level, message, values))

    def destroy_node(self) -> None:
        """Stop the timing thread before the node goes, and log the run's timing figures."""
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        p50, p99, worst, samples = self.period_errors_us()
        schedule = self._schedule
        log_summary(self, {
            'missed_deadlines': schedule.missed_deadlines if schedule else 0,
            'skipped_steps': self._counts['skipped_steps'],
            'period_error_p99_us': f'{p99:.1f}', 'period_error_max_us': f'{worst:.1f}',
            'host_steal_ms': self._host_steal_ms(),
            'middleware_stalls': self._dds.stalls,
            'middleware_slow_publishes': self._dds.slow_calls,
            'middleware_blocked_max_ms': f'{self._dds.worst_ns / 1e6:.1f}',
            'scheduling': (self._thread_grant or self._grant).describe(),
            'gc_pauses': realtime.GC.describe(),
            'failure': str(self._failure) if self._failure else 'none'})
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rbla_ros plant_emulator``."""
    return run(PlantEmulator, args)


if __name__ == '__main__':
    raise SystemExit(main())
