"""Fault specifications: what can be injected, where, when, with which parameters (pure).

A fault is one entry of a scenario's ``faults`` list (``config/scenarios/*.yaml``)::

    - {kind: freeze, target: spring_angle, start_s: 3.0, duration_s: 2.0}
    - {kind: noise, target: axle_speed, start_s: 1.0, duration_s: 4.0, sigma: 0.2}
    - {kind: frame_loss, start_s: 2.0, duration_s: 1.0, probability: 0.2, burst_rate: 0.01}

Times are model time [s] from the plant's t = 0; ``duration_s`` may be omitted for "until the
end".  Each kind belongs to one class, which says who applies it:

* ``sensor`` (target ``axle_speed`` or ``spring_angle``): :mod:`rbla_ros.faults.sensors`, on
  what the plant publishes or puts on the bus; the model itself is untouched.
* ``derailleur`` and ``mechanism``: :mod:`rbla_ros.faults.plant`, on the model between steps.
* ``bus``: :mod:`rbla_ros.faults.bus`, on the frames the emulated rig sends (CAN topology),
  and a second sender of gear commands on its bus.
* ``graph``: a node of its own on the ROS graph (``rbla_ros.apps.stray_commander``, which the
  scenario runner starts): it publishes derailleur/gear while the plant reports the fault
  active on rbla/faults.  The plant only schedules and reports it.

Every random draw comes from a generator seeded with the scenario's ``seed`` and the fault's
index in the list, so the same file gives the same fault sequence.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import math
import random

from rbla_ros.errors import ConfigError

SENSOR, DERAILLEUR, MECHANISM, BUS, GRAPH = 'sensor', 'derailleur', 'mechanism', 'bus', 'graph'
CLASSES = (SENSOR, DERAILLEUR, MECHANISM, BUS, GRAPH)
#: The sensor signals a sensor fault can target.
SENSOR_TARGETS = ('axle_speed', 'spring_angle')

#: kind -> (class, {parameter: (default, minimum, maximum)}).  ``None`` as a default: required.
KINDS: dict[str, tuple[str, dict[str, tuple[float | None, float, float]]]] = {
    # Sensors, each signal alone.
    'dropout': (SENSOR, {}),
    'freeze': (SENSOR, {}),
    'noise': (SENSOR, {'sigma': (None, 0.0, 1e6)}),
    'bias': (SENSOR, {'offset': (None, -1e6, 1e6)}),
    'scale': (SENSOR, {'factor': (None, -1e6, 1e6)}),
    'quantize': (SENSOR, {'step': (None, 1e-9, 1e6)}),
    'sign_flip': (SENSOR, {}),
    # The derailleur.
    'no_engage': (DERAILLEUR, {}),
    'late_engage': (DERAILLEUR, {'delay_s': (None, 0.0, 1e4)}),
    'slip': (DERAILLEUR, {}),
    'stuck_shifting': (DERAILLEUR, {}),
    # The mechanism.
    'strap_break': (MECHANISM, {}),
    'drag_rise': (MECHANISM, {'torque_nm': (None, 0.0, 1e6)}),
    'handle_stop': (MECHANISM, {}),
    # The bus, where the emulated rig sends.
    'frame_loss': (BUS, {'probability': (0.0, 0.0, 1.0), 'burst_rate': (0.0, 0.0, 1.0),
                         'burst_frames': (8.0, 1.0, 1e6)}),
    'delay': (BUS, {'delay_s': (None, 0.0, 10.0), 'jitter_s': (0.0, 0.0, 10.0)}),
    'duplicate': (BUS, {'probability': (None, 0.0, 1.0)}),
    'reorder': (BUS, {'probability': (None, 0.0, 1.0)}),
    'bad_crc': (BUS, {'probability': (None, 0.0, 1.0)}),
    'counter_jump': (BUS, {'probability': (None, 0.0, 1.0), 'jump': (3.0, 2.0, 14.0)}),
    'heartbeat_silence': (BUS, {}),
    'bus_off': (BUS, {}),
    'babbler': (BUS, {'rate_hz': (2000.0, 1.0, 20000.0), 'frame_id': (1.0, 0.0, 0x7FF),
                      'starve': (0.5, 0.0, 1.0)}),
    'second_sender': (BUS, {'rate_hz': (20.0, 0.1, 2000.0), 'gear': (0.0, 0.0, 15.0),
                            'counter': (-1.0, -1.0, 15.0)}),
    # The ROS graph: another node publishes the gear commands (rbla_ros.apps.stray_commander).
    'stray_commander': (GRAPH, {'rate_hz': (20.0, 0.1, 1000.0), 'gear': (0.0, 0.0, 254.0)}),
}
#: Tolerance of a fault's edges [s]: model times are whole steps, and sums of decimal seconds
#: are not exact in binary.
EDGE_S = 1e-9
#: Kinds that cannot be undone: the fault lasts from its start to the end of the run.
PERMANENT = frozenset({'strap_break'})


@dataclass(frozen=True)
class FaultSpec:
    """One scheduled fault.

    Attributes:
        index: position in the scenario's list (seeds its generator, names it).
        kind: one of :data:`KINDS`.
        target: the sensor signal for a sensor fault; '' otherwise.
        start_s: model time the fault starts [s].
        duration_s: how long it lasts [s] (inf: to the end).
        params: the kind's parameters, defaults filled in.

    """

    index: int
    kind: str
    target: str
    start_s: float
    duration_s: float
    params: Mapping[str, float] = field(default_factory=dict)

    @property
    def fault_class(self) -> str:
        """sensor, derailleur, mechanism or bus."""
        return KINDS[self.kind][0]

    @property
    def end_s(self) -> float:
        """Model time the fault ends [s] (inf if it never does)."""
        return self.start_s + self.duration_s

    @property
    def label(self) -> str:
        """How reports and /diagnostics name the fault, e.g. ``f2 freeze spring_angle``."""
        return f'f{self.index} {self.kind}' + (f' {self.target}' if self.target else '')

    def active(self, t_s: float) -> bool:
        """True while the fault is in force at model time ``t_s``.

        The window is [start, end) on a 1 ns grid, so that 0.4 s + 0.2 s ends at the step
        stamped 0.6 s, floating point or not.
        """
        return self.start_s - EDGE_S <= t_s < self.end_s - EDGE_S

    def rng(self, seed: int) -> random.Random:
        """The fault's own generator: the same seed and index give the same draws."""
        return random.Random(seed * 1_000_003 + self.index)


