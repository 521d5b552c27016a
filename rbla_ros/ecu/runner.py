"""The plant's stepping, the same in every timing mode: steps, gears, faults, sample rows.

:class:`PlantRunner` owns the model (the operated rig or the sedan), its fault injector and the
step count.  :meth:`PlantRunner.advance` runs steps and writes each due sample into a row
(:mod:`.record`) that a :class:`Sink` hands out: the rig's process writes the shared-memory
ring, the in-process node (lock-step, follow) a row it publishes at once.  So what a sample
holds, and when one is due, is decided here once.

The stamps: ``t0_ns + steps * dt``.  ``t0_ns`` is the run's start on the stamps' clock (the
wall clock, or 0 in lock-step), moved forward by the time of skipped steps so that the stamps
keep following the clock they started on.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Protocol

import numpy as np

from rbla_ros.ecu import record as rec
from rbla_ros.errors import ConfigError
from rbla_ros.faults.injector import FaultInjector
from rbla_ros.faults.schedule import FaultSchedule
from rbla_ros.model.drivetrain import check_gear
from rbla_ros.model.plant import Plant
from rbla_ros.model.rig import OperatedRig
from rbla_ros.model.vehicle import VehicleModel
from rbla_ros.params import settings
from rbla_ros.params.settings import PlantSettings
from rbla_ros.params.specs import (
    build_profile,
    build_rig,
    build_transmission,
    build_vehicle,
    ParamValue,
)


class Sink(Protocol):
    """Where the runner writes its sample rows."""

    def slot(self) -> np.ndarray:
        """The row to fill next."""

    def commit(self, stamp_ns: int) -> bool:
        """The row is complete; False if it had to be dropped."""


class PlantRunner:
    """The model, its faults and its step count; see the module docstring."""

    def __init__(self, values: Mapping[str, ParamValue], *, bus: bool = False) -> None:
        """Build from the plant's parameter values (``model`` included).

        Raises:
            ConfigError: naming the parameter that is wrong.

        """
        s = settings.build(PlantSettings, dict(values))
        self.settings = s
        self.model = s.model
        if s.model == 'rig':
            self.plant: Plant = OperatedRig(build_rig(values), build_profile(values))
        else:
            self.plant = VehicleModel(build_vehicle(values))
        self.dt_ns = s.dt_ns
        self.dt_s = self.dt_ns * 1e-9
        self.publish_divider = s.publish_divider
        self.demand_divider = s.demand_divider
        self.run_for_steps = round(s.run_for_s * s.rate_hz)
        self.faults: FaultInjector | None = None
        trans = build_transmission(values)
        self.idle_gear = trans.idle_gear
        #: A lifecycle deactivate's state (see :meth:`quiet`): idle commanded, nothing out.
        self.inactive = False
        if s.fault_file:
            self.faults = FaultInjector(FaultSchedule.from_file(s.fault_file),
                                        idle_gear=trans.idle_gear, brake_gear=trans.brake_gear,
                                        mechanism=s.model == 'rig', bus=bus)
        self.steps = 0
        self.t0_ns = 0
        self.pending_gear: int | None = None
        self.last_engaged = self.plant.engaged_gear
        #: Whether sample rows carry joint_states and demand (not over CAN, where the frames
        #: are the samples) and the truth (fault runs).
        self.streaming = True
        self.counts = {'gear_commands': 0, 'rejected_gear_commands': 0, 'published_states': 0,
                       'dropped_samples': 0, 'ignored_while_inactive': 0}

    # -- inputs -------------------------------------------------------------------------------

    def command(self, gear: int) -> str | None:
        """A gear command, applied at the next step; the reason if it is refused.

        While inactive (:meth:`quiet`) every command is ignored, and counted.
        """
        if self.inactive:
            self.counts['ignored_while_inactive'] += 1
            return None
        self.counts['gear_commands'] += 1
        try:
            check_gear(gear, self.plant.derailleur.gear_count)
        except ConfigError as err:
            self.counts['rejected_gear_commands'] += 1
            return str(err)
        self.pending_gear = gear
        return None

    def quiet(self, inactive: bool, sink: Sink | None = None) -> None:
        """Enter or leave the inactive state of a lifecycle deactivate.

        Inactive, the rig goes on in its idle gear (the shift completes as its physics allows)
        and ignores gear commands, and its caller steps it with no sink: nothing is published
        and no frame is sent.  On leaving, the current state goes to ``sink`` at once with the
        engaged gear, so that the stream resumes with where the rig is now.
        """
        was, self.inactive = self.inactive, inactive
        if inactive and not was:
            self.pending_gear = self.idle_gear
        if was and not inactive and sink is not None:
            self.last_engaged = self.plant.engaged_gear
            flags = rec.ENGAGED_CHANGED
            if self.streaming:
                flags |= rec.STATE | rec.DEMAND_DUE | (rec.TRUTH if self.faults else 0)
            self.emit(sink, flags)

    # -- stepping -----------------------------------------------------------------------------

    @property
    def model_time_s(self) -> float:
        """Model time [s]: the fault schedule's clock."""
        return self.steps * self.dt_s

    @property
    def finished(self) -> bool:
        """True once the profile or cycle is over, or ``run_for_s`` of model time has run."""
        return self.plant.finished or (0 < self.run_for_steps <= self.steps)

    def stamp_ns(self) -> int:
        """The stamp of the current state."""
        return self.t0_ns + self.steps * self.dt_ns

    def skip(self, steps: int) -> None:
        """``steps`` of time passed without being run: the stamps move on with the clock."""
        self.t0_ns += steps * self.dt_ns

    def advance(self, count: int, sink: Sink | None) -> bool:
        """Run ``count`` steps (fewer once finished); each due sample goes to ``sink``.

        Every due sample is written, catch-up steps included, so a late tick leaves no gap in
        the stream.  Returns whether a fault started or ended (the node reports rbla/faults).
        """
        plant, faults = self.plant, self.faults
        if self.pending_gear is not None:
            gear, self.pending_gear = self.pending_gear, None
            plant.request_gear(gear)
        for _ in range(count):
            if self.finished:
                break
            if faults is not None:
                faults.before_step(self.model_time_s, plant)
            plant.step(self.dt_s)
            self.steps += 1
            if sink is None:
                continue
            flags = 0
            if self.streaming and self.steps % self.publish_divider == 0:
                flags |= rec.STATE
            if self.streaming and self.steps % self.demand_divider == 0:
                flags |= rec.DEMAND_DUE
            if plant.engaged_gear != self.last_engaged:
                flags |= rec.ENGAGED_CHANGED
                self.last_engaged = plant.engaged_gear
            if flags & rec.STATE and faults is not None:
                flags |= rec.TRUTH
            if flags:
                self.emit(sink, flags)
        return faults is not None and faults.changed(self.model_time_s)

    def emit(self, sink: Sink, flags: int) -> bool:
        """Write the current state with ``flags`` into the sink's next row."""
        self.fill(sink.slot(), flags)
        if sink.commit(self.stamp_ns()):
            self.counts['published_states'] += bool(flags & rec.STATE)
            return True
        self.counts['dropped_samples'] += 1
        return False

    def measured(self) -> tuple[float, float]:
        """Axle speed and spring angle as the sensors report them now."""
        plant = self.plant
        speed, angle = plant.axle_speed_rad_s, plant.spring_angle_rad
        if self.faults is None:
            return speed, angle
        return self.faults.measure(self.model_time_s, speed, angle)

    def fill(self, row: np.ndarray, flags: int) -> None:
        """The current state as one sample row (:mod:`.record`)."""
        plant = self.plant
        speed, angle = self.measured()
        row[rec.FLAGS] = flags
        row[rec.MODEL_TIME] = self.model_time_s
        row[rec.AXLE_SPEED] = speed
        row[rec.SPRING_ANGLE] = angle
        row[rec.AXLE_ANGLE] = plant.axle_angle_rad
        row[rec.AXLE_TORQUE] = plant.axle_torque_nm
        row[rec.SPRING_SPEED] = plant.spring_speed_rad_s
        row[rec.SPRING_TORQUE] = plant.spring_torque_nm
        row[rec.HANDLE_TORQUE] = plant.handle_torque_nm
        row[rec.ENGAGED] = plant.engaged_gear
        row[rec.SHIFTING] = 1.0 if plant.derailleur.shifting else 0.0
        row[rec.DEMAND] = plant.demand
        row[rec.TRUE_AXLE_SPEED] = plant.axle_speed_rad_s
        row[rec.TRUE_SPRING_ANGLE] = plant.spring_angle_rad
        accounts = plant.energy_accounts() if flags & rec.STATE else None
        if accounts is not None:
            row[rec.FLAGS] = flags | rec.ACCOUNTS_DUE
            row[rec.ACCOUNTS:rec.ACCOUNTS + len(accounts)] = accounts

    def state(self) -> dict[str, object]:
        """The plant's state for /diagnostics."""
        plant = self.plant
        return {'model_time_s': f'{plant.time_s:.3f}', 'steps': self.steps,
                'phase': plant.phase, 'demand': plant.demand,
                'engaged_gear': plant.engaged_gear, 'shifting': plant.derailleur.shifting,
                'spring_angle_rad': f'{plant.spring_angle_rad:.5f}',
                'spring_energy_j': f'{plant.spring_energy_j:.4f}',
                'limit_events': plant.limit_events, 'finished': self.finished,
                **self.counts}

    def fault_report(self) -> list[dict[str, object]]:
        """Every fault's state now, as plain values (rbla/faults)."""
        if self.faults is None:
            return []
        out = []
        for state in self.faults.report(self.model_time_s):
            f = state.fault
            out.append({'label': f.label, 'active': state.active, 'kind': f.kind,
                        'class': f.fault_class, 'target': f.target, 'start_s': f.start_s,
                        'end_s': f.end_s, 'affected': state.affected, 'params': dict(f.params)})
        return out


class OneRow:
    """A sink of one reusable row that hands each committed row to ``emit`` at once."""

    def __init__(self, emit: Callable[[int, np.ndarray], object]) -> None:
        self.row = np.zeros(rec.WIDTH)
        self._emit = emit

    def slot(self) -> np.ndarray:
        """The one row."""
        return self.row

    def commit(self, stamp_ns: int) -> bool:
        """Hand the row over now."""
        self._emit(stamp_ns, self.row)
        return True
