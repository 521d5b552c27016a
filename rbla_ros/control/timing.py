"""Deadline timing for real-time loops: absolute deadlines, catch-up, skips and period errors.

Pure: the caller supplies the clock, so the logic is tested with a fake one.  A loop that owns a
:class:`DeadlineSchedule` asks it, each time it wakes, how many periods fell due; the schedule
counts the ticks that came more than a period late (``overrun_ticks``), the deadlines they
passed (``missed_deadlines``) and the periods dropped beyond the catch-up limit
(``skipped_ticks``), and puts every ``|tick interval - period|`` into a :class:`PeriodHistogram`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import time
from typing import TypeVar

import numpy as np

from rbla_ros.control import realtime
from rbla_ros.errors import ConfigError

T = TypeVar('T')


class PeriodHistogram:
    """|tick interval - period| in ``bin_ns`` bins; the last bin holds everything beyond.

    ``add`` is O(1), so the timing thread can afford it on every tick.
    """

    def __init__(self, *, bins: int = 20001, bin_ns: int = 1000) -> None:
        self.bin_ns = bin_ns
        self.counts = [0] * bins
        self.worst_ns = 0
        self.total = 0

    def add(self, error_ns: int) -> None:
        """Count one period error [ns]."""
        self.counts[min(error_ns // self.bin_ns, len(self.counts) - 1)] += 1
        self.total += 1
        if error_ns > self.worst_ns:
            self.worst_ns = error_ns

    def quantile_us(self, q: float) -> float:
        """The ``q`` quantile (0..1) [us], at the bin's lower edge; 0 with no samples.

        numpy does the scan in one call, so a reader holds the GIL for microseconds, not for
        the milliseconds a Python loop over 20,001 bins takes, while the timing thread waits.
        """
        if not self.total:
            return 0.0
        cumulative = np.cumsum(np.asarray(self.counts, dtype=np.int64))
        return float(np.searchsorted(cumulative, q * self.total)) * self.bin_ns * 1e-3

    def summary(self) -> tuple[float, float, float, int]:
        """p50, p99 and max [us], and the number of intervals."""
        return (self.quantile_us(0.5), self.quantile_us(0.99), self.worst_ns * 1e-3, self.total)


@dataclass(frozen=True)
class Tick:
    """What one wake-up of a deadline loop must do.

    Attributes:
        run: periods to run now (at least 1).
        missed: deadlines that passed before this wake-up beyond the one it was for.
        skipped: periods dropped because ``run`` is capped by the catch-up limit.
        late_ns: how far after its deadline the loop woke [ns].

    """

    run: int
    missed: int
    skipped: int
    late_ns: int


class DeadlineSchedule:
    """Absolute deadlines ``period_ns`` apart on a monotonic clock.

    The deadlines never drift: a late wake-up runs the periods that fell due (at most
    ``max_catchup``, the rest are skipped) and the next deadline stays on the grid.
    """

    def __init__(self, period_ns: int, *, max_catchup: int, start_ns: int,
                 histogram: PeriodHistogram | None = None) -> None:
        """Start with the first deadline one period after ``start_ns``.

        Raises:
            ConfigError: for a period or catch-up limit below 1.

        """
        if period_ns < 1:
            raise ConfigError('rate_hz', f'a period of {period_ns} ns is too short')
        if max_catchup < 1:
            raise ConfigError('max_catchup_steps', f'{max_catchup} must be at least 1')
        self.period_ns = period_ns
        self.max_catchup = max_catchup
        self.deadline_ns = start_ns + period_ns
        self.histogram = histogram if histogram is not None else PeriodHistogram()
        self.overrun_ticks = 0
        self.missed_deadlines = 0
        self.skipped_ticks = 0
        self._previous_ns: int | None = None

    def due(self, now_ns: int) -> Tick:
        """Account for a wake-up at ``now_ns`` (at or after the deadline) and move on."""
        if self._previous_ns is not None:
            self.histogram.add(abs(now_ns - self._previous_ns - self.period_ns))
        self._previous_ns = now_ns
        late = max(now_ns - self.deadline_ns, 0)
        due = 1 + late // self.period_ns
        run = min(due, self.max_catchup)
        if due > 1:
            self.overrun_ticks += 1
            self.missed_deadlines += due - 1
        self.skipped_ticks += due - run
        self.deadline_ns += due * self.period_ns
        return Tick(run=run, missed=due - 1, skipped=due - run, late_ns=late)


#: What the adaptive spin margin keeps above the oversleep's tracked quantile [ns].
SPIN_GUARD_NS = 5_000
#: The quantile of the oversleep that the spin covers: 99 % of wake-ups are exact.
SPIN_QUANTILE = 0.99
#: How far the tracked quantile moves down on a wake-up below it [ns]; it moves up by
#: ``SPIN_STEP_NS * q / (1 - q)`` on one above it (19.8 us at q = 0.99), so it settles where 1 %
#: of the wake-ups are above it, and one spike moves it by no more than that.
SPIN_STEP_NS = 200


class SpinMargin:
    """How long before each deadline a loop stops sleeping and spins: learned from its wake-ups.

    A sleep ends late by the timer's slack and the wake-up's latency: on this project's VM 15
    to 40 us at 1 ns slack or SCHED_FIFO, 70 us at the default 50 us slack, with rare spikes of
    hundreds, and on a quiet bare-metal PC a few.  A fixed margin must cover the worst host, and
    at 1 kHz each 10 us of it is 1 % of a core spent spinning.  This margin tracks the
    ``quantile`` of the oversleep (a step down of ``step_ns`` on each wake-up below it, a step
    up of ``step_ns * quantile / (1 - quantile)`` on each above it: it settles where a
    ``1 - quantile`` share of the wake-ups overslept it), plus ``guard_ns``, never more than
    ``ceiling_ns``.  It starts at the ceiling, so the first wake-ups are exact, and comes down
    by ``step_ns`` a wake-up to what the host needs (from 100 to 20 us in 0.4 s at 1 kHz).  A
    rare spike does not hold it up, as a running maximum would.  ``ceiling_ns`` 0 turns
    spinning off.
    """

    def __init__(self, ceiling_ns: int, *, guard_ns: int = SPIN_GUARD_NS,
                 quantile: float = SPIN_QUANTILE, step_ns: int = SPIN_STEP_NS) -> None:
        if ceiling_ns < 0:
            raise ConfigError('spin_margin_us', f'{ceiling_ns * 1e-3:g} us is negative')
        self.ceiling_ns = ceiling_ns
        self.guard_ns = guard_ns
        self.down_ns = step_ns
        self.up_ns = round(step_ns * quantile / (1.0 - quantile))
        #: The tracked quantile of the oversleep [ns].
        self.quantile_ns = ceiling_ns
        self.ns = ceiling_ns

    def woke(self, overslept_ns: int) -> None:
        """Account for one sleep that ended ``overslept_ns`` after the time asked for."""
        q = self.quantile_ns
        q = min(q + self.up_ns, self.ceiling_ns) if overslept_ns > q else max(q - self.down_ns, 0)
        self.quantile_ns = q
        self.ns = min(q + self.guard_ns, self.ceiling_ns)


def wait_until(deadline_ns: int, *, spin_margin_ns: int | SpinMargin,
               now_ns: Callable[[], int] = time.monotonic_ns,
               sleep: Callable[[float], None] = time.sleep) -> int:
    """Sleep until ``spin_margin_ns`` before the deadline, spin for the rest; the wake time.

    A sleeping thread wakes up late (see :class:`SpinMargin`); the spin costs the margin's CPU
    per period and makes the wake-up exact as long as the sleep overslept less than the
    margin.  A :class:`SpinMargin` learns from each sleep how late it ended.
    """
    learn = spin_margin_ns if isinstance(spin_margin_ns, SpinMargin) else None
    margin = spin_margin_ns.ns if isinstance(spin_margin_ns, SpinMargin) else spin_margin_ns
    now = now_ns()
    if deadline_ns - now > margin:
        sleep((deadline_ns - now - margin) * 1e-9)
        now = now_ns()
        if learn is not None:
            learn.woke(max(now - (deadline_ns - margin), 0))
    while now < deadline_ns:
        now = now_ns()
    return now


#: A call into the middleware longer than this is counted as slow [ns]: a whole 200 Hz sample
#: period is 5 ms.
SLOW_CALL_NS = 5_000_000


class BlockedCalls:
    """Calls into the middleware (publishes) that took long, and what held them.

    rclpy keeps the GIL through ``Publisher.publish()``, so a publish that blocks inside Fast DDS
    stops every Python thread of the process.  Fast DDS 2.14's shared-memory transport does
    that: when it opens or regenerates a port whose listeners have not answered, it sleeps a
    third of the port's 1 s health-check timeout while it holds the participant's send lock
    (docs/timing.md has the trace).  Each call's duration goes to :meth:`add`, with the time the
    garbage collector paused the process inside it (:class:`~rbla_ros.control.realtime.GcPauses`
    counts every collection; one that falls due during the call runs in it and holds the GIL).

    * ``slow_calls``: calls over ``slow_ns``, whatever held them.
    * ``gc_slowed``: slow calls that the collector's pauses inside them bring back under
      ``slow_ns``: the collector's doing, not the middleware's.
    * ``stalls``: the other slow calls.  Their time less the collector's was spent inside the
      middleware: waiting on a lock or a sleep of its own, or off the CPU (preempted, or, between
      the wrapper's bytecodes, the GIL handed to another Python thread of the process).
    * ``worst_ns``: the longest call, less the collector's pauses inside it.
    """

    def __init__(self, *, slow_ns: int = SLOW_CALL_NS,
                 gc_total_ns: Callable[[], int] = lambda: realtime.GC.total_ns,
                 now_ns: Callable[[], int] = time.monotonic_ns) -> None:
        self.slow_ns = slow_ns
        self._now_ns = now_ns
        self.stalls = 0
        self.slow_calls = 0
        self.gc_slowed = 0
        self.worst_ns = 0
        self._gc_total_ns = gc_total_ns

    def add(self, duration_ns: int, gc_ns: int = 0) -> None:
        """One call took ``duration_ns``, ``gc_ns`` of it in garbage collections."""
        held = max(duration_ns - gc_ns, 0)
        self.worst_ns = max(self.worst_ns, held)
        if duration_ns > self.slow_ns:
            self.slow_calls += 1
            if held > self.slow_ns:
                self.stalls += 1
            else:
                self.gc_slowed += 1

    def call(self, fn: Callable[[T], object], arg: T) -> None:
        """``fn(arg)`` (a publisher's ``publish`` and its message), timed."""
        gc0 = self._gc_total_ns()
        start = self._now_ns()
        fn(arg)
        self.add(self._now_ns() - start, self._gc_total_ns() - gc0)


class StampAnchor:
    """Keeps sample stamps on the wall clock while the steps follow monotonic deadlines.

    Each call reads the offset between the two clocks back to back, so a late wake-up, which
    shifts neither, is not mistaken for drift; a wall clock stepped or slewed by more than
    ``slack_ns`` moves the stamps with it (``reanchors`` counts how often).
    """

    def __init__(self, *, slack_ns: int, wall_ns: Callable[[], int] = time.time_ns,
                 monotonic_ns: Callable[[], int] = time.monotonic_ns) -> None:
        self.slack_ns = slack_ns
        self._wall_ns = wall_ns
        self._monotonic_ns = monotonic_ns
        self._offset_ns: int | None = None
        self.reanchors = 0

    def correction_ns(self) -> int:
        """How far to move the stamps' origin now [ns] (0 unless the wall clock moved)."""
        offset = self._wall_ns() - self._monotonic_ns()
        if self._offset_ns is None:
            self._offset_ns = offset
            return 0
        moved = offset - self._offset_ns
        if abs(moved) <= self.slack_ns:
            return 0
        self._offset_ns = offset
        self.reanchors += 1
        return moved


class FollowClock:
    """Steps that follow a clock someone else advances (``timing: follow``, on /clock).

    ``due(now_ns, steps_done)`` says how many steps of ``dt_ns`` fell due since the origin; more
    than ``max_catchup`` at once are skipped (the origin moves forward by them), so a clock
    that jumps does not make the plant run minutes of model time in one callback.
    """

    def __init__(self, dt_ns: int, *, max_catchup: int) -> None:
        self.dt_ns = dt_ns
        self.max_catchup = max_catchup
        self.origin_ns: int | None = None
        self.overrun_ticks = 0
        self.skipped_steps = 0

    def hold(self, now_ns: int, steps_done: int) -> None:
        """Keep the origin at ``now_ns`` for ``steps_done`` (while the plant waits to start)."""
        self.origin_ns = now_ns - steps_done * self.dt_ns

    def due(self, now_ns: int, steps_done: int) -> int:
        """Steps to run now (0 if none fell due)."""
        if self.origin_ns is None:
            self.hold(now_ns, steps_done)
        assert self.origin_ns is not None
        due = (now_ns - self.origin_ns) // self.dt_ns - steps_done
        if due <= 0:
            return 0
        if due > 1:
            self.overrun_ticks += 1
        if due > self.max_catchup:
            self.skipped_steps += due - self.max_catchup
            self.origin_ns += (due - self.max_catchup) * self.dt_ns
            due = self.max_catchup
        return due
