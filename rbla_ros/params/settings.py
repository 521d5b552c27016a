"""Typed, frozen settings per node, built once at start from the declared parameter values.

A node declares its parameters from the :mod:`~rbla_ros.params.specs` table, then builds one of
these: each field takes the parameter of the same name, its type checked against the field's
annotation.  A ``Literal`` field is an enumeration: a value outside it is refused with a
ConfigError that names the parameter and the choices.  The model (physics) objects are built
from the same values by the builders in specs.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
import typing
from typing import Any, ClassVar, Literal, Protocol, TypeVar

from rbla_ros.errors import ConfigError
from rbla_ros.params.specs import ParamValue


class _Dataclass(Protocol):
    __dataclass_fields__: ClassVar[dict[str, Any]]


T = TypeVar('T', bound=_Dataclass)

Timing = Literal['wall', 'lockstep', 'follow']
Side = Literal['controller', 'rig']
ReplayMode = Literal['play', 'regression']


def _coerce(name: str, value: object, kind: Any) -> object:
    """``value`` as the annotated type ``kind``, or a ConfigError naming ``name``."""
    origin = typing.get_origin(kind)
    if origin is Literal:
        choices = typing.get_args(kind)
        if value not in choices:
            raise ConfigError(name, f'{value!r} is not one of {", ".join(map(str, choices))}')
        return value
    if origin is tuple:
        item = typing.get_args(kind)[0]
        if not isinstance(value, (list, tuple)):
            raise ConfigError(name, f'expected a list, got {value!r}')
        return tuple(_coerce(name, v, item) for v in value)
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(name, f'expected a number, got {value!r}')
        return float(value)
    if kind in (int, bool, str):
        if type(value) is not kind:
            raise ConfigError(name, f'expected {kind.__name__}, got {value!r}')
        return value
    raise TypeError(f'{name}: unsupported settings type {kind!r}')  # a programming error


def build(cls: type[T], values: Mapping[str, ParamValue]) -> T:
    """The settings dataclass ``cls`` from the declared ``values``.

    Raises:
        ConfigError: naming the parameter whose value does not fit its field.

    """
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, object] = {}
    for f in fields(cls):
        name = f.name
        if name not in values:
            raise ConfigError(name, 'not declared by this node')
        kwargs[f.name] = _coerce(name, values[name], hints[f.name])
    return cls(**kwargs)


@dataclass(frozen=True)
class RealtimeSettings:
    """The scheduling a node asks for (see :mod:`rbla_ros.control.realtime`)."""

    realtime_priority: int
    cpu_affinity: str
    lock_memory: bool
    cpu_latency_us: int = -1

    def cpus(self) -> list[int] | None:
        """``cpu_affinity`` as CPU numbers (None: leave the affinity alone).

        Raises:
            ConfigError: if it is not a comma-separated list of CPU numbers.

        """
        text = self.cpu_affinity.strip()
        if not text:
            return None
        try:
            return [int(c) for c in text.split(',')]
        except ValueError:
            raise ConfigError('cpu_affinity', f'{self.cpu_affinity!r} is not a comma-separated '
                              'list of CPU numbers, for example 0,1') from None


@dataclass(frozen=True)
class PlantSettings:
    """plant_emulator's own settings (the model's come from the specs builders)."""

    model: Literal['rig', 'sedan']
    timing: Timing
    rate_hz: float
    publish_rate_hz: float
    demand_rate_hz: float
    control_period_s: float
    lockstep_timeout_s: float
    start_subscribers: int
    max_catchup_steps: int
    spin_margin_us: float
    wait_for_controller: bool
    can_interface: str
    rig_in_process: bool
    diagnostics_period_s: float
    fault_file: str
    run_for_s: float
    exit_when_finished: bool

    def __post_init__(self) -> None:
        """Check the rates against each other (each alone is checked by its declared range)."""
        for name in ('publish_rate_hz', 'demand_rate_hz'):
            sub = getattr(self, name)
            ratio = self.rate_hz / sub
            if sub > self.rate_hz or abs(ratio - round(ratio)) > 1e-9:
                raise ConfigError(name, f'{sub} Hz does not divide rate_hz = {self.rate_hz} Hz')
        self.steps_in(self.control_period_s, 'control_period_s')
        if self.can_interface and self.timing != 'wall':
            raise ConfigError('can_interface', f'needs timing: wall (the timing is {self.timing})')

    @property
    def dt_ns(self) -> int:
        """The integration step [ns]."""
        return int(round(1e9 / self.rate_hz))

    def steps_in(self, period_s: float, name: str) -> int:
        """How many integration steps make ``period_s``, the value of parameter ``name``.

        Raises:
            ConfigError: naming ``name`` if it is not a whole number of steps.

        """
        steps = period_s * self.rate_hz
        if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
            raise ConfigError(name, f'{period_s:g} s is not a whole number of 1/rate_hz = '
                              f'{1.0 / self.rate_hz:g} s steps')
        return int(round(steps))

    @property
    def publish_divider(self) -> int:
        """Steps per joint_states sample."""
        return int(round(self.rate_hz / self.publish_rate_hz))

    @property
    def demand_divider(self) -> int:
        """Steps per demand sample."""
        return int(round(self.rate_hz / self.demand_rate_hz))


@dataclass(frozen=True)
class CanPortSettings:
    """The emulated rig's own CAN port (plant_emulator with ``can_interface`` set)."""

    can_interface: str
    can_channel: str
    can_bitrate: int
    dbc_file: str
    can_rx_timeout_s: float
    can_failsafe: bool = True


