"""Typed settings: every field is a declared parameter of its node, of the declared type, and
bad values are refused with a message that names the parameter once."""

from __future__ import annotations

from dataclasses import fields
import typing

import pytest

from rbla_ros.errors import ConfigError
from rbla_ros.params import settings
from rbla_ros.params.settings import PlantSettings, ReplaySettings
from rbla_ros.params.specs import (
    CAN_BRIDGE_PARAMS,
    controller_specs,
    defaults,
    LIVE_VIEW_PARAMS,
    LOGGER_PARAMS,
    plant_specs,
    REPLAY_PARAMS,
)

SPECS = {'plant_emulator': plant_specs('rig') + plant_specs('sedan'),
         'mode_controller': controller_specs('rig') + controller_specs('sedan'),
         'mcap_logger': LOGGER_PARAMS, 'bag_replay': REPLAY_PARAMS,
         'can_bridge': CAN_BRIDGE_PARAMS, 'live_view': LIVE_VIEW_PARAMS}


def _plant(**changes: object) -> dict[str, object]:
    return defaults(plant_specs('rig')) | changes


@pytest.mark.parametrize('node', sorted(settings.ALL))
def test_every_field_is_a_declared_parameter_of_its_type(node: str) -> None:
    declared = {s.name: s.default for s in SPECS[node]}
    for cls in settings.ALL[node]:
        hints = typing.get_type_hints(cls)
        for f in fields(cls):
            assert f.name in declared, f'{cls.__name__}.{f.name} is not a {node} parameter'
            default = declared[f.name]
            kind = hints[f.name]
            if typing.get_origin(kind) is typing.Literal:
                assert default in typing.get_args(kind), f.name
            elif typing.get_origin(kind) is tuple:
                assert isinstance(default, list), f.name
            else:
                assert type(default) is kind, f'{f.name}: {type(default)} against {kind}'
        # ... and the defaults build.
        settings.build(cls, defaults(SPECS[node]) | {'model': 'rig'})


def test_an_enumeration_refuses_what_it_does_not_list() -> None:
    with pytest.raises(ConfigError) as err:
        settings.build(PlantSettings, _plant(timing='realtime'))  # type: ignore[arg-type]
    assert str(err.value) == "timing: 'realtime' is not one of wall, lockstep, follow"
    with pytest.raises(ConfigError, match=r"^mode: 'fast' is not one of play, regression$"):
        settings.build(ReplaySettings, defaults(REPLAY_PARAMS) | {'mode': 'fast'})


def test_a_wrong_type_names_the_parameter_once() -> None:
    with pytest.raises(ConfigError) as err:
        settings.build(PlantSettings, _plant(start_subscribers=1.5))  # type: ignore[arg-type]
    assert str(err.value) == 'start_subscribers: expected int, got 1.5'
    assert str(err.value).count('start_subscribers') == 1


def test_plant_rates_follow_from_the_step() -> None:
    # 1 kHz steps: 5 steps per 200 Hz sample, 10 per 100 Hz demand sample, 10 per 10 ms
    # control period, 1 ms = 1,000,000 ns per step.
    s = settings.build(PlantSettings, _plant(rate_hz=1000.0, publish_rate_hz=200.0,
                                             demand_rate_hz=100.0, control_period_s=0.01))
    assert (s.dt_ns, s.publish_divider, s.demand_divider) == (1_000_000, 5, 10)
    assert s.steps_in(s.control_period_s, 'control_period_s') == 10


@pytest.mark.parametrize(('changes', 'message'), [
    ({'publish_rate_hz': 300.0}, 'publish_rate_hz: 300.0 Hz does not divide rate_hz = 1000.0 Hz'),
    ({'demand_rate_hz': 2000.0}, 'demand_rate_hz: 2000.0 Hz does not divide rate_hz = 1000.0 Hz'),
    ({'control_period_s': 0.0105},
     'control_period_s: 0.0105 s is not a whole number of 1/rate_hz = 0.001 s steps'),
    ({'can_interface': 'virtual', 'timing': 'lockstep'},
     'can_interface: needs timing: wall (the timing is lockstep)'),
])
def test_plant_rates_that_do_not_fit_are_refused(changes: dict[str, object],
                                                 message: str) -> None:
    with pytest.raises(ConfigError) as err:
        settings.build(PlantSettings, _plant(rate_hz=1000.0, **changes))
    assert str(err.value) == message


def test_cpu_affinity_is_a_list_of_cpus() -> None:
    rt = settings.RealtimeSettings(realtime_priority=0, cpu_affinity='0, 1', lock_memory=False)
    assert rt.cpus() == [0, 1]
    assert settings.RealtimeSettings(0, '', False).cpus() is None
    with pytest.raises(ConfigError, match=r"^cpu_affinity: 'a' is not"):
        settings.RealtimeSettings(0, 'a', False).cpus()
