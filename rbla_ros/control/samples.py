"""Reading the controller's two inputs from a joint_states sample (pure).

A sample carries joints by name; :class:`JointReader` finds the axle and the spring in it
(the index is kept until the name list changes), refuses a sample too short for them as
malformed, and counts samples missing from the stream, judged against the smallest stamp
interval seen so far (a gap of more than 1.5 intervals is ``round(gap / interval) - 1``
samples missing).  :meth:`JointReader.sample` adds what the supervision checks need: the spring
torque (the spring joint's effort) and the ``derailleur`` joint (engaged gear, shifting), where
the sample carries them.
"""

from __future__ import annotations

from collections.abc import Sequence
import math

from rbla_ros import graph
from rbla_ros.control.supervision import Sample


class JointReader:
    """Axle speed and spring angle from joint_states samples; counts what it cannot use."""

    def __init__(self) -> None:
        self._names: list[str] = []
        self._index: tuple[int, int] | None = None
        self._derailleur: int | None = None
        self._last_stamp_ns = 0
        self._min_gap_ns = 0
        self.malformed = 0
        self.missing = 0

    def read(self, names: Sequence[str], position: Sequence[float],
             velocity: Sequence[float], stamp_ns: int) -> tuple[float, float] | None:
        """(axle speed [rad/s], spring angle [rad]) of one sample, or None if malformed."""
        if list(names) != self._names:
            self._names = list(names)
            try:
                self._index = (self._names.index(graph.AXLE), self._names.index(graph.SPRING))
            except ValueError:
                self._index = None
            self._derailleur = (self._names.index(graph.DERAILLEUR)
                                if graph.DERAILLEUR in self._names else None)
        if self._index is None:
            self.malformed += 1
            return None
        axle, spring = self._index
        if len(position) <= spring or len(velocity) <= axle:
            self.malformed += 1
            return None
        self._count_missing(stamp_ns)
        return float(velocity[axle]), float(position[spring])

    def sample(self, names: Sequence[str], position: Sequence[float], velocity: Sequence[float],
               effort: Sequence[float], stamp_ns: int) -> Sample | None:
        """The whole sample the controller judges, or None if malformed (counted)."""
        got = self.read(names, position, velocity, stamp_ns)
        if got is None or self._index is None:
            return None
        spring = self._index[1]
        torque = float(effort[spring]) if len(effort) > spring else math.nan
        engaged: int | None = None
        shifting = False
        d = self._derailleur
        if d is not None and len(position) > d and math.isfinite(position[d]):
            engaged = int(position[d])
            shifting = len(velocity) > d and velocity[d] > 0.5
        return Sample(stamp_ns, got[0], got[1], torque, engaged, shifting)

    def _count_missing(self, stamp_ns: int) -> None:
        gap = stamp_ns - self._last_stamp_ns
        if self._last_stamp_ns and gap > 0:
            if not self._min_gap_ns or gap < self._min_gap_ns:
                self._min_gap_ns = gap
            elif gap * 2 > 3 * self._min_gap_ns:
                self.missing += round(gap / self._min_gap_ns) - 1
        self._last_stamp_ns = stamp_ns
