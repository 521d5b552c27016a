"""Lock-step pairing: each sample meets the demand of the same step by its stamp.

Pure.  In lock-step the plant sends, per control period, a joint_states sample and a stamped
demand (``rbla/step_demand``) with the same stamp, on two topics whose messages can arrive in
either order.  :class:`StampPairer` keeps each side's unmatched messages by stamp and hands
back a step once both halves are in.  A half whose partner was lost is dropped as soon as a
later step completes: one loss costs one step (the plant re-sends it after its timeout) and
shifts nothing after it, where a first-in first-out pairing would have put every later sample
with the wrong demand.  Both sides are bounded by ``capacity``: the oldest unmatched entry goes
first, and is counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Generic, TypeVar

from rbla_ros.errors import ConfigError

S = TypeVar('S')
V = TypeVar('V')


@dataclass(frozen=True)
class Pair(Generic[S]):
    """One step: its stamp, the sample and the demand."""

    stamp_ns: int
    state: S
    demand: float


class StampPairer(Generic[S]):
    """Pairs samples and demands by stamp; see the module docstring."""

    def __init__(self, capacity: int = 64) -> None:
        """Raises ConfigError if ``capacity`` is below 1."""
        if capacity < 1:
            raise ConfigError('capacity', f'{capacity} must be at least 1')
        self.capacity = capacity
        self._states: dict[int, S] = {}
        self._demands: dict[int, float] = {}
        self.unpaired = 0
        self.overflow = 0

    def add_state(self, stamp_ns: int, state: S) -> list[Pair[S]]:
        """A sample arrived; the steps it completes (at most one)."""
        demand = self._demands.pop(stamp_ns, None)
        if demand is None:
            self._keep(self._states, stamp_ns, state)
            return []
        return self._complete(Pair(stamp_ns, state, demand))

    def add_demand(self, stamp_ns: int, demand: float) -> list[Pair[S]]:
        """A stamped demand arrived; the steps it completes (at most one)."""
        state = self._states.pop(stamp_ns, None)
        if state is None:
            self._keep(self._demands, stamp_ns, demand)
            return []
        return self._complete(Pair(stamp_ns, state, demand))

    def reset(self) -> None:
        """Forget everything pending (a new run); the counts are kept."""
        self._states.clear()
        self._demands.clear()

    @property
    def pending(self) -> int:
        """Unmatched halves held now."""
        return len(self._states) + len(self._demands)

    def _keep(self, side: dict[int, V], stamp_ns: int, value: V) -> None:
        side[stamp_ns] = value
        if len(side) > self.capacity:
            del side[min(side)]
            self.overflow += 1

    def _complete(self, pair: Pair[S]) -> list[Pair[S]]:
        # Halves older than a completed step can no longer be answered in order.
        for side in (self._states, self._demands):
            stale = [s for s in side if s < pair.stamp_ns]
            for s in stale:
                del side[s]
            self.unpaired += len(stale)
        return [pair]


class StepSender:
    """The plant's side of the lock-step hand-shake: one state out, one answer back.

    The plant sends a step (state, demand, clock) and waits for the controller's answer
    stamped like it.  This class decides, from what arrives and from the time, when to send:

    * ``start``: the first step, once the controller has announced itself (READY) and the
      plant's writers are matched to it (an earlier send could be lost to a reader DDS has
      not matched yet);
    * ``resend``: the pending step again, when no answer came within ``timeout_ns``, or when a
      READY arrives while a step is pending (the controller restarted, or missed it);
    * an answer whose stamp is not the pending step's is stray: counted, never acted on.
    """

    def __init__(self, timeout_ns: int) -> None:
        self.timeout_ns = timeout_ns
        self.pending_ns: int | None = None
        self.ready_seen = False
        self.sent_at_ns = 0
        self.timeouts = 0
        self.stray_answers = 0
        self.ready_resends = 0

    def sent(self, stamp_ns: int, now_ns: int) -> None:
        """A step stamped ``stamp_ns`` went out at ``now_ns`` (monotonic)."""
        self.pending_ns = stamp_ns
        self.sent_at_ns = now_ns

    def on_ready(self, *, matched: bool) -> bool:
        """The controller announced itself; True if the pending step must be sent again."""
        self.ready_seen = True
        if self.pending_ns is not None and matched:
            self.ready_resends += 1
            return True
        return False

    def on_answer(self, stamp_ns: int) -> bool:
        """An answer stamped ``stamp_ns``; True if it answers the pending step (now done)."""
        if stamp_ns != self.pending_ns:
            self.stray_answers += 1
            return False
        self.pending_ns = None
        return True

    def poll(self, now_ns: int, *, matched: bool, finished: bool) -> str | None:
        """What the watch timer must do now: 'start', 'resend' or nothing (None)."""
        if self.pending_ns is None:
            return 'start' if self.ready_seen and matched and not finished else None
        if now_ns - self.sent_at_ns > self.timeout_ns:
            self.timeouts += 1
            return 'resend'
        return None
