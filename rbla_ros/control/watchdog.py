"""Sensor-staleness watchdog that names the cause: a stale stream, or the consumer's own overrun.

Pure: the caller passes its clocks in.  A consumer drains its queue first and then hands every
sample it took to :meth:`StalenessWatchdog.evaluate`, each with its stamp (when the plant took
it) and its reception time (when the transport delivered it to this process).  The verdict:

* ``STALE_STREAM``: the newest sample is older than the timeout, and no sample that was taken
  now had arrived while it was still fresh: the stamps stopped, so the plant or the bus is late.
* ``OWN_OVERRUN``: a sample waited in this consumer's queue for longer than the timeout before
  it was taken: the data were there, the consumer was late.
* ``HOST_STALL``: a stale stream, or a queue wait, that the hypervisor explains.  On a virtual
  machine the host can deschedule a virtual CPU whatever the guest's priorities; the guest
  sees that time as *steal*, per CPU in /proc/stat.  If the host's part brings the silence,
  or the wait, within the timeout, neither the plant, the bus nor the consumer was late: the
  machine was.  For a silence of the stream, the host's part is the largest steal of any one
  CPU over it (the writers run on any CPU; never the CPUs' sum).  For a wait in the queue it
  comes from the consumer thread's own accounting since it last ran
  (:class:`~rbla_ros.control.realtime.WaitSplit`): the steal of its own CPUs explains the time
  it was not seen, another CPU's steal only the time it was queued (the stolen CPU's tasks
  pulled onto its CPU ran first); what it spent running is its own.  No steal explains more
  than the time that passed.  A stolen CPU
  accounts its steal only at its next scheduler tick once it runs again, in whole clock ticks
  rounded down, so an episode first counted as a stale stream or an own overrun is counted
  again, as a host stall, if the counter catches up within ``realtime.STEAL_SETTLE_NS`` of
  its end (wall clock); a counter that moved at all is given one tick of rounding
  (``realtime.steal_explains``).
* ``FRESH``: neither.  A wake-up that took more than one queued sample without overrunning is a
  *drained backlog*; it is counted, and the newest sample is the one acted on.

All three faults mean idle.  Each is counted once per episode: the count rises when the verdict
enters that fault, not on every evaluation while it lasts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import enum

from rbla_ros.control.realtime import (
    HostView,
    steal_explains,
    STEAL_RESOLUTION_NS,
    STEAL_SETTLE_NS,
    WaitSplit,
)
from rbla_ros.errors import check_number

#: A time further than this from a clock is not on it (a bag played without /clock, an
#: unsynchronised host, sim time against the wall clock) [ns].  The controller judges such a
#: sample by when it was taken.
FOREIGN_STAMP_NS = 1_000_000_000


class Staleness(enum.Enum):
    """The watchdog's verdict on one evaluation."""

    FRESH = 'fresh'
    STALE_STREAM = 'stale stream (plant or bus late)'
    OWN_OVERRUN = 'own overrun (samples queued, consumer late)'
    HOST_STALL = 'host stall (stale while the hypervisor took the CPU)'


@dataclass(frozen=True)
class Taken:
    """One sample taken from the queue.

    Attributes:
        stamp_ns: when the plant took it, on the consumer's clock [ns].
        received_ns: when the transport delivered it to this process, on the wall clock
            [ns]; 0 if the transport does not say.

    """

    stamp_ns: int
    received_ns: int = 0


