"""Sensor faults: what the axle-speed and spring-angle sensors report instead of the truth (pure).

The plant applies :class:`SensorFaults` to each sample it publishes (joint_states) or puts on
the bus (RigState), after the model has stepped; the model's own state is never touched, so the
truth stays available (``rbla/truth``).  On one signal, the active faults apply in schedule
order:

* ``dropout``: the signal reads NaN (an open circuit; the controller must not act on it);
* ``freeze``: the signal holds the value it read at the fault's first sample;
* ``noise``: Gaussian noise of ``sigma`` is added, one draw per sample;
* ``bias``: ``offset`` is added;
* ``quantize``: the value is rounded to a multiple of ``step``;
* ``sign_flip``: the value is negated.
"""

from __future__ import annotations

from collections.abc import Sequence
import math

from rbla_ros.faults.spec import FaultSpec, SENSOR

_SIGNALS = {'axle_speed': 0, 'spring_angle': 1}


class SensorFaults:
    """The sensor faults of a schedule, applied sample by sample."""

    def __init__(self, faults: Sequence[FaultSpec], seed: int) -> None:
        self.faults = tuple(f for f in faults if f.fault_class == SENSOR)
        self._rngs = [f.rng(seed) for f in self.faults]
        self._held: list[float | None] = [None] * len(self.faults)
        #: Samples each fault changed, by label.
        self.affected = {f.label: 0 for f in self.faults}

    def __bool__(self) -> bool:
        return bool(self.faults)

    def apply(self, t_s: float, axle_speed: float, spring_angle: float) -> tuple[float, float]:
        """What the two sensors report at model time ``t_s`` for these true values."""
        values = [axle_speed, spring_angle]
        for i, fault in enumerate(self.faults):
            if not fault.active(t_s):
                self._held[i] = None
                continue
            k = _SIGNALS[fault.target]
            values[k] = self._one(i, fault, values[k])
            self.affected[fault.label] += 1
        return values[0], values[1]

    def _one(self, i: int, fault: FaultSpec, value: float) -> float:
        kind, p = fault.kind, fault.params
        if kind == 'dropout':
            return math.nan
        if kind == 'freeze':
            held = self._held[i]
            if held is None:
                held = self._held[i] = value
            return held
        if kind == 'noise':
            return value + self._rngs[i].gauss(0.0, p['sigma'])
        if kind == 'bias':
            return value + p['offset']
        if kind == 'scale':
            return value * p['factor']
        if kind == 'quantize':
            return round(value / p['step']) * p['step']
        return -value  # sign_flip
