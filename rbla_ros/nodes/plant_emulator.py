"""plant_emulator: the rig or sedan model, publishing what the sensors would."""

from __future__ import annotations

import dataclasses
import operator
import threading
import time
from typing import TYPE_CHECKING

from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import UInt8

from rbla_ros import graph
from rbla_ros.can.failsafe import FAILSAFE_HOLDING
from rbla_ros.can.rig_port import RigCanPort
from rbla_ros.control import realtime
from rbla_ros.ecu.link import EcuLink
from rbla_ros.ecu.report import count, plant_level
from rbla_ros.ecu.runner import OneRow, PlantRunner
from rbla_ros.ecu.stepping import FollowStepper
from rbla_ros.errors import injected_fault, InjectedFaultError
from rbla_ros.nodes.common import (
    dds_transports,
    declare_all,
    declare_model,
    guarded_thread,
    injected_stall,
    LATCHED_QOS,
    log_summary,
    request_realtime,
    run,
    status,
    ThreadGuard,
)
from rbla_ros.nodes.plant_lockstep import LockstepTopics
from rbla_ros.nodes.plant_outputs import PlantOutputs
from rbla_ros.params import settings
from rbla_ros.params.settings import CanPortSettings, PlantSettings, RealtimeSettings
from rbla_ros.params.specs import plant_specs

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.parameter import Parameter

#: The rig loop's name (RBLA_FAIL_THREAD names it to inject a fault); the node's relay of it
#: goes by the same name, and reports the loop's death as its own.
WALL_THREAD = 'rbla_plant_rt'


