"""A recording node: joint_states and gear topics into arrays, for the demo and the tests."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
import math
import time
from typing import Any

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String, UInt8

from rbla_ros import graph
from rbla_ros.apps.processes import NodeProcess
from rbla_ros.control import realtime
from rbla_ros.evaluation.analysis import RigRecording
from rbla_ros.nodes.common import LATCHED_QOS, STATE_QOS


class RigMonitor(Node):
    """Subscribes to a rig or sedan graph and keeps everything it hears.

    Gear events are stored as (receive time [s] on the node clock, value); ``energy`` is the
    latest ``rbla/energy`` account by label (sedan only); a missing ``handle`` joint is NaN.
    """

    def __init__(self, name: str = 'rig_monitor', *, namespace: str = '',
                 **kwargs: Any) -> None:
        super().__init__(name, namespace=namespace, **kwargs)
        self.rows: list[tuple[float, ...]] = []
        self.gear_commands: list[tuple[float, int]] = []
        self.engaged: list[tuple[float, int]] = []
        self.modes: list[tuple[float, str]] = []
        self.energy: dict[str, float] = {}
        self.create_subscription(JointState, graph.JOINT_STATES, self._on_state, STATE_QOS)
        self.create_subscription(Float64MultiArray, graph.ENERGY, self._on_energy, STATE_QOS)
        self.create_subscription(UInt8, graph.GEAR, self._on_gear, LATCHED_QOS)
        self.create_subscription(UInt8, graph.ENGAGED, self._on_engaged, LATCHED_QOS)
        self.create_subscription(String, graph.MODE, self._on_mode, LATCHED_QOS)

    def reset(self) -> None:
        """Forget everything recorded so far."""
        self.rows.clear()
        self.gear_commands.clear()
        self.engaged.clear()
        self.modes.clear()
        self.energy = {}

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_state(self, msg: JointState) -> None:
        try:
            axle = msg.name.index(graph.AXLE)
            spring = msg.name.index(graph.SPRING)
        except ValueError:
            return
        handle = (msg.effort[msg.name.index(graph.HANDLE)] if graph.HANDLE in msg.name
                  else math.nan)
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.rows.append((stamp, msg.position[axle], msg.velocity[axle], msg.position[spring],
                          msg.velocity[spring], handle, msg.effort[axle]))

    def _on_energy(self, msg: Float64MultiArray) -> None:
        labels = msg.layout.dim[0].label.split(',') if msg.layout.dim else []
        self.energy = dict(zip(labels, msg.data, strict=False))

    def _on_gear(self, msg: UInt8) -> None:
        self.gear_commands.append((self._now_s(), int(msg.data)))

    def _on_engaged(self, msg: UInt8) -> None:
        self.engaged.append((self._now_s(), int(msg.data)))

    def _on_mode(self, msg: String) -> None:
        self.modes.append((self._now_s(), msg.data))

    @property
    def last_stamp_s(self) -> float | None:
        """Stamp of the newest joint_states sample."""
        return self.rows[-1][0] if self.rows else None

    def recording(self) -> RigRecording:
        """The joint-state samples as a :class:`RigRecording`.

        Raises:
            ValueError: if nothing was recorded.

        """
        if not self.rows:
            raise ValueError('no joint_states sample was received')
        data = np.asarray(self.rows, dtype=np.float64)
        return RigRecording(t_s=data[:, 0], axle_angle=data[:, 1], axle_speed=data[:, 2],
                            spring_angle=data[:, 3], spring_speed=data[:, 4],
                            handle_torque=data[:, 5], axle_torque=data[:, 6])


@contextmanager
def monitor_session(name: str, *, realtime_priority: int = 0,
                    ) -> Iterator[tuple[Context, RigMonitor, Executor]]:
    """A private rclpy context with a :class:`RigMonitor` on its own executor, cleaned up after.

    The executor is rclpy's EventsExecutor: a fifth of the default's cost a message, which a
    monitor of every sample of a lock-step run otherwise spends on the same two CPUs.

    The monitor times gear events by their arrival, so a demo gives it ``realtime_priority``
    (below the logger's) where allowed; the processes the demo starts do not inherit it.
    """
    context = Context()
    rclpy.init(context=context)
    grant = realtime.request(realtime_priority, lock_memory=False, reset_on_fork=True)
    if grant.refused:
        print(f'{name}: scheduling {grant.describe()}', flush=True)
    monitor = RigMonitor(name, context=context)
    executor = EventsExecutor(context=context)
    executor.add_node(monitor)
    try:
        yield context, monitor, executor
    finally:
        executor.shutdown()
        monitor.destroy_node()
        rclpy.try_shutdown(context=context)


def spin_until(executor: Executor, context: Context, procs: list[NodeProcess],
               monitor: RigMonitor, done: Callable[[], bool], *, startup_timeout_s: float,
               timeout_s: float) -> float:
    """Spin until ``done()`` while watching the node processes.

    Returns:
        Wall seconds from the first joint_states sample to ``done()``.

    Raises:
        RuntimeError: a process exited early, no sample came within ``startup_timeout_s``, or
            ``done()`` did not hold within ``timeout_s`` of the first sample.

    """
    deadline = time.monotonic() + startup_timeout_s
    started: float | None = None
    while context.ok():
        executor.spin_once(timeout_sec=0.05)
        for proc in procs:
            if not proc.alive():
                raise RuntimeError(f'{proc.argv[2]} exited early:\n{proc.log()}')
        if started is None and monitor.last_stamp_s is not None:
            started = time.monotonic()
        if started is None and time.monotonic() > deadline:
            raise RuntimeError(f'no joint_states within {startup_timeout_s:g} s:\n'
                               + '\n'.join(p.log() for p in procs))
        if started is not None and time.monotonic() - started > timeout_s:
            raise RuntimeError(f'not done within {timeout_s:g} s of the first sample')
        if started is not None and done():
            return time.monotonic() - started
    raise RuntimeError('the rclpy context was shut down')
