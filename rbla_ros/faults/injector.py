"""The plant's fault injector: one schedule, applied to the model, its sensors and its bus (pure).

The plant node calls :meth:`FaultInjector.before_step` before each model step,
:meth:`FaultInjector.measure` on each sample it reports, and publishes :meth:`report` whenever
:meth:`changed` says the set of active faults did.  The bus faults are the rig CAN port's
(:class:`~rbla_ros.faults.bus.BusFaults`, which needs the DBC); the injector only refuses them
where there is no bus.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rbla_ros.errors import ConfigError
from rbla_ros.faults.plant import PlantFaults
from rbla_ros.faults.schedule import FaultSchedule
from rbla_ros.faults.sensors import SensorFaults
from rbla_ros.faults.spec import BUS, FaultSpec, of_class


@dataclass(frozen=True)
class FaultState:
    """One fault as /diagnostics-like reports show it."""

    fault: FaultSpec
    active: bool
    affected: int


class FaultInjector:
    """The sensor, derailleur and mechanism faults of one plant; see the module docstring."""

    def __init__(self, schedule: FaultSchedule, *, idle_gear: int, brake_gear: int,
                 mechanism: bool, bus: bool) -> None:
        """Raises ConfigError naming ``fault_file`` for bus faults without a bus."""
        self.schedule = schedule
        if of_class(schedule.faults, BUS) and not bus:
            first = of_class(schedule.faults, BUS)[0]
            raise ConfigError('fault_file', f'{first.label} is a bus fault, and this plant has '
                              'no bus (set can_interface, topology: can)')
        self.sensors = SensorFaults(schedule.faults, schedule.seed)
        self.plant = PlantFaults(schedule.faults, idle_gear=idle_gear, brake_gear=brake_gear,
                                 mechanism=mechanism)
        self._active: tuple[str, ...] | None = None
        #: Counts of faults applied elsewhere (the bus), by label, merged into the report.
        self.external: dict[str, int] = {}

    def before_step(self, t_s: float, model: Any) -> None:
        """Start and end the model's faults due at model time ``t_s``."""
        if self.plant:
            self.plant.apply(t_s, model)

    def measure(self, t_s: float, axle_speed: float, spring_angle: float) -> tuple[float, float]:
        """What the sensors report for these true values at ``t_s``."""
        if not self.sensors:
            return axle_speed, spring_angle
        return self.sensors.apply(t_s, axle_speed, spring_angle)

    def changed(self, t_s: float) -> bool:
        """True if the set of active faults differs from the last call's."""
        active = self.schedule.active_labels(t_s)
        if active == self._active:
            return False
        self._active = active
        return True

    def report(self, t_s: float) -> list[FaultState]:
        """Every fault, whether it is active at ``t_s``, and what it changed so far."""
        counts = {**self.sensors.affected, **self.plant.starts, **self.external}
        return [FaultState(f, f.active(t_s), counts.get(f.label, 0))
                for f in self.schedule.faults]
