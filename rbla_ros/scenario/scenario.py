"""A fault scenario: what runs, which faults it injects, and which checks it must pass (pure).

A scenario file (``config/scenarios/*.yaml``)::

    name: spring_freeze_while_braking
    description: The spring-angle sensor freezes while the rig brakes.
    model: rig                 # rig | sedan (one definition each: config/<model>.yaml)
    topology: direct           # direct (DDS) | can (the plant on the bus, can_bridge beside)
    timing: lockstep           # lockstep (deterministic) | wall (real time; required by can)
    duration_s: 10             # model time the run lasts
    seed: 7                    # the faults' random draws
    plant_emulator: {}         # parameter overrides (an operator profile, rates, ...)
    mode_controller: {}        # parameter overrides (the controller under test)
    faults:                    # rbla_ros.faults.spec
      - {kind: freeze, target: spring_angle, start_s: 3.0, duration_s: 2.0}
    checks:                    # rbla_ros.scenario.checks
      - {check: spring_limit}
      - {check: idle_while_faulted, within_s: 0.1}

Every key is checked on load; a mistake is a ConfigError naming the file and the key.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rbla_ros.errors import ConfigError
from rbla_ros.faults.schedule import FaultSchedule
from rbla_ros.faults.spec import GRAPH, of_class

MODELS = ('rig', 'sedan')
TOPOLOGIES = ('direct', 'can')
TIMINGS = ('lockstep', 'wall')
KEYS = {'name', 'description', 'model', 'topology', 'timing', 'duration_s', 'seed',
        'plant_emulator', 'mode_controller', 'faults', 'checks'}


@dataclass(frozen=True)
class CheckSpec:
    """One check of a scenario: its kind and its parameters."""

    check: str
    params: Mapping[str, Any] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """The check as reports name it, e.g. ``diagnostics_error(spring)``."""
        detail = (self.params.get('names') or self.params.get('kind')
                  or ('engaged' if self.params.get('gear') == 'engaged' else ''))
        return f'{self.check}({detail})' if detail else self.check


@dataclass(frozen=True)
class Scenario:
    """One scenario file, validated; see the module docstring."""

    path: Path
    name: str
    description: str
    model: str
    topology: str
    timing: str
    duration_s: float
    schedule: FaultSchedule
    plant_params: Mapping[str, Any]
    controller_params: Mapping[str, Any]
    checks: tuple[CheckSpec, ...]

    @classmethod
    def load(cls, path: str | Path) -> Scenario:
        """Read and validate a scenario file.

        Raises:
            ConfigError: naming ``<file>: <key>`` and what is wrong.

        """
        path = Path(path)
        try:
            doc = yaml.safe_load(path.read_text(encoding='utf-8'))
        except (OSError, yaml.YAMLError) as err:
            raise ConfigError(str(path), f'cannot read the scenario: {err}') from err
        if not isinstance(doc, Mapping):
            raise ConfigError(str(path), 'a scenario is a mapping (see docs/faults.md)')
        try:
            return cls._from(path, doc)
        except ConfigError as err:
            raise ConfigError(f'{path.name}: {err.name}', err.problem) from err

    @classmethod
    def _from(cls, path: Path, doc: Mapping[str, Any]) -> Scenario:
        unknown = sorted(set(doc) - KEYS)
        if unknown:
            raise ConfigError(unknown[0], f'is not a scenario key ({", ".join(sorted(KEYS))})')
        for key, choices in (('model', MODELS), ('topology', TOPOLOGIES), ('timing', TIMINGS)):
            if doc.get(key, choices[0]) not in choices:
                raise ConfigError(key, f'{doc.get(key)!r} is not one of {", ".join(choices)}')
        topology = doc.get('topology', 'direct')
        timing = doc.get('timing', 'lockstep')
        if topology == 'can' and timing != 'wall':
            raise ConfigError('timing', 'the CAN topology runs on wall time only')
        duration = doc.get('duration_s')
        if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not (
                0.0 < float(duration) <= 3600.0):
            raise ConfigError('duration_s', f'must be a number of seconds in (0, 3600], '
                              f'got {duration!r}')
        for key in ('plant_emulator', 'mode_controller'):
            if not isinstance(doc.get(key, {}), Mapping):
                raise ConfigError(key, 'must be a mapping of parameter overrides')
        checks = []
        for i, item in enumerate(doc.get('checks') or []):
            if not isinstance(item, Mapping) or 'check' not in item:
                raise ConfigError(f'checks[{i}]', f'must be a mapping with a check, got {item!r}')
            params = {k: v for k, v in item.items() if k != 'check'}
            checks.append(CheckSpec(str(item['check']), params))
        if not checks:
            raise ConfigError('checks', 'a scenario needs at least one check')
        schedule = FaultSchedule.from_mapping(doc)
        graph_faults = of_class(schedule.faults, GRAPH)
        if graph_faults and timing != 'wall':
            raise ConfigError('timing', f'{graph_faults[0].label} needs timing: wall (lock-step '
                              'takes its gears from rbla/step_ack, not derailleur/gear)')
        name = str(doc.get('name') or path.stem)
        return cls(path=path, name=name, description=str(doc.get('description', '')),
                   model=str(doc.get('model', 'rig')), topology=str(topology),
                   timing=str(timing), duration_s=float(duration),
                   schedule=schedule,
                   plant_params=dict(doc.get('plant_emulator') or {}),
                   controller_params=dict(doc.get('mode_controller') or {}),
                   checks=tuple(checks))