class PlantEmulator(ThreadGuard, Node):
    """The rig or the sedan and its topics, in one of three timings (``timing``, docs/timing.md).

    * ``wall``: the rig runs in a real-time process of its own (:mod:`rbla_ros.ecu`), with its
      CAN port when ``can_interface`` is set; this node relays its samples from a shared-memory
      ring and its gear commands to it, so no publish here can delay a step;
    * ``lockstep``: model time is sim time; one control period per ``rbla/step_ack``;
    * ``follow``: steps on the node clock from a timer (``use_sim_time``, an external /clock).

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
        self._timing, self._s = s.timing, s
        self.events_executor = s.timing == 'lockstep'
        self._runner = PlantRunner(values, bus=bool(s.can_interface))  # checks every value
        if s.can_interface:
            RigCanPort.from_settings(settings.build(CanPortSettings, values))  # checks the DBC
        self._out = PlantOutputs(self, model=model, faults=bool(s.fault_file),
                                 slow_ns=int(1e9 / s.publish_rate_hz))
        self._diag_pub = self._out.diag_pub  # ThreadGuard's
        wanted = settings.build(RealtimeSettings, values)
        wall = s.timing == 'wall'
        # The rig's process takes realtime_priority; this node runs one below it.
        self._grant = request_realtime(self, dataclasses.replace(
            wanted, realtime_priority=max(wanted.realtime_priority - 1, 0) if wall else 0,
            lock_memory=False, cpu_latency_us=-1))
        self._status: dict[str, object] = {}
        self.controller_seen = False
        self._started = not s.wait_for_controller
        self._exiting = False
        self._stall = injected_stall()
        self._out.engaged(self._runner.plant.engaged_gear)
        self.create_subscription(UInt8, graph.GEAR, self._on_gear, LATCHED_QOS)
        self.create_timer(s.diagnostics_period_s, self._publish_diagnostics)
        self._urgent = self.create_guard_condition(self._publish_diagnostics) if wall else None
        if s.exit_when_finished:
            self.create_timer(0.05, self._exit_if_finished,
                              clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self._link: EcuLink | None = None
        self._thread: threading.Thread | None = None
        if wall:
            self._link = EcuLink(values, priority=wanted.realtime_priority, cpus=wanted.cpus(),
                                 lock_memory=wanted.lock_memory,
                                 cpu_latency_us=wanted.cpu_latency_us,
                                 wall_stamps=not self.get_parameter('use_sim_time').value,
                                 fail_after_s=injected_fault(WALL_THREAD),
                                 in_process=s.rig_in_process or s.can_interface == 'virtual')
            if self._started:
                self._link.start()
            self._thread = guarded_thread(self, self._relay, WALL_THREAD, self._on_failure)
        elif s.timing == 'follow':
            self._follow = FollowStepper(self._runner, max_catchup=s.max_catchup_steps)
            self._sink = OneRow(self._out.row)
            self.create_timer(self._runner.dt_s, self._follow_tick)
        else:
            self._lockstep = LockstepTopics(self, self._runner, self._out, s)
        self.get_logger().info(f'{model} plant, {s.rate_hz:g} Hz, timing {s.timing}'
                               + ('' if self._started else ' (waiting for the controller)'))

    # -- inputs and the start ---------------------------------------------------------------

    def _on_gear(self, msg: UInt8) -> None:
        self.controller_seen = True
        if self._link is not None:
            self._link.gear(int(msg.data))  # the rig's process checks and counts it
        elif self._timing == 'follow':
            why = self._runner.command(int(msg.data))
            if why:
                self.get_logger().warning(f'rejected derailleur/gear command: {why}')

    def _readers(self) -> tuple[int, int]:
        """Readers matched and wanted before the run may start (see ``start_subscribers``)."""
        if self._s.can_interface:
            return (1, 1) if self._out.truth_pub is None else (
                min(self._out.truth_pub.get_subscription_count(), 1), 1)
        return self._out.js_pub.get_subscription_count(), self._s.start_subscribers

    def _waiting_for(self) -> str:
        if self._timing != 'wall' or not self._status.get('held', True) or self._exiting:
            return ''
        if not self.controller_seen and self._s.wait_for_controller:
            return 'waiting for the controller'
        matched, wanted = self._readers()
        if matched < wanted:
            return ('waiting for a reader of rbla/truth' if self._s.can_interface else
                    f'waiting for {wanted} joint_states readers ({matched} matched)')
        return ''

    # -- wall: the relay of the rig's process ------------------------------------------------

    def _relay(self) -> None:
        link = self._link
        assert link is not None
        first = 0.0  # when the rig left t = 0 (the run's start, for RBLA_STALL_PUBLISH)
        while link.final is None:
            if not self._started and operator.ge(*self._readers()):
                self._started = True
                link.start()
                self.get_logger().info(f'starting: {self._out.js_pub.get_subscription_count()} '
                                       'joint_states readers matched')
            rows, lines = link.wait(0.05)
            first = first or (time.monotonic() if self._status.get('held') is False else 0.0)
            if self._stall and first and time.monotonic() - first >= self._stall[0]:
                self._out.dds.call(time.sleep, self._stall[1])  # a publish that blocks
                self._stall = None
            was, self._status = self._status, self._out.relay(rows, lines) or self._status
            if self._urgent and self._status.get(FAILSAFE_HOLDING) != was.get(FAILSAFE_HOLDING):
                self._urgent.trigger()  # the rig idled (or let go) on its own: say so now
        self._status = link.final
        kind, text = str(link.final.get('failure_kind', '')), str(link.final.get('failure', ''))
        if text and self.context.ok():  # the rig's loop died: the node reports it as its own
            raise InjectedFaultError(text) if kind == 'InjectedFaultError' else RuntimeError(
                f'the rig process: {text}')

    # -- follow and lock-step: the runner in this process ------------------------------------

    def _follow_tick(self) -> None:
        self._started = self._started or self.controller_seen
        if self._follow.tick(self.get_clock().now().nanoseconds, self._sink,
                             started=self._started):
            self._out.faults(self._runner.stamp_ns(), self._runner.fault_report())
        self._status = {**self._runner.state(), **self._follow.status()}

    # -- diagnostics, the end -----------------------------------------------------------------

    @property
    def finished(self) -> bool:
        """True once the run is over (the rig process's word, in wall time)."""
        return bool(self._status.get('finished')) if self._link else self._runner.finished

    @property
    def status_values(self) -> dict[str, object]:
        """The rig's figures now: the rig process's last status, or the runner's."""
        if self._timing == 'lockstep':
            return {**self._runner.state(), **self._lockstep.status()}
        return self._status

    def _publish_diagnostics(self) -> None:
        controllers = self.count_publishers(graph.GEAR)
        st, dds = self.status_values, self._out.dds
        lost = self.controller_seen and (bool(st.get('link_timed_out')) if self._s.can_interface
                                          else controllers == 0 and self._timing != 'lockstep')
        level, message = plant_level(
            st, failure=str(self._failure or ''), waiting_for=self._waiting_for(), lost=lost,
            shared_memory=self._timing == 'wall' and dds_transports().shared_memory,
            slow_publishes=dds.stalls, blocked_max_ms=dds.worst_ns / 1e6,
            lockstep_timeouts=count(st, 'lockstep_timeouts'))
        values = self._out.values(st, timing=self._timing, controller_publishers=controllers,
                                  node_scheduling=self._grant.describe())
        values.setdefault('scheduling', self._grant.describe())
        values.setdefault('gc_pauses', realtime.GC.describe())
        self._out.diag_pub.publish(status(self, bytes([level]), message, values))

    def _exit_if_finished(self) -> None:
        """exit_when_finished: once finished, report, wait for the readers' acks, and exit."""
        if not self.finished or self._exiting:
            return
        self._exiting = True
        self.get_logger().info('run finished; exiting')
        self._stop_rig()
        self._publish_diagnostics()
        self._out.wait_for_acks(Duration(seconds=2.0))
        self.context.try_shutdown()

    def _stop_rig(self) -> None:
        if self._link is not None:
            self._link.request_stop()
            if self._thread is not None and self._thread is not threading.current_thread():
                self._thread.join(timeout=3.0)  # the relay ends with the rig's final status
            self._link.close()
            self._status = self._link.final or self._status

    def destroy_node(self) -> None:
        """Stop the rig's process before the node goes, and log the run's figures."""
        self._stop_rig()
        log_summary(self, self._out.summary(self.status_values, scheduling=self._grant.describe(),
                                            failure=str(self._failure or 'none')))
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rbla_ros plant_emulator``."""
    return run(PlantEmulator, args)


if __name__ == '__main__':
    raise SystemExit(main())
