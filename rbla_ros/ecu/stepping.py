"""The in-process timings of the plant: lock-step and follow-clock, over one runner.

Pure, with the clock passed in, so both are tested with a fake one.  The wall timing is
:class:`~rbla_ros.ecu.wall.WallLoop`, in the rig's own process.

* :class:`LockstepStepper`: model time is the sim time.  One control period per answer: the
  plant sends a step (stamped state and demand), the controller answers it with its gear, and
  the next period is stepped at once.  The hand-shake is
  :class:`~rbla_ros.control.lockstep.StepSender`'s.
* :class:`FollowStepper`: steps on a clock someone else advances (``use_sim_time`` with an
  external /clock), through :class:`~rbla_ros.control.timing.FollowClock`.
"""

from __future__ import annotations

from rbla_ros.control.lockstep import StepSender
from rbla_ros.control.timing import FollowClock
from rbla_ros.ecu.runner import PlantRunner, Sink


class LockstepStepper:
    """The plant's side of lock-step; the node sends what :meth:`poll` and the answers say."""

    def __init__(self, runner: PlantRunner, *, timeout_ns: int, control_steps: int) -> None:
        self.runner = runner
        self.sender = StepSender(timeout_ns)
        self.control_steps = control_steps
        runner.streaming = False  # one state per control period, sent by the node
        runner.t0_ns = 0

    def poll(self, now_ns: int, *, matched: bool) -> str | None:
        """'start', 'resend' or None: whether the node must send the current step now."""
        action = self.sender.poll(now_ns, matched=matched, finished=self.runner.finished)
        if action == 'start' and self.runner.faults is not None:
            self.runner.faults.changed(0.0)
        return action

    def sent(self, now_ns: int) -> int:
        """The current step went out now; its stamp."""
        stamp = self.runner.stamp_ns()
        self.sender.sent(stamp, now_ns)
        return stamp

    def answer(self, stamp_ns: int, gear: int, sink: Sink) -> tuple[bool, str | None, bool]:
        """The controller's answer: (send the next step, a refusal to log, a fault changed).

        An answer that is not the pending step's is stray (counted); one after the run has
        finished ends it.
        """
        runner = self.runner
        if not self.sender.on_answer(stamp_ns) or runner.finished:
            return False, None, False
        why = runner.command(gear)
        changed = runner.advance(self.control_steps, sink)
        return True, why, changed

    def status(self) -> dict[str, object]:
        """The hand-shake's counts for /diagnostics."""
        s = self.sender
        return {'lockstep_timeouts': s.timeouts, 'stray_acks': s.stray_answers,
                'ready_resends': s.ready_resends}


class FollowStepper:
    """Steps due on a followed clock, held at t = 0 until started."""

    def __init__(self, runner: PlantRunner, *, max_catchup: int) -> None:
        self.runner = runner
        self.clock = FollowClock(runner.dt_ns, max_catchup=max_catchup)

    def tick(self, now_ns: int, sink: Sink | None, *, started: bool) -> bool:
        """Run the steps due at ``now_ns``; whether a fault changed."""
        runner, clock = self.runner, self.clock
        changed = False
        if not started:
            clock.hold(now_ns, runner.steps)
        else:
            due = clock.due(now_ns, runner.steps)
            if due:
                runner.t0_ns = clock.origin_ns or 0
                changed = runner.advance(due, sink)
        runner.t0_ns = clock.origin_ns or 0
        return changed

    def status(self) -> dict[str, object]:
        """The followed clock's counts for /diagnostics."""
        return {'overrun_ticks': self.clock.overrun_ticks,
                'skipped_steps': self.clock.skipped_steps}
