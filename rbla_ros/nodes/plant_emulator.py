"""plant_emulator: the rig or sedan model, publishing what the sensors would."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.duration import Duration
from std_msgs.msg import UInt8

from rbla_ros import graph
from rbla_ros.control import realtime
from rbla_ros.ecu.report import count, plant_level
from rbla_ros.ecu.runner import OneRow, PlantRunner
from rbla_ros.ecu.stepping import FollowStepper
from rbla_ros.nodes.commander import CommandInput, worse
from rbla_ros.nodes.common import (
    current_values,
    dds_transports,
    declare_all,
    declare_model,
    DIAGNOSTICS_QOS,
    injected_stall,
    LATCHED_QOS,
    log_summary,
    request_realtime,
    run,
    status,
    ThreadGuard,
)
from rbla_ros.nodes.managed import ManagedNode
from rbla_ros.nodes.plant_lockstep import LockstepTopics
from rbla_ros.nodes.plant_outputs import PlantOutputs
from rbla_ros.params import settings
from rbla_ros.params.settings import CanPortSettings, PlantSettings, RealtimeSettings
from rbla_ros.params.specs import plant_specs

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from rbla_ros.nodes.plant_wall import WallRelay


class PlantEmulator(ThreadGuard, ManagedNode):
    """The rig or the sedan and its topics, in one of three timings (``timing``, docs/timing.md).

    * ``wall``: the rig runs in a real-time process of its own (:mod:`rbla_ros.ecu`), with its
      CAN port when ``can_interface`` is set; this node relays its samples from a shared-memory
      ring and its gear commands to it, so no publish here can delay a step;
    * ``lockstep``: model time is sim time; one control period per ``rbla/step_ack``;
    * ``follow``: steps on the node clock from a timer (``use_sim_time``, an external /clock).

    A managed node (:mod:`.managed`): configure checks the parameters and starts the rig's
    process, which opens its bus; activate lets the rig run and publish; deactivate idles the
    derailleur and silences the rig (it steps on in idle); cleanup stops it.  Parameters can
    change only while unconfigured.
    """

    fixed = ('model',)

    def __init__(self, *, context: Context | None = None,
                 parameter_overrides: list[Parameter] | None = None) -> None:
        super().__init__('plant_emulator', context=context,
                         parameter_overrides=parameter_overrides)
        self._model = declare_model(self)
        self._specs = plant_specs(self._model)[1:]
        declare_all(self, self._specs, managed=True)  # types and ranges now; the rest in configure
        self._diag_pub = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS,
                                               DIAGNOSTICS_QOS)
        self._diag_timer = self.create_timer(
            float(self.get_parameter('diagnostics_period_s').value), self._publish_diagnostics)
        self._status: dict[str, object] = {}
        self._wall: WallRelay | None = None
        self._timing, self._grant = 'unconfigured', realtime.RealtimeGrant(0, (), False)
        self._out: PlantOutputs | None = None
        self._exiting = False
        self.controller_seen = False
        self.events_executor = str(self.get_parameter('timing').value) == 'lockstep'
        # Lock-step takes its gears from rbla/step_ack, on the EventsExecutor (which cannot
        # give the message info the commander's gate needs); wall and follow through the gate.
        self._commands: CommandInput | None = None
        if self.events_executor:
            self.create_subscription(UInt8, graph.GEAR, self._on_gear, LATCHED_QOS)
        else:
            self._commands = CommandInput(self, self._on_gear_command,
                                          on_change=self._publish_diagnostics)
        self.lock_parameters()
        self.autostart()

    def configure(self) -> None:
        """Check every value, start the rig's process (it opens the bus), make the topics."""
        values = current_values(self, self._specs)
        values['model'] = model = self._model
        s = settings.build(PlantSettings, values)
        if self._commands is not None:
            self._commands.configure()  # a ConfigError names commander
        self._timing, self._s = s.timing, s
        self._runner = PlantRunner(values, bus=bool(s.can_interface))  # checks every value
        if s.can_interface:  # python-can and cantools only for a rig on a bus (0.1 s)
            from rbla_ros.can.rig_port import RigCanPort

            RigCanPort.from_settings(settings.build(CanPortSettings, values))  # checks the DBC
        self._out = out = PlantOutputs(self, model=model, faults=bool(s.fault_file),
                                       slow_ns=int(1e9 / s.publish_rate_hz),
                                       diag_pub=self._diag_pub)
        self._diag_timer.timer_period_ns = int(s.diagnostics_period_s * 1e9)
        wanted = settings.build(RealtimeSettings, values)
        wall = s.timing == 'wall'
        # The rig's process takes realtime_priority; this node runs one below it.
        self._grant = request_realtime(self, dataclasses.replace(
            wanted, realtime_priority=max(wanted.realtime_priority - 1, 0) if wall else 0,
            lock_memory=False, cpu_latency_us=-1))
        self._started = not s.wait_for_controller
        if s.exit_when_finished:
            self.owned(self.create_timer(0.05, self._exit_if_finished,
                                         clock=RosClock(clock_type=ClockType.STEADY_TIME)))
        if wall:  # the rig's own process: its imports (cantools among them) only here
            from rbla_ros.nodes.plant_wall import WallRelay

            self._wall = WallRelay(self, values, s, wanted, out, stall=injected_stall(),
                                   urgent=self.owned(
                                       self.create_guard_condition(self._publish_diagnostics),
                                       self.destroy_guard_condition))
        elif s.timing == 'follow':
            self._follow = FollowStepper(self._runner, max_catchup=s.max_catchup_steps)
            self._sink = OneRow(out.row)
            self.owned(self.create_timer(self._runner.dt_s, self._follow_tick))
        else:
            self._lockstep = LockstepTopics(self, self._runner, out, s)
        for pub in out.publishers:
            self.owned(pub)
        self.get_logger().info(f'{model} plant, {s.rate_hz:g} Hz, timing {s.timing}'
                               + ('' if self._started else ' (waiting for the controller)'))

    def activate(self) -> None:
        """Let the rig leave t = 0 (once its readers are there), or go on where it idled."""
        assert self._out is not None
        if self._wall is None or not self._wall.started:  # later, the rig's resume row says it
            self._out.engaged(self._runner.plant.engaged_gear)
        self._quiet(False)

    def deactivate(self) -> None:
        """The derailleur to idle, and nothing published or sent until the next activate."""
        self._quiet(True)

    def _quiet(self, inactive: bool) -> None:
        if self._wall is not None:
            self._wall.quiet(inactive)
        else:
            self._runner.quiet(inactive, None if inactive or self._timing == 'lockstep'
                               else self._sink)

    def release(self) -> None:
        """Stop the rig's process (it closes the bus)."""
        self._stop_rig()
        self._wall = None

    # -- inputs and the start ---------------------------------------------------------------

    def _on_gear(self, msg: UInt8) -> None:
        self._on_gear_command(int(msg.data))

    def _on_gear_command(self, gear: int) -> None:
        """A command from the commander (the gate dropped everyone else's)."""
        self.controller_seen = True
        if self._wall is not None:
            self._wall.link.gear(gear)  # the rig's process checks and counts it
        elif self._timing == 'follow':
            why = self._runner.command(gear)
            if why:
                self.get_logger().warning(f'rejected derailleur/gear command: {why}')

    # -- follow and lock-step: the runner in this process ------------------------------------

    def _follow_tick(self) -> None:
        assert self._out is not None
        self._started = self._started or self.controller_seen
        if self._follow.tick(self.get_clock().now().nanoseconds,
                             self._sink if self.active else None, started=self._started):
            self._out.faults(self._runner.stamp_ns(), self._runner.fault_report())
        self._status = {**self._runner.state(), **self._follow.status()}

    # -- diagnostics, the end -----------------------------------------------------------------

    @property
    def finished(self) -> bool:
        """True once the run is over (the rig process's word, in wall time)."""
        return bool(self.status_values.get('finished')) if self._timing == 'wall' \
            else self._runner.finished

    @property
    def status_values(self) -> dict[str, object]:
        """The rig's figures now: the rig process's last status, or the runner's."""
        if self._timing == 'lockstep':
            return {**self._runner.state(), **self._lockstep.status()}
        return self._wall.status if self._wall is not None else self._status

    def _publish_diagnostics(self) -> None:
        if self._out is None or not self.configured:  # unconfigured, or a transition failed
            self._diag_pub.publish(status(self, *self.lifecycle_status()))
            return
        controllers = self.count_publishers(graph.GEAR)
        st, dds = self.status_values, self._out.dds
        lost = self.controller_seen and (bool(st.get('link_timed_out')) if self._s.can_interface
                                          else controllers == 0 and self._timing != 'lockstep')
        level, message = plant_level(
            st, failure=str(self._failure or ''), lost=lost,
            waiting_for=self._wall.waiting_for() if self._wall and not self._exiting else '',
            shared_memory=self._timing == 'wall' and dds_transports().shared_memory,
            slow_publishes=dds.stalls, blocked_max_ms=dds.worst_ns / 1e6,
            lockstep_timeouts=count(st, 'lockstep_timeouts'), inactive=not self.active)
        values = self._out.values(st, timing=self._timing, controller_publishers=controllers,
                                  node_scheduling=self._grant.describe(),
                                  **self.lifecycle_values())
        if self._commands is not None:
            gate = self._commands.report()
            level, message = worse(level, message, gate)
            values.update(gate[2])
        values.setdefault('scheduling', self._grant.describe())
        values.setdefault('gc_pauses', realtime.GC.describe())
        self._out.diag_pub.publish(status(self, bytes([level]), message, values))

    def _exit_if_finished(self) -> None:
        """exit_when_finished: once finished, report, wait for the readers' acks, and exit."""
        if not self.finished or self._exiting:
            return
        self._exiting = True
        assert self._out is not None
        self.get_logger().info('run finished; exiting')
        self._stop_rig()
        self._publish_diagnostics()
        self._out.wait_for_acks(Duration(seconds=2.0))
        self.context.try_shutdown()

    def _stop_rig(self) -> None:
        if self._wall is not None:
            self._wall.stop()
            self._status = self._wall.status

    def report_now(self) -> None:
        """/diagnostics now (the error state's reason)."""
        self._publish_diagnostics()

    def destroy_node(self) -> None:
        """Stop the rig's process before the node goes, log the run's figures, shut down."""
        self._stop_rig()
        if self._out is not None:
            log_summary(self, self._out.summary(
                self.status_values, scheduling=self._grant.describe(),
                failure=str(self._failure or 'none')))
        self.finish()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rbla_ros plant_emulator``."""
    return run(PlantEmulator, args)


if __name__ == '__main__':
    raise SystemExit(main())
