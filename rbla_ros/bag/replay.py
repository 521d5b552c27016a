"""What bag replay decides without ROS: the schedule, lock-step pairing, gear comparison.

Two kinds of bag need two kinds of regression check:

* **Lock-step bags** (they hold ``rbla/step_ack``): every decision is tied to a sample stamp,
  so the new controller's answer for each stamp is compared with the recorded answer for that
  stamp, exactly.  Samples and demands are paired first-in first-out, and a re-sent stamp is
  played once, as the controller itself does.
* **Wall-time bags**: decisions depend on when samples arrived, so the comparison is between
  gear *changes*: the same sequence of gears, each change within a tolerance of its recorded
  time.  The first gear (the controller's start-up idle) is compared by value only.

A wall-time bag can be checked in either way of running the controller.  Played on its
schedule to a wall-time controller, the check includes that controller's timing: a host that
stops the controller for longer than its stale timeout makes it idle, which is a difference.
Stepped to a lock-step controller (:func:`pair_by_log_time` makes the steps, each sample with
the demand last logged before it), the answers depend on the data alone, and each answer's
change is placed at its sample's log time before the changes are compared.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Schedule:
    """Maps log times to wall offsets: ``(log - first - offset) / rate``."""

    first_ns: int
    offset_ns: int = 0
    rate: float = 1.0

    def skip(self, log_ns: int) -> bool:
        """True for a message before the start offset."""
        return log_ns < self.first_ns + self.offset_ns

    def wall_offset_s(self, log_ns: int) -> float:
        """Seconds after the start of playback at which ``log_ns`` is due."""
        return (log_ns - self.first_ns - self.offset_ns) * 1e-9 / self.rate


@dataclass(frozen=True)
class Step:
    """One lock-step exchange to replay: the sample stamp and the serialized demand and state."""

    stamp_ns: int
    demand: bytes
    state: bytes


def pair_lockstep(samples: Iterable[tuple[int, bytes]], demands: Sequence[bytes]) -> list[Step]:
    """Pair recorded samples ``(stamp, data)`` with demands in order; drop re-sent stamps.

    A sample whose stamp is not after the last one kept is a re-send: it and its demand go.
    Samples beyond the last demand cannot be replayed and are left out.
    """
    steps: list[Step] = []
    last = -1
    for i, (stamp, state) in enumerate(samples):
        if i >= len(demands):
            break
        if stamp <= last:
            continue
        last = stamp
        steps.append(Step(stamp, demands[i], state))
    return steps


def pair_by_log_time(samples: Iterable[tuple[int, int, bytes]],
                     demands: Iterable[tuple[int, bytes]],
                     before_any: bytes) -> tuple[list[Step], dict[int, int]]:
    """Steps for a wall-time bag, and each kept stamp's log time.

    Each sample ``(log, stamp, data)`` goes with the last demand ``(log, data)`` logged at or
    before it.  Both inputs are in log-time order.  A sample before the first demand gets
    ``before_any`` (what the controller holds before any demand arrives).  A sample whose
    stamp is not after the last one kept is a duplicate and is left out.
    """
    steps: list[Step] = []
    log_of: dict[int, int] = {}
    pending = iter(demands)
    upcoming = next(pending, None)
    current = before_any
    last = -1
    for log_ns, stamp, state in samples:
        while upcoming is not None and upcoming[0] <= log_ns:
            current = upcoming[1]
            upcoming = next(pending, None)
        if stamp <= last:
            continue
        last = stamp
        steps.append(Step(stamp, current, state))
        log_of[stamp] = log_ns
    return steps, log_of


@dataclass(frozen=True)
class Difference:
    """One disagreement: when (s from the bag start), what the bag had, what is new."""

    t_s: float
    recorded: str
    replayed: str

    def __str__(self) -> str:
        return f't = {self.t_s:10.4f} s: recorded {self.recorded}, replayed {self.replayed}'


def compare_answers(recorded: dict[int, int], replayed: dict[int, int], start_ns: int,
                    stamps: Iterable[int]) -> list[Difference]:
    """Lock-step: the gear answered for each stamp, recorded against replayed."""
    out = []
    for stamp in stamps:
        old = recorded.get(stamp)
        new = replayed.get(stamp)
        if old is None:
            continue  # the bag lost that answer: nothing to compare against
        if new != old:
            out.append(Difference((stamp - start_ns) * 1e-9, f'gear {old}',
                                  'no answer' if new is None else f'gear {new}'))
    return out


def gear_changes(events: Iterable[tuple[int, int]]) -> list[tuple[int, int]]:
    """``(time_ns, gear)`` events reduced to the changes (the first event included)."""
    out: list[tuple[int, int]] = []
    for t, gear in events:
        if not out or out[-1][1] != gear:
            out.append((t, gear))
    return out


def compare_changes(recorded: Sequence[tuple[int, int]], replayed: Sequence[tuple[int, int]],
                    start_ns: int, tolerance_ns: int) -> list[Difference]:
    """Wall time: the same gear changes, each within ``tolerance_ns`` of its recorded time.

    Both lists are :func:`gear_changes` output.  They are walked together; a change missing on
    either side, a different gear, or a change moved by more than the tolerance is reported.
    """
    out: list[Difference] = []

    def at(t: int) -> float:
        return (t - start_ns) * 1e-9

    i = j = 0
    if recorded and replayed:
        if recorded[0][1] != replayed[0][1]:
            out.append(Difference(at(recorded[0][0]), f'first gear {recorded[0][1]}',
                                  f'first gear {replayed[0][1]}'))
        i = j = 1
    while i < len(recorded) and j < len(replayed):
        (t_old, g_old), (t_new, g_new) = recorded[i], replayed[j]
        if g_old == g_new and abs(t_new - t_old) <= tolerance_ns:
            i += 1
            j += 1
            continue
        if g_old == g_new:
            shift = (t_new - t_old) * 1e-6
            out.append(Difference(at(t_old), f'change to gear {g_old}',
                                  f'the same change {abs(shift):.1f} ms '
                                  f'{"later" if shift > 0 else "earlier"}'))
            i += 1
            j += 1
        elif t_old <= t_new:
            out.append(Difference(at(t_old), f'change to gear {g_old}', 'no such change'))
            i += 1
        else:
            out.append(Difference(at(t_new), 'no such change', f'change to gear {g_new}'))
            j += 1
    out += [Difference(at(t), f'change to gear {g}', 'no such change') for t, g in recorded[i:]]
    out += [Difference(at(t), 'no such change', f'change to gear {g}') for t, g in replayed[j:]]
    return out
