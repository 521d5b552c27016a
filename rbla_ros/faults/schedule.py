"""A scenario's fault schedule: its faults and its seed, read from a scenario file (pure)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import yaml

from rbla_ros.errors import ConfigError
from rbla_ros.faults.spec import FaultSpec, parse_faults


@dataclass(frozen=True)
class FaultSchedule:
    """The faults of one run, and the seed of their random draws."""

    faults: tuple[FaultSpec, ...] = ()
    seed: int = 0

    @classmethod
    def from_mapping(cls, doc: Mapping[str, object], *, where: str = 'faults') -> FaultSchedule:
        """The ``faults`` list and ``seed`` of a scenario document.

        Raises:
            ConfigError: naming the key that is wrong.

        """
        seed = doc.get('seed', 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError('seed', f'must be a non-negative integer, got {seed!r}')
        items = doc.get('faults') or []
        return cls(parse_faults(items, where=where), seed)

    @classmethod
    def from_file(cls, path: str | Path, *, name: str = 'fault_file') -> FaultSchedule:
        """The schedule of a scenario (or bare fault) YAML file.

        Raises:
            ConfigError: naming ``name`` if the file cannot be read, or the key that is wrong.

        """
        try:
            doc = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
        except (OSError, yaml.YAMLError) as err:
            raise ConfigError(name, f'cannot read {path}: {err}') from err
        if not isinstance(doc, Mapping):
            raise ConfigError(name, f'{path} is not a mapping with a faults list')
        return cls.from_mapping(doc)

    def active_labels(self, t_s: float) -> tuple[str, ...]:
        """The labels of the faults in force at model time ``t_s``."""
        return tuple(f.label for f in self.faults if f.active(t_s))