class StalenessWatchdog:
    """Classifies each evaluation and counts faults by cause; see the module docstring."""

    def __init__(self, timeout_s: float) -> None:
        """Raises ConfigError if ``timeout_s`` is not a positive number."""
        check_number('stale_timeout_s', timeout_s, minimum=0.0)
        self.timeout_ns = round(timeout_s * 1e9)
        self.newest_stamp_ns: int | None = None
        #: When the newest sample was delivered (wall clock, 0: not said) and taken [ns].
        self.newest_received_ns = 0
        self.newest_taken_ns = 0
        self.verdict = Staleness.FRESH
        self.stale_streams = 0
        self.own_overruns = 0
        self.host_stalls = 0
        self._host_at_newest = HostView(0, {})
        self._host_at_last: HostView | None = None  # at the previous evaluation
        self._overrun_wait_ns = 0  # the longest wait of the overrun being judged
        self._host_before_overrun = HostView(0, {})
        #: Where the consumer's time went between its last evaluation before the newest own
        #: overrun and that overrun (None: none yet).
        self.overrun_split: WaitSplit | None = None
        #: Ended episodes whose cause may still be recounted: (verdict, how late [ns], the
        #: host before it, the consumer's split for a wait (None: a silence), until when on
        #: the wall clock [ns]).
        self._settling: list[tuple[Staleness, int, HostView, WaitSplit | None, int]] = []
        self.backlogs = 0
        self.backlog_samples = 0
        self.worst_queue_wait_ns = 0
        #: The stream's longest silence: the largest step between consecutive newest stamps
        #: (a new run after reset() starts afresh) [ns].
        self.longest_gap_ns = 0

    def reconfigure(self, timeout_s: float) -> None:
        """A new timeout; the counts and the newest stamp are kept."""
        check_number('stale_timeout_s', timeout_s, minimum=0.0)
        self.timeout_ns = round(timeout_s * 1e9)

    def evaluate(self, now_ns: int, wall_now_ns: int, taken: Sequence[Taken], *,
                 steal_ns: int = 0, host: HostView | None = None) -> Staleness:
        """The verdict after a drain that took ``taken`` (oldest first; may be empty).

        Args:
            now_ns: the consumer's clock (the clock the stamps are on) [ns].
            wall_now_ns: the wall clock that reception times are on [ns].
            taken: the samples taken on this wake-up.
            steal_ns: for a machine of one CPU, its steal counter now [ns] (0 where there is
                none); ignored if ``host`` is given.
            host: the consumer thread's view of the machine now
                (:func:`~rbla_ros.control.realtime.host_view`).

        """
        view = host if host is not None else HostView(wall_now_ns, {0: steal_ns}, 0)
        longest_wait = 0
        before_ns, host_before = self.newest_stamp_ns, self._host_at_newest
        last = view if self._host_at_last is None else self._host_at_last
        self._host_at_last = view
        for sample in taken:
            if self.newest_stamp_ns is None or sample.stamp_ns > self.newest_stamp_ns:
                if self.newest_stamp_ns is not None:
                    self.longest_gap_ns = max(self.longest_gap_ns,
                                              sample.stamp_ns - self.newest_stamp_ns)
                self.newest_stamp_ns = sample.stamp_ns
                self._host_at_newest = view
                self.newest_received_ns, self.newest_taken_ns = sample.received_ns, wall_now_ns
            if sample.received_ns:
                wait = wall_now_ns - sample.received_ns
                self.worst_queue_wait_ns = max(self.worst_queue_wait_ns, wait)
                longest_wait = max(longest_wait, wait)
        if longest_wait > self.timeout_ns:
            # The data were here and waited: the consumer was late, unless the host took its
            # CPU for long enough since it last ran to explain the wait.
            split = view.since(last)
            if self._explained(longest_wait, split.host_ns(STEAL_RESOLUTION_NS)):
                verdict = Staleness.HOST_STALL
            else:
                verdict = Staleness.OWN_OVERRUN
                self._overrun_wait_ns = longest_wait
                self._host_before_overrun = last
                self.overrun_split = split
        elif (self.newest_stamp_ns is not None
              and now_ns - self.newest_stamp_ns > self.timeout_ns):
            verdict = (Staleness.HOST_STALL
                       if self._explained(now_ns - self.newest_stamp_ns,
                                          _silence_share(view.since(self._host_at_newest)))
                       else Staleness.STALE_STREAM)
        else:
            verdict = Staleness.FRESH
            if len(taken) > 1:
                self.backlogs += 1
                self.backlog_samples += len(taken) - 1
        settle_until = wall_now_ns + STEAL_SETTLE_NS
        if (self.verdict is Staleness.STALE_STREAM and verdict is not Staleness.STALE_STREAM
                and before_ns is not None):
            # The stream is back: the whole silence is judged again until the steal settles.
            self._settling.append((Staleness.STALE_STREAM, now_ns - before_ns, host_before,
                                   None, settle_until))
        if self.verdict is Staleness.OWN_OVERRUN and verdict is not Staleness.OWN_OVERRUN:
            # The same late accounting for a wait in the queue.
            self._settling.append((Staleness.OWN_OVERRUN, self._overrun_wait_ns,
                                   self._host_before_overrun, self.overrun_split, settle_until))
        if self._settling:
            self._settle(wall_now_ns, view)
        if verdict is not self.verdict:
            if verdict is Staleness.STALE_STREAM:
                self.stale_streams += 1
            elif verdict is Staleness.OWN_OVERRUN:
                self.own_overruns += 1
            elif verdict is Staleness.HOST_STALL:
                self.host_stalls += 1
        self.verdict = verdict
        return verdict

    def _settle(self, wall_now_ns: int, view: HostView) -> None:
        """Recount as host stalls the ended episodes that the steal counted since explains.

        Only within each one's settling time: steal counted later is another episode's.
        """
        still = []
        for kind, late_ns, before, split, until_ns in self._settling:
            if wall_now_ns > until_ns:
                continue
            later = view.since(before)
            share = (_silence_share(later) if split is None
                     else split.with_steal(later).host_ns(STEAL_RESOLUTION_NS))
            if self._explained(late_ns, share):
                if kind is Staleness.STALE_STREAM:
                    self.stale_streams -= 1
                else:
                    self.own_overruns -= 1
                self.host_stalls += 1
            else:
                still.append((kind, late_ns, before, split, until_ns))
        self._settling = still

    def describe(self, now_ns: int, wall_now_ns: int) -> str:
        """Where the newest sample's time went, for a log line.

        Its age now, how long after its stamp the transport delivered it, and how long it then
        waited to be taken (the stamp and the wall clock are the same clock in wall time).
        """
        if self.newest_stamp_ns is None:
            return 'no sample yet'
        text = f'newest sample {(now_ns - self.newest_stamp_ns) * 1e-6:.1f} ms old'
        if self.newest_received_ns and abs(now_ns - wall_now_ns) > FOREIGN_STAMP_NS:
            # Sim time: the stamps are on another clock than the delivery.
            text += (f', taken {(self.newest_taken_ns - self.newest_received_ns) * 1e-6:.1f} ms'
                     ' after its delivery')
        elif self.newest_received_ns:
            text += (f', delivered {(self.newest_received_ns - self.newest_stamp_ns) * 1e-6:.1f}'
                     f' ms after its stamp and taken '
                     f'{(self.newest_taken_ns - self.newest_received_ns) * 1e-6:.1f} ms later')
        text += f', {(wall_now_ns - self.newest_taken_ns) * 1e-6:.1f} ms ago'
        if self.verdict is Staleness.OWN_OVERRUN and self.overrun_split is not None:
            text += f'; since the consumer last ran it {self.overrun_split.describe()}'
        return text

    def _explained(self, late_ns: int, host_ns: int) -> bool:
        """True if the host's part ``host_ns`` brings a silence or wait within the timeout.

        ``host_ns`` includes the counter's rounding; then the host, not the stream or the
        consumer, was late.
        """
        return steal_explains(late_ns, self.timeout_ns, host_ns)

    def reset(self) -> None:
        """Forget the stream (a new run); the counts are kept."""
        self.newest_stamp_ns = None
        self.verdict = Staleness.FRESH


def _silence_share(split: WaitSplit) -> int:
    """The host's part of a silence of the stream [ns].

    The largest steal of any one CPU (the stream's writers, the plant and a bridge, run on
    any), never the CPUs' sum, with one tick of the counter's rounding, capped at the time that
    passed.
    """
    if split.stolen_any_ns <= 0:
        return 0
    return min(split.stolen_any_ns + STEAL_RESOLUTION_NS, split.elapsed_ns)
