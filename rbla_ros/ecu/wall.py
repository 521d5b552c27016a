"""The wall-time loop of the emulated rig: one tick per sensor period, on absolute deadlines.

Pure logic over an injected clock, so that it is tested with a fake one.  Each tick the loop
takes its inputs (gear commands from the node, or the rig's CAN port polling the bus), runs the
steps that fell due (at most ``max_catchup`` ticks' worth: the rest are skipped and the stamps
skip with them, see :class:`~rbla_ros.control.timing.DeadlineSchedule`), writes the due samples
to its sink and, over CAN, sends the tick's frames.  Before the run starts the loop holds at
t = 0, polling its inputs, until :attr:`WallLoop.held` says go.  The t = 0 sample goes out before
the first deadline: the stream starts with the initial state, and the one-off work of the first
send is not a late tick.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
import time

from rbla_ros.control import realtime
from rbla_ros.control.timing import (
    DeadlineSchedule,
    PeriodHistogram,
    SpinMargin,
    StampAnchor,
    Tick,
    wait_until,
)
from rbla_ros.ecu import record as rec
from rbla_ros.ecu.runner import PlantRunner, Sink

#: Largest |stamp - wall clock| before the stamps are re-anchored on the wall clock [ns].
STAMP_SLACK_NS = 1_000_000
#: How often a held loop polls its inputs [s].
HOLD_POLL_S = 0.005
#: The per-CPU steal baseline is read again after this many ticks (100 ms at 200 Hz).
STEAL_EVERY_TICKS = 20
#: Skip episodes kept for /diagnostics and the summary (the newest; all are counted).
SKIP_EPISODES = 16


class WallLoop:
    """The rig's deadline loop; see the module docstring.

    ``inputs(now_s)`` takes what arrived (and may release the hold); ``outputs(now_s)`` sends
    the tick's frames (over CAN); ``on_tick(now_ns)`` runs after the t = 0 sample and after
    every tick (status, and the faults' report when ``fault_edges`` moved).
    """

    def __init__(self, runner: PlantRunner, sink: Sink, *, steps_per_tick: int,
                 max_catchup_steps: int, spin_margin_ns: int,
                 inputs: Callable[[float], None], outputs: Callable[[float], None] | None = None,
                 on_tick: Callable[[int], None] | None = None, truth_per_tick: bool = False,
                 wall_stamps: bool = True, now_ns: Callable[[], int] = time.monotonic_ns,
                 wall_ns: Callable[[], int] = time.time_ns,
                 sleep: Callable[[float], None] = time.sleep,
                 steal: Callable[[], dict[int, int]] = realtime.steal_by_cpu,
                 cpu: Callable[[], int] = realtime.current_cpu,
                 schedstat: Callable[[], tuple[int, int]] | None = None) -> None:
        self.runner = runner
        self.sink = sink
        self.steps_per_tick = steps_per_tick
        self.tick_ns = runner.dt_ns * steps_per_tick
        self.max_catchup = max(max_catchup_steps // steps_per_tick, 1)
        #: The spin before each deadline, learned up to ``spin_margin_ns`` (SpinMargin).
        self.spin = SpinMargin(spin_margin_ns)
        self._margin_ns = spin_margin_ns  # the margin of the last wait
        self.inputs, self.outputs, self.on_tick = inputs, outputs, on_tick
        self.truth_per_tick = truth_per_tick
        self.wall_stamps = wall_stamps
        self._now_ns, self._wall_ns, self._sleep = now_ns, wall_ns, sleep
        self.anchor = StampAnchor(slack_ns=STAMP_SLACK_NS, wall_ns=wall_ns, monotonic_ns=now_ns)
        self.histogram = PeriodHistogram()
        self.schedule: DeadlineSchedule | None = None
        self.held = True
        self.running = True
        self.skipped_steps = 0
        #: Where steps were skipped: (stamp of the last step before the skip [ns], steps), newest
        #: last.
        self.skip_episodes: deque[tuple[int, int]] = deque(maxlen=SKIP_EPISODES)
        self.fault_edges = 0
        #: Missed deadlines that are not the rig's: the steal of the loop's CPUs explains them
        #: (see steal_explains), or the guest never saw their lateness (see _unscheduled).
        self.host_missed = 0
        self._steal, self._cpu = steal, cpu
        self._steal_base: dict[int, int] = {}
        #: Late wake-ups waiting for their cause: (judge at [ns], late [ns], deadlines it
        #: missed, {CPU: its steal before}).
        self._pending: list[tuple[int, int, int, dict[int, int]]] = []
        self._last_cpu = -1  # where the loop went to sleep
        #: Misses whose lateness the guest's scheduler never saw (see tick).
        self.unscheduled_misses = 0
        self._schedstat = schedstat or realtime.ThreadSchedstat()
        self._sched = (0, 0)  # the loop thread's (on-CPU, queued) time at the last tick's end
        self._end_ns = 0  # when the last tick ended
        self._ticks = 0

    def stop(self) -> None:
        """End the loop after the tick in progress."""
        self.running = False

    def hold(self) -> None:
        """Wait at t = 0, polling the inputs, until released (or stopped)."""
        while self.running and self.held:
            now = self._now_ns()
            self.inputs(now * 1e-9)
            if self.held:
                if self.on_tick is not None:
                    self.on_tick(now)  # the status goes on while held
                self._sleep(HOLD_POLL_S)

    def run(self) -> None:
        """Hold, send the t = 0 sample, then tick until stopped."""
        self.hold()
        if not self.running:
            return
        runner = self.runner
        runner.t0_ns = self._wall_ns() if self.wall_stamps else 0
        start_ns = self._now_ns()
        if self.wall_stamps:
            self.anchor.correction_ns()  # the clocks' offset now: later moves are measured from it
        now_s = start_ns * 1e-9
        if self.outputs is not None:
            self.outputs(now_s)
        first = (rec.STATE | rec.DEMAND_DUE) if runner.streaming else 0
        if runner.faults is not None and (first or self.truth_per_tick):
            first |= rec.TRUTH
            runner.faults.changed(0.0)
        if first:
            runner.emit(self.sink, first)
        if runner.faults is not None:
            self.fault_edges += 1  # every fault's state is reported at t = 0
        if self.on_tick is not None:
            self.on_tick(start_ns)
        self._steal_base = self._steal()
        self._last_cpu = self._cpu()
        self._sched, self._end_ns = self._schedstat(), self._now_ns()
        schedule = DeadlineSchedule(self.tick_ns, max_catchup=self.max_catchup,
                                    start_ns=start_ns, histogram=self.histogram)
        self.schedule = schedule
        while self.running:
            self._margin_ns = self.spin.ns
            now = wait_until(schedule.deadline_ns, spin_margin_ns=self.spin,
                             now_ns=self._now_ns, sleep=self._sleep)
            self.tick(schedule.due(now), now)

    def tick(self, tick: Tick, now_ns: int) -> None:
        """One wake-up: inputs, the due steps, outputs."""
        runner = self.runner
        # One late wake-up can pass several deadlines (tick.missed), each counted in
        # missed_deadlines: a wake-up that is not the rig's counts all of them as the host's.
        if tick.missed and self._unscheduled(tick, now_ns):
            self.unscheduled_misses += tick.missed
            self.host_missed += tick.missed
        elif tick.missed:
            # The wake-up was late on the CPU the loop slept on, and it may run on another
            # now: the steal of either can explain it.
            cpus = {self._last_cpu, self._cpu()} - {-1}
            self._pending.append((now_ns + realtime.STEAL_SETTLE_NS, tick.late_ns, tick.missed,
                                  {c: self._steal_base.get(c, 0) for c in cpus}))
        if self._pending and now_ns >= self._pending[0][0]:
            self.settle(now_ns)
        self._ticks += 1
        if self._ticks % STEAL_EVERY_TICKS == 0:
            self._steal_base = self._steal()
        if tick.skipped:
            self.skip_episodes.append((runner.stamp_ns(), tick.skipped * self.steps_per_tick))
            runner.skip(tick.skipped * self.steps_per_tick)
            self.skipped_steps += tick.skipped * self.steps_per_tick
        now_s = now_ns * 1e-9
        self.inputs(now_s)
        # Inactive (a lifecycle deactivate), the rig steps on in idle with nothing out.
        sink = None if runner.inactive else self.sink
        if runner.advance(tick.run * self.steps_per_tick, sink):
            self.fault_edges += 1
        if self.outputs is not None and sink is not None:
            self.outputs(now_s)
        if self.truth_per_tick and runner.faults is not None and sink is not None:
            runner.emit(sink, rec.TRUTH)
        if self.wall_stamps:
            runner.t0_ns += self.anchor.correction_ns()
        if self.on_tick is not None:
            self.on_tick(now_ns)
        self._last_cpu = self._cpu()
        self._sched, self._end_ns = self._schedstat(), self._now_ns()

    def _unscheduled(self, tick: Tick, now_ns: int) -> bool:
        """Whether the guest's scheduler never saw the part of the lateness that made a miss.

        Since the last tick ended, the loop thread slept until its deadline less the spin
        margin, ran (spinning, then this wake-up), or waited runnable in a run queue: the
        thread's schedstat counts the last two.  Time in none of them is time in which the
        guest did not run the thread although its timer was due: the timer's interrupt came
        late, because the virtual CPU was not running (the host's), or the guest kernel held
        interrupts off.  If that time covers the lateness beyond one period, the miss is not
        the rig's; a wait in the run queue (a guest thread of higher priority) or a late
        previous tick stays the rig's own.
        """
        if self._sched == (0, 0):
            return False  # no schedstat here
        on_cpu, queued = self._schedstat()
        deadline = now_ns - tick.late_ns
        asleep = max(0, deadline - self._margin_ns - self._end_ns)
        unseen = (now_ns - self._end_ns - asleep - (on_cpu - self._sched[0])
                  - (queued - self._sched[1]))
        return unseen >= tick.late_ns - self.tick_ns

    def settle(self, now_ns: int | None = None) -> None:
        """Judge the misses whose settling time has passed at ``now_ns``.

        None judges all of them, the last ones with the counter as it stands: the run is over.
        """
        steal = self._steal()
        keep = []
        for judge_at, late_ns, missed, bases in self._pending:
            if now_ns is not None and judge_at > now_ns:
                keep.append((judge_at, late_ns, missed, bases))
                continue
            stolen = realtime.stolen_on(bases, bases, steal)
            if realtime.steal_explains(late_ns, self.tick_ns, stolen,
                                       realtime.STEAL_RESOLUTION_NS):
                self.host_missed += missed
        self._pending = keep

    def finish(self) -> None:
        """At the end of the run, judge every miss still waiting.

        It first waits out the last one's settling time, and only if a miss is waiting.
        """
        if self._pending:
            self._sleep(max(self._pending[-1][0] - self._now_ns(), 0) * 1e-9)
        self.settle()

    def timing(self) -> dict[str, object]:
        """The loop's timing figures for /diagnostics and the summary."""
        p50, p99, worst, samples = self.histogram.summary()
        s = self.schedule
        return {'overrun_ticks': s.overrun_ticks if s else 0,
                'missed_deadlines': s.missed_deadlines if s else 0,
                'skipped_steps': self.skipped_steps,
                'skip_episodes': describe_skips(self.skip_episodes),
                'host_missed_deadlines': self.host_missed,
                'unscheduled_misses': self.unscheduled_misses,
                'period_error_p50_us': f'{p50:.1f}', 'period_error_p99_us': f'{p99:.1f}',
                'period_error_max_us': f'{worst:.1f}', 'period_samples': samples,
                'tick_period_ms': f'{self.tick_ns * 1e-6:g}',
                'spin_margin_us': f'{self.spin.ns * 1e-3:.1f}',
                'stamp_reanchors': self.anchor.reanchors}


def describe_skips(episodes: Iterable[tuple[int, int]]) -> str:
    """``stamp_s:steps`` of each skip episode, newest last, or ``none``.

    The stamp is the last step's before the skip, on the samples' clock, so a reader of a recording
    can tell which of its gaps the rig skipped (``parse_skips`` reads it back).
    """
    text = ' '.join(f'{stamp * 1e-9:.6f}:{steps}' for stamp, steps in episodes)
    return text or 'none'


def parse_skips(text: str) -> list[tuple[float, int]]:
    """The (stamp [s], steps) pairs of a ``skip_episodes`` value."""
    if text.strip() in ('', 'none', '0'):
        return []
    out = []
    for item in text.split():
        stamp, steps = item.split(':')
        out.append((float(stamp), int(steps)))
    return out
