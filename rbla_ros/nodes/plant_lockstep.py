"""The plant's lock-step topics: /clock, rbla/step_demand and the answers on rbla/step_ack.

The hand-shake and the stepping are :class:`~rbla_ros.ecu.stepping.LockstepStepper`'s; this
shell sends each step (its /clock, its stamped demand, its state as a row) and takes each
answer.  It starts once the plant's writers are matched and a controller has announced itself
on rbla/step_ack (``frame_id`` ``ready``); an announcement while a step is pending, from a
restarted controller, gets that step re-sent at once.
"""

from __future__ import annotations

import time
from typing import Any

from std_msgs.msg import Header

from rbla_ros import graph
from rbla_ros.ecu import record as rec
from rbla_ros.ecu.runner import OneRow, PlantRunner
from rbla_ros.ecu.stepping import LockstepStepper
from rbla_ros.errors import FrameError
from rbla_ros.nodes.common import live_view_readers, stamp_ns, STATE_QOS
from rbla_ros.nodes.plant_outputs import PlantOutputs
from rbla_ros.params.settings import PlantSettings


class LockstepTopics:
    """Lock-step for the plant ``node``; see the module docstring."""

    def __init__(self, node: Any, runner: PlantRunner, out: PlantOutputs,
                 s: PlantSettings) -> None:
        self.node, self.runner, self.out = node, runner, out
        self.stepper = LockstepStepper(runner, timeout_ns=int(s.lockstep_timeout_s * 1e9),
                                       control_steps=s.steps_in(s.control_period_s,
                                                                'control_period_s'))
        self.start_subscribers = s.start_subscribers
        self.sink = OneRow(out.row)
        out.lockstep()
        node.owned(node.create_subscription(Header, graph.STEP_ACK, self.on_ack, STATE_QOS))
        node.owned(node.create_timer(0.02, self.watch))

    def matched(self) -> bool:
        """The plant's writers are matched to enough readers.

        DDS's matching, not the graph's: what is sent before a reader is matched is lost to it.
        """
        wanted = self.start_subscribers + live_view_readers(self.node, graph.JOINT_STATES)
        return (self.out.js_pub.get_subscription_count() >= wanted
                and self.out.step_demand_pub.get_subscription_count() > 0)

    def watch(self) -> None:
        """Start once the controller listens; re-send a state that got no answer.

        Inactive (a lifecycle deactivate), model time stands still: nothing is sent, and the
        idle gear that deactivate commanded takes effect with the next step.
        """
        if not self.node.active:
            return
        action = self.stepper.poll(time.monotonic_ns(), matched=self.matched())
        if action == 'start':
            self.node.get_logger().info('starting: the controller is ready')
            if self.runner.faults is not None:
                self.out.faults(0, self.runner.fault_report())
        if action == 'resend':
            self.node.get_logger().warning('no rbla/step_ack for the last state; sending it '
                                           'again')
        if action is not None:
            self.send()

    def send(self) -> None:
        """The current step: /clock, the stamped demand, the state."""
        runner = self.runner
        self.out.step(self.stepper.sent(time.monotonic_ns()), float(runner.plant.demand))
        runner.emit(self.sink, rec.STATE | rec.DEMAND_DUE
                    | (rec.TRUTH if runner.faults is not None else 0))

    def on_ack(self, msg: Header) -> None:
        """An answer (the controller's gear for a step), or a controller's announcement."""
        if not self.node.active:
            return
        runner, log = self.runner, self.node.get_logger()
        try:
            gear = graph.decode_ack(msg.frame_id)
        except FrameError as err:
            runner.counts['rejected_gear_commands'] += 1
            log.warning(str(err))
            return
        if gear is None:
            if self.stepper.sender.on_ready(matched=self.matched()):
                self.send()
            return
        send, why, changed = self.stepper.answer(stamp_ns(msg), gear, self.sink)
        if why:
            log.warning(f'rejected gear in rbla/step_ack: {why}')
        if changed:
            self.out.faults(runner.stamp_ns(), runner.fault_report())
        if send:
            self.node.controller_seen = True
            if runner.finished:
                log.info(f'cycle complete at model time {runner.plant.time_s:.3f} s')
            self.send()  # the final state too is answered like any other

    def status(self) -> dict[str, object]:
        """The hand-shake's counts for /diagnostics."""
        return self.stepper.status()
