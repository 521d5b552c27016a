"""plant_emulator: steps the benchtop-rig model and publishes what the rig's sensors would."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, UInt8

from rbla_ros.errors import ConfigError
from rbla_ros.nodes.common import declare_all, DIAGNOSTICS_QOS, LATCHED_QOS, run, STATE_QOS, status
from rbla_ros.params import build_profile, build_rig, check_plant_rates, PLANT_PARAMS
from rbla_ros.rig import RigModel

#: Joint names in joint_states, in order.
JOINT_NAMES = ['axle', 'spring', 'handle']


class PlantEmulator(Node):
    """Runs :class:`rbla_ros.rig.RigModel` on the node clock and publishes its state.

    Every parameter is read-only: rclpy itself refuses a change at run time.

    Time: the model is advanced in fixed steps of 1/rate_hz so that model time tracks the node
    clock (wall or /clock).  A tick that finds several steps due runs them all (up to
    ``max_catchup_steps``, counting an overrun); beyond that the missed steps are skipped and
    counted, so the model never silently drifts from the clock.
    """

    def __init__(self) -> None:
        super().__init__('plant_emulator')
        values = declare_all(self, PLANT_PARAMS)
        self._config = build_rig(values)
        self._profile = build_profile(values)
        self._publish_divider = check_plant_rates(values)
        self._demand_divider = int(round(float(values['rate_hz'])  # type: ignore[arg-type]
                                         / float(values['demand_rate_hz'])))  # type: ignore
        self._max_catchup = int(values['max_catchup_steps'])  # type: ignore[arg-type]
        self._waiting = bool(values['wait_for_controller'])
        self._dt_ns = int(round(1e9 / float(values['rate_hz'])))  # type: ignore[arg-type]
        self._dt_s = self._dt_ns * 1e-9

        self._model = RigModel(self._config)
        self._steps = 0
        self._t0_ns: int | None = None
        self._overrun_ticks = 0
        self._skipped_steps = 0
        self._rejected_gear = 0
        self._gear_commands = 0
        self._last_engaged = -1
        self._demand = 0.0
        self._phase_name = ''

        self._js = JointState()
        self._js.name = list(JOINT_NAMES)
        self._js_pub = self.create_publisher(JointState, 'joint_states', STATE_QOS)
        self._demand_pub = self.create_publisher(Float64, 'demand', STATE_QOS)
        self._engaged_pub = self.create_publisher(UInt8, 'derailleur/engaged', LATCHED_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.create_subscription(UInt8, 'derailleur/gear', self._on_gear, LATCHED_QOS)
        self.create_timer(self._dt_s, self._tick)
        self.create_timer(float(values['diagnostics_period_s']),  # type: ignore[arg-type]
                          self._publish_diagnostics)
        self._publish_engaged()
        self.get_logger().info(
            f'rig plant: k = {self._config.spring.stiffness_n_per_m / 1000.0:g} N/mm, '
            f'strap limit {self._config.spring.wound_limit_rad:.4g} rad, '
            f'{1.0 / self._dt_s:g} Hz, profile {self._profile.duration_s:g} s'
            + (' (waiting for the controller)' if self._waiting else ''))

    def _on_gear(self, msg: UInt8) -> None:
        self._gear_commands += 1
        try:
            self._model.request_gear(int(msg.data))
        except ConfigError as err:
            self._rejected_gear += 1
            self.get_logger().warning(f'rejected derailleur/gear command: {err}')
            return
        self._waiting = False

    def _tick(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if self._waiting or self._t0_ns is None:
            self._t0_ns = now_ns - self._steps * self._dt_ns
            if self._waiting:
                return
        due = (now_ns - self._t0_ns) // self._dt_ns - self._steps
        if due <= 0:
            return
        if due > 1:
            self._overrun_ticks += 1
        if due > self._max_catchup:
            skipped = due - self._max_catchup
            self._skipped_steps += skipped
            self._t0_ns += skipped * self._dt_ns
            due = self._max_catchup
        publish = False
        publish_demand = False
        for _ in range(due):
            _, phase = self._profile.phase_at(self._model.time_s)
            self._phase_name = phase.name
            self._demand = phase.demand
            self._model.step(self._dt_s, phase.drive, phase.value)
            self._steps += 1
            publish = publish or self._steps % self._publish_divider == 0
            publish_demand = publish_demand or self._steps % self._demand_divider == 0
        if publish:
            self._publish_state()
        if publish_demand:
            self._demand_pub.publish(Float64(data=self._demand))
        if self._model.engaged_gear != self._last_engaged:
            self._publish_engaged()

    def _publish_state(self) -> None:
        model = self._model
        assert self._t0_ns is not None
        self._js.header.stamp = Time(nanoseconds=self._t0_ns + self._steps * self._dt_ns,
                                     clock_type=self.get_clock().clock_type).to_msg()
        self._js.position = [model.axle_angle_rad, model.spring_angle_rad, model.axle_angle_rad]
        self._js.velocity = [model.axle_speed_rad_s, model.spring_speed_rad_s,
                             model.axle_speed_rad_s]
        self._js.effort = [model.axle_torque_nm, model.spring_torque_nm,
                           model.operator_torque_nm]
        self._js_pub.publish(self._js)

    def _publish_engaged(self) -> None:
        self._last_engaged = self._model.engaged_gear
        self._engaged_pub.publish(UInt8(data=self._last_engaged))

    def _publish_diagnostics(self) -> None:
        model = self._model
        trouble = self._skipped_steps or model.jam_count or self._rejected_gear
        level = DiagnosticStatus.WARN if trouble else DiagnosticStatus.OK
        message = 'waiting for the controller' if self._waiting else (
            'running' if not trouble else 'running with faults (see values)')
        self._diag_pub.publish(status(self, level, message, {
            'model_time_s': f'{model.time_s:.3f}',
            'steps': self._steps,
            'overrun_ticks': self._overrun_ticks,
            'skipped_steps': self._skipped_steps,
            'phase': self._phase_name,
            'demand': self._demand,
            'engaged_gear': model.engaged_gear,
            'shifting': model.derailleur.shifting,
            'spring_angle_rad': f'{model.spring_angle_rad:.5f}',
            'spring_energy_j': f'{model.spring_energy_j:.4f}',
            'strap_jams': model.jam_count,
            'gear_commands': self._gear_commands,
            'rejected_gear_commands': self._rejected_gear,
        }))


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rbla_ros plant_emulator``."""
    return run(PlantEmulator, args)


if __name__ == '__main__':
    raise SystemExit(main())