@dataclass(frozen=True)
class ControllerSettings:
    """mode_controller's own settings (the policy's come from ``build_policy``)."""

    model: Literal['rig', 'sedan']
    lockstep: bool
    limit_to_demand: bool
    stale_timeout_s: float
    control_period_s: float
    diagnostics_period_s: float


@dataclass(frozen=True)
class LoggerSettings:
    """mcap_logger's settings."""

    output: str
    topics: tuple[str, ...]
    regex: str
    exclude_regex: str
    include_hidden_topics: bool
    start_publishers: tuple[str, ...]
    discovery_period_s: float
    queue_depth: int
    chunk_size_bytes: int
    flush_period_s: float
    max_bag_size_bytes: int
    max_bag_duration_s: float
    drain_period_s: float
    diagnostics_period_s: float
    snapshot_mode: bool
    snapshot_before_s: float
    snapshot_after_s: float
    snapshot_max_bytes: int
    snapshot_on_error: bool

    def start_counts(self) -> dict[str, int]:
        """``start_publishers`` as topic -> publishers wanted.

        Raises:
            ConfigError: naming an entry that is not ``topic=N`` with N >= 1.

        """
        counts: dict[str, int] = {}
        for entry in self.start_publishers:
            topic, sep, count = entry.rpartition('=')
            try:
                wanted = int(count)
            except ValueError:
                wanted = 0
            if not sep or not topic.strip() or wanted < 1:
                raise ConfigError('start_publishers', f'{entry!r} is not topic=N with N >= 1, '
                                  'for example /diagnostics=2')
            counts[topic.strip()] = wanted
        return counts


@dataclass(frozen=True)
class ReplaySettings:
    """bag_replay's settings."""

    bag: str
    mode: ReplayMode
    rate: float
    start_offset_s: float
    loop: bool
    topics: tuple[str, ...]
    clock: bool
    clock_rate_hz: float
    start_delay_s: float
    wait_for_subscribers: int
    regression_tolerance_s: float
    answer_timeout_s: float
    report_file: str


@dataclass(frozen=True)
class BridgeSettings:
    """can_bridge's settings."""

    interface: str
    channel: str
    bitrate: int
    dbc_file: str
    side: Side
    tx_period_s: float
    rx_timeout_s: float
    counter_tolerance: int
    reconnect_min_s: float
    reconnect_max_s: float
    raw_log: str
    heartbeat_period_s: float
    kernel_filters: bool
    start_subscribers: int
    diagnostics_period_s: float
    idle_gear: int


@dataclass(frozen=True)
class LiveViewSettings:
    """live_view's settings."""

    host: str
    port: int
    allow_remote: bool
    topics: tuple[str, ...]
    client_queue: int
    discovery_period_s: float
    diagnostics_period_s: float


#: Every node's settings class, and the spec table its fields must come from (test_config).
ALL: dict[str, tuple[type, ...]] = {
    'live_view': (LiveViewSettings,),
    'plant_emulator': (PlantSettings, CanPortSettings, RealtimeSettings),
    'mode_controller': (ControllerSettings, RealtimeSettings),
    'mcap_logger': (LoggerSettings, RealtimeSettings),
    'bag_replay': (ReplaySettings,),
    'can_bridge': (BridgeSettings, RealtimeSettings),
}
