"""The plant node's wall timing: the rig's process, and the thread that relays it to DDS.

:class:`WallRelay` starts the rig's process (:class:`~rbla_ros.ecu.link.EcuLink`), lets it
leave t = 0 once the node is active and its readers are matched, publishes the rows and status
lines it sends (:class:`~rbla_ros.nodes.plant_outputs.PlantOutputs`), and carries the node's
lifecycle to it: :meth:`WallRelay.quiet` returns once the rig says it went (in)active.
"""

from __future__ import annotations

import operator
import threading
import time
from typing import Any

from rbla_ros import graph
from rbla_ros.can.failsafe import FAILSAFE_HOLDING, SENDER_FAULT
from rbla_ros.ecu.link import EcuLink
from rbla_ros.errors import injected_fault, InjectedFaultError
from rbla_ros.nodes.common import guarded_thread, live_view_readers
from rbla_ros.nodes.plant_outputs import PlantOutputs
from rbla_ros.params.settings import PlantSettings, RealtimeSettings
from rbla_ros.params.specs import ParamValue

#: The rig loop's name (RBLA_FAIL_THREAD names it to inject a fault); the node's relay of it
#: goes by the same name, and reports the loop's death as its own.
WALL_THREAD = 'rbla_plant_rt'
#: How long a transition waits for the rig's process to say it went (in)active [s].
QUIET_WAIT_S = 1.0


class WallRelay:
    """The rig's process for the plant ``node``; see the module docstring."""

    def __init__(self, node: Any, values: dict[str, ParamValue], s: PlantSettings,
                 wanted: RealtimeSettings, out: PlantOutputs, *, stall: tuple[float, float] | None,
                 urgent: Any) -> None:
        self.node, self.s, self.out, self.urgent, self._stall = node, s, out, urgent, stall
        self.status: dict[str, object] = {}
        self.started = False  # the rig was told it may leave t = 0
        self.link = EcuLink(values, priority=wanted.realtime_priority, cpus=wanted.cpus(),
                            lock_memory=wanted.lock_memory, cpu_latency_us=wanted.cpu_latency_us,
                            wall_stamps=not node.get_parameter('use_sim_time').value,
                            fail_after_s=injected_fault(WALL_THREAD),
                            in_process=s.rig_in_process or s.can_interface == 'virtual')
        self.thread = guarded_thread(node, self._relay, WALL_THREAD, node._on_failure)

    def readers(self) -> tuple[int, int]:
        """Readers matched and wanted before the run may start (see ``start_subscribers``)."""
        if self.s.can_interface:
            return (1, 1) if self.out.truth_pub is None else (
                min(self.out.truth_pub.get_subscription_count(), 1), 1)
        return (self.out.js_pub.get_subscription_count(),
                self.s.start_subscribers + live_view_readers(self.node, graph.JOINT_STATES))

    def waiting_for(self) -> str:
        """What the rig, held at t = 0, still waits for ('' for nothing)."""
        if not self.status.get('held', True):
            return ''
        if not self.node.controller_seen and self.s.wait_for_controller:
            return 'waiting for the controller'
        matched, wanted = self.readers()
        if matched < wanted:
            return ('waiting for a reader of rbla/truth' if self.s.can_interface else
                    f'waiting for {wanted} joint_states readers ({matched} matched)')
        return ''

    def _relay(self) -> None:
        link, node = self.link, self.node
        first = 0.0  # when the rig left t = 0 (the run's start, for RBLA_STALL_PUBLISH)
        while link.final is None:
            if not self.started and node.active and (
                    not self.s.wait_for_controller or operator.ge(*self.readers())):
                self.started = True
                link.start()
                node.get_logger().info(f'starting: {self.out.js_pub.get_subscription_count()} '
                                       'joint_states readers matched')
            rows, lines = link.wait(0.05)
            first = first or (time.monotonic() if self.status.get('held') is False else 0.0)
            if self._stall and first and time.monotonic() - first >= self._stall[0]:
                self.out.dds.call(time.sleep, self._stall[1])  # a publish that blocks
                self._stall = None
            was, self.status = self.status, self.out.relay(rows, lines) or self.status
            if self.urgent and any(self.status.get(k) != was.get(k)
                                   for k in (FAILSAFE_HOLDING, SENDER_FAULT)):
                self.urgent.trigger()  # the rig idled (or let go) on its own: say so now
        self.status = link.final
        kind, text = str(link.final.get('failure_kind', '')), str(link.final.get('failure', ''))
        if text and node.context.ok():  # the rig's loop died: the node reports it as its own
            raise InjectedFaultError(text) if kind == 'InjectedFaultError' else RuntimeError(
                f'the rig process: {text}')

    def quiet(self, inactive: bool) -> None:
        """Deactivate (idle, nothing out) or activate the rig; back once it says so.

        Raises:
            RuntimeError: if the rig's process does not answer within QUIET_WAIT_S.

        """
        self.link.quiet(inactive)
        deadline = time.monotonic() + QUIET_WAIT_S  # the rig says so within a tick
        while self.status.get('inactive', False) != inactive and self.link.final is None:
            if time.monotonic() > deadline:
                raise RuntimeError(f'the rig process did not go {"in" * inactive}active '
                                   f'within {QUIET_WAIT_S} s')
            time.sleep(0.002)

    def stop(self) -> None:
        """Stop the rig's process (it closes its bus) and the relay; keep its final status."""
        self.link.request_stop()
        if self.thread is not threading.current_thread():
            self.thread.join(timeout=3.0)  # the relay ends with the rig's final status
        self.link.close()
        self.status = self.link.final or self.status
