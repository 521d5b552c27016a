"""The emulated rig's own process: ``python -m rbla_ros.ecu.process``, started by :mod:`.link`.

It never imports rclpy.  It reads one JSON line of set-up from stdin (the plant's parameter
values, the two rings' names, the two pipes' descriptors, the scheduling it should ask for),
then runs the wall loop (:class:`~rbla_ros.ecu.wall.WallLoop`) in its main thread at
SCHED_FIFO ``realtime_priority`` where allowed, with 1 ns timer slack and the garbage collector
off once start-up is frozen.  Like the rig's firmware it owns its CAN port when
``can_interface`` is set, and sends its frames itself.

* samples go to the node through the sample ring (:mod:`.ring`), one notify byte per tick on
  the notify pipe (never blocking: a full pipe means the node is behind, and the ring holds
  the rows);
* gear commands, the start and the stop come from the node through the command ring;
* status goes to the node as JSON lines on the status pipe, every ``STATUS_PERIOD_S`` and at
  once when the CAN fail-safe trips or lets go; each fault edge goes as a line of its own
  (every fault's state); once more at exit (``final``).

It exits when told, when the node's process is gone (its parent changed), or, with a failure
in the status line and status 1, when its loop raised.
"""

from __future__ import annotations

import ctypes
import gc
import json
import os
import sys
import time
import traceback
from typing import Any, TYPE_CHECKING

from rbla_ros.control import realtime
from rbla_ros.ecu.ring import ShmRing
from rbla_ros.ecu.runner import PlantRunner
from rbla_ros.ecu.wall import WallLoop
from rbla_ros.errors import check_injected
from rbla_ros.params import settings
from rbla_ros.params.settings import CanPortSettings

if TYPE_CHECKING:
    from rbla_ros.can.codec import RigState
    from rbla_ros.can.failsafe import RigFailSafe
    from rbla_ros.can.rig_port import RigCanPort

#: Command ring kinds (column 0; column 1 is the value).
GEAR, START, STOP, QUIET = 0, 1, 2, 3
#: Status line period [s].
STATUS_PERIOD_S = 0.1
#: prctl option that sets this thread's timer slack [ns] (linux/prctl.h).
PR_SET_TIMERSLACK = 29
#: The name the loop goes by (RBLA_FAIL_THREAD names it to inject a fault).
LOOP_NAME = 'rbla_plant_rt'


class Log:
    """The port's logger: lines on stderr, which the node's log shares."""

    def _line(self, level: str, text: str) -> None:
        print(f'[{level}] [rig_ecu]: {text}', file=sys.stderr, flush=True)

    def info(self, text: str) -> None:
        """An INFO line."""
        self._line('INFO', text)

    def warning(self, text: str) -> None:
        """A WARN line."""
        self._line('WARN', text)

    def error(self, text: str) -> None:
        """An ERROR line."""
        self._line('ERROR', text)


def failsafe_for(port: RigCanPort, values: dict[str, Any]) -> RigFailSafe:
    """The rig's fail-safe for ``port``, from the plant's parameters (docs/can.md).

    The room below the stop is the controller's slip margin (``slip_margin_rad``, its default
    where the plant's file does not set it): that much and one shift's travel in the brake gear
    lie between where the controller stops braking and the strap's stop.
    """
    from rbla_ros.can.failsafe import FailSafeConfig, RigFailSafe
    from rbla_ros.params.specs import build_spring, build_transmission, CONTROLLER_PARAMS

    trans = build_transmission(values)
    slip = next(s.default for s in CONTROLLER_PARAMS if s.name == 'slip_margin_rad')
    speeds = [abs(float(v)) for v, d in zip(values['profile.value'], values['profile.drive'],
                                            strict=False) if d == 'speed'] or [0.0]
    codec = port.link.codec
    config = FailSafeConfig.derive(
        command_cycle_s=codec.cycle_time_s('GearCommand'),
        heartbeat_cycle_s=codec.cycle_time_s('ControllerHeartbeat'),
        rx_timeout_s=float(values['can_rx_timeout_s']),
        stop_rad=build_spring(values).wound_limit_rad,
        room_rad=float(values.get('slip_margin_rad', slip)),
        brake_rate=trans.spring_rate(trans.brake_gear),
        shift_travel_rad=float(values['shift_travel_rad']),
        max_axle_speed_rad_s=max(speeds), shift_time_s=float(values['shift_time_s']),
        idle_gear=trans.idle_gear, brake_gear=trans.brake_gear)
    return RigFailSafe(config)