def parse_faults(items: object, *, where: str = 'faults') -> tuple[FaultSpec, ...]:
    """Validate a scenario's fault list.

    Raises:
        ConfigError: naming ``faults[i].<key>`` and what is wrong with it.

    """
    if not isinstance(items, Sequence) or isinstance(items, str):
        raise ConfigError(where, f'must be a list of faults, got {type(items).__name__}')
    faults = []
    for i, item in enumerate(items):
        name = f'{where}[{i}]'
        if not isinstance(item, Mapping):
            raise ConfigError(name, f'must be a mapping, got {item!r}')
        kind = item.get('kind')
        if kind not in KINDS:
            raise ConfigError(f'{name}.kind', f'{kind!r} is not one of {", ".join(KINDS)}')
        cls, allowed = KINDS[str(kind)]
        known = {'kind', 'target', 'start_s', 'duration_s', *allowed}
        unknown = sorted(set(item) - known)
        if unknown:
            raise ConfigError(f'{name}.{unknown[0]}', f'is not a parameter of {kind} '
                              f'(it takes {", ".join(sorted(known)) })')
        target = str(item.get('target', ''))
        if cls == SENSOR and target not in SENSOR_TARGETS:
            raise ConfigError(f'{name}.target', f'{target!r} is not one of '
                              f'{", ".join(SENSOR_TARGETS)}')
        if cls != SENSOR and target:
            raise ConfigError(f'{name}.target', f'{kind} takes no target')
        start = _number(item, 'start_s', name, None, 0.0, 1e7)
        duration = (math.inf if kind in PERMANENT or item.get('duration_s') is None
                    else _number(item, 'duration_s', name, None, 0.0, 1e7))
        if duration <= 0.0:
            raise ConfigError(f'{name}.duration_s', f'must be > 0, got {duration}')
        params = {key: _number(item, key, name, *bounds) for key, bounds in allowed.items()}
        faults.append(FaultSpec(i, str(kind), target, start, duration, params))
    return tuple(faults)


def _number(item: Mapping[str, object], key: str, where: str, default: float | None,
            low: float, high: float) -> float:
    value = item.get(key, default)
    if value is None:
        raise ConfigError(f'{where}.{key}', 'is required')
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{where}.{key}', f'must be a number, got {value!r}')
    number = float(value)
    if not (math.isfinite(number) and low <= number <= high):
        raise ConfigError(f'{where}.{key}', f'must be in [{low:g}, {high:g}], got {value}')
    return number


def of_class(faults: Sequence[FaultSpec], *classes: str) -> tuple[FaultSpec, ...]:
    """The faults of the given classes, in schedule order."""
    return tuple(f for f in faults if f.fault_class in classes)