class Ecu:
    """The rig's process: its loop, its port, its rings and pipes."""

    def __init__(self, setup: dict[str, Any]) -> None:
        values = setup['values']
        s = settings.build(settings.PlantSettings, dict(values))
        self.parent = os.getppid()
        #: In a thread of the node's process (a python-can virtual bus), not a process of its own.
        self.in_process = bool(setup.get('in_process'))
        self.log = Log()
        self.port = None
        port_settings = settings.build(CanPortSettings, dict(values)) if s.can_interface else None
        if port_settings is not None:
            from rbla_ros.can.rig_port import RigCanPort

            self.port = RigCanPort.from_settings(port_settings)
        self.runner = PlantRunner(values, bus=self.port is not None)
        self.runner.streaming = self.port is None
        if self.port is not None and self.runner.faults is not None:
            self.port.attach_faults(self.runner.faults)
        if (self.port is not None and port_settings is not None and port_settings.can_failsafe
                and values.get('model', 'rig') == 'rig'):
            self.port.failsafe = failsafe_for(self.port, values)
        rings = setup.get('rings')  # in a thread of the node: its own rings, seen from here
        self.samples: ShmRing = rings[0] if rings else ShmRing.attach(setup['samples'])
        self.commands: ShmRing = rings[1] if rings else ShmRing.attach(setup['commands'])
        self.notify_fd, self.status_fd = int(setup['notify_fd']), int(setup['status_fd'])
        os.set_blocking(self.notify_fd, False)
        os.set_blocking(self.status_fd, False)
        self.wait_for_controller = s.wait_for_controller
        self.started = False  # the node's go (its readers are matched)
        self.controller_seen = False
        self.fail_after_s = setup.get('fail_after_s')
        self.status_lost = 0
        steps = s.steps_in(self.port.state_cycle_s if self.port else 1.0 / s.publish_rate_hz,
                           'can_interface' if self.port else 'publish_rate_hz')
        self.loop = WallLoop(self.runner, self.samples, steps_per_tick=steps,
                             max_catchup_steps=s.max_catchup_steps,
                             spin_margin_ns=int(s.spin_margin_us * 1000), inputs=self.inputs,
                             outputs=self.outputs if self.port else None, on_tick=self.on_tick,
                             truth_per_tick=self.port is not None,
                             wall_stamps=bool(setup.get('wall_stamps', True)))
        self._wanted = (int(setup.get('priority', 0)), list(setup.get('cpus') or []),
                        bool(setup.get('lock_memory', False)) and not self.in_process,
                        int(setup.get('cpu_latency_us', -1)))
        self.grant = realtime.RealtimeGrant(0, (), False)
        self.slack = 'default'
        self.steal0_ns = realtime.host_steal_ns()
        self.started_s = time.monotonic()
        self._next_status_s = 0.0
        self._edges_sent = 0
        self._edge_sent: tuple[bool, tuple[bool, int] | None, int] | None = None
        self.failure = self.failure_kind = ''

    @staticmethod
    def _timer_slack() -> str:
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_TIMERSLACK, 1, 0, 0, 0)
        except (OSError, AttributeError) as err:
            return f'default ({err})'
        return '1 ns'

    # -- the loop's callbacks -----------------------------------------------------------------

    def inputs(self, now_s: float) -> None:
        """Commands from the node; over CAN, the bus; the hold released once both allow."""
        for _, row in self.commands.drain():
            kind = int(row[0])
            if kind == GEAR:
                self.apply_gear_command(int(row[1]))
            elif kind == START:
                self.started = True
            elif kind == STOP:
                self.loop.stop()
            elif kind == QUIET:  # a lifecycle deactivate (1) or activate (0) of the node
                self.runner.quiet(bool(row[1]), None if row[1] else self.samples)
        if self.port is not None:
            self.port.poll(self, now_s)
        if self.loop.held and self.started and (self.controller_seen
                                                or not self.wait_for_controller):
            self.loop.held = False
        if not self.in_process and os.getppid() != self.parent:
            self.loop.stop()  # the node is gone: so is the rig
        check_injected(LOOP_NAME, self.started_s, self.fail_after_s)

    def outputs(self, now_s: float) -> None:
        """Over CAN: the tick's frames."""
        if self.port is not None:
            self.port.send_state(self, now_s)

    def on_tick(self, now_ns: int) -> None:
        """Wake the node, and send a status line when one is due or a fault changed."""
        try:
            os.write(self.notify_fd, b'.')
        except BlockingIOError:
            pass  # the node is behind; the ring holds its rows
        if self.loop.fault_edges != self._edges_sent:
            self._edges_sent = self.loop.fault_edges
            self.send({'type': 'faults', 'stamp_ns': self.runner.stamp_ns(),
                       'faults': self.runner.fault_report()})
        failsafe = None if self.port is None else self.port.failsafe
        senders = 0 if self.port is None else self.port.link.sender_fault(now_ns * 1e-9)[0]
        edge = (self.runner.inactive,
                None if failsafe is None else (failsafe.active, failsafe.trips), senders)
        if now_ns * 1e-9 >= self._next_status_s or edge != self._edge_sent:
            self._next_status_s = now_ns * 1e-9 + STATUS_PERIOD_S
            self._edge_sent = edge
            self.send(self.status())

    # -- the port's plant side (rbla_ros.can.rig_port.PlantSide) ------------------------------

    def apply_gear_command(self, gear: int) -> None:
        """A gear command (the node's, or a GearCommand frame)."""
        why = self.runner.command(gear)
        if why is None:
            self.controller_seen = True
        else:
            self.log.warning(f'rejected gear command: {why}')

    def rig_sample(self) -> tuple[RigState, int]:
        """The sample the port sends now, stamped like joint_states, and the engaged gear."""
        from rbla_ros.can.codec import RigState  # cantools: only for a rig on a bus

        runner = self.runner
        plant = runner.plant
        speed, angle = runner.measured()
        return (RigState(axle_speed=speed, spring_angle=angle,
                         axle_torque=plant.axle_torque_nm, axle_angle=plant.axle_angle_rad,
                         spring_torque=plant.spring_torque_nm,
                         spring_speed=plant.spring_speed_rad_s,
                         handle_torque=plant.handle_torque_nm, demand=float(plant.demand),
                         sample_time_us=runner.stamp_ns() // 1000), plant.engaged_gear)

    @property
    def model_time_s(self) -> float:
        """Model time [s]."""
        return self.runner.model_time_s

    def get_logger(self) -> Log:
        """The port logs through stderr."""
        return self.log

    # -- status -------------------------------------------------------------------------------

    def status(self, final: bool = False) -> dict[str, object]:
        """Everything the node's /diagnostics and summary need from here."""
        values: dict[str, object] = {
            'type': 'status', 'final': final, 'held': self.loop.held,
            'inactive': self.runner.inactive,
            'controller_seen': self.controller_seen, 'failure': self.failure,
            'failure_kind': self.failure_kind,
            **self.runner.state(), **self.loop.timing(),
            'ring_overflows': self.samples.overflows, 'status_lost': self.status_lost,
            'host_steal_ms': (realtime.host_steal_ns() - self.steal0_ns) // 1_000_000,
            'scheduling': self.grant.describe(), 'timer_slack': self.slack,
            'gc_pauses': (realtime.GC.describe() if self.in_process else
                          'collector off in the rig process'), 'pid': os.getpid(),
            'rig_process': 'a thread of the node (virtual bus)' if self.in_process else 'own',
            'rclpy_imported': 'rclpy' in sys.modules}
        if self.port is not None:
            values.update(self.port.diagnostics())
            values['link_timed_out'] = self.port.link.timed_out
        if self.runner.faults is not None:
            values['faults_active'] = ', '.join(
                self.runner.faults.schedule.active_labels(self.runner.model_time_s)) or 'none'
        return values

    def send(self, message: dict[str, object]) -> None:
        """One JSON line to the node; dropped (and counted) if the pipe is full."""
        try:
            os.write(self.status_fd, json.dumps(message).encode() + b'\n')
        except BlockingIOError:
            self.status_lost += 1
        except BrokenPipeError:
            self.loop.stop()

    def run(self) -> int:
        """The loop until stopped; the exit status."""
        # The loop's thread (the process's main thread, or the node's rbla_plant_rt) takes the
        # scheduling; in a thread of the node, memory stays as the node locked it.
        priority, cpus, lock, latency = self._wanted
        self.grant = realtime.request(priority, cpus=cpus or None, lock_memory=lock,
                                      whole_process=False, cpu_latency_us=latency)
        self.slack = self._timer_slack()
        realtime.GC.freeze()
        if not self.in_process:
            gc.disable()  # refcounting still frees; no collection can pause a tick
        code = 0
        try:
            self.loop.run()
        except Exception as err:  # noqa: BLE001 - whatever stops the rig is reported
            self.failure, self.failure_kind = str(err), type(err).__name__
            self.log.error(f'thread {LOOP_NAME} died: {self.failure_kind}: {err}\n'
                           f'{traceback.format_exc()}')
            code = 1
        finally:
            if self.port is not None:
                self.port.close()
            self.loop.finish()  # the last misses' steal is accounted too
            os.set_blocking(self.status_fd, True)
            try:
                self.send(self.status(final=True))
            finally:
                self.samples.close()
                self.commands.close()
                realtime.relinquish(unlock_memory=not self.in_process)
        return code


def main() -> int:
    """Entry point: the set-up line on stdin, then the loop."""
    setup = json.loads(sys.stdin.readline())
    return Ecu(setup).run()


if __name__ == '__main__':
    raise SystemExit(main())
