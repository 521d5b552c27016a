"""Derailleur and mechanism faults, applied to the model between its steps (pure).

:class:`PlantFaults` is called once per model step, before it, with the model time.  A fault
acts on its edges (it starts, it ends), through the hooks the models expose:

* ``no_engage``: the derailleur ignores every request while active (``ignore_requests``);
* ``late_engage``: each shift takes ``delay_s`` longer while active (``extra_time_s``);
* ``slip``: at its start the chain jumps to the neighbouring gear (towards the brake gear from
  idle, towards idle from any other gear), and the derailleur then shifts back to its target;
* ``stuck_shifting``: a shift under way, or requested while active, never completes (``hold``):
  the derailleur reports shifting and stays on the old gear;
* ``strap_break`` (rig): the strap snaps, for good (``break_strap``);
* ``drag_rise`` (rig): ``torque_nm`` more Coulomb drag while active (``extra_drag_nm``);
* ``handle_stop`` (rig): the axle stops dead and is held while active (``jammed``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rbla_ros.errors import ConfigError
from rbla_ros.faults.spec import DERAILLEUR, FaultSpec, MECHANISM


class PlantFaults:
    """The derailleur and mechanism faults of a schedule, for one model."""

    def __init__(self, faults: Sequence[FaultSpec], *, idle_gear: int, brake_gear: int,
                 mechanism: bool) -> None:
        """Raises ConfigError naming ``faults[i].kind``: a mechanism fault, no mechanism."""
        self.faults = tuple(f for f in faults if f.fault_class in (DERAILLEUR, MECHANISM))
        for f in self.faults:
            if f.fault_class == MECHANISM and not mechanism:
                raise ConfigError(f'faults[{f.index}].kind', f'{f.kind} needs the rig model '
                                  '(the sedan has no strap, handle or drag hooks)')
        self._on = [False] * len(self.faults)
        self._idle = idle_gear
        self._brake = brake_gear
        #: Times each fault started, by label.
        self.starts = {f.label: 0 for f in self.faults}

    def __bool__(self) -> bool:
        return bool(self.faults)

    def apply(self, t_s: float, model: Any) -> None:
        """Start and end the faults due at model time ``t_s`` on ``model``."""
        for i, fault in enumerate(self.faults):
            active = fault.active(t_s)
            if active is self._on[i]:
                continue
            self._on[i] = active
            if active:
                self.starts[fault.label] += 1
            self._edge(fault, active, model)

    def _edge(self, fault: FaultSpec, active: bool, model: Any) -> None:
        derailleur = model.derailleur
        kind = fault.kind
        if kind == 'no_engage':
            derailleur.ignore_requests = active
        elif kind == 'late_engage':
            derailleur.extra_time_s = fault.params['delay_s'] if active else 0.0
        elif kind == 'stuck_shifting':
            derailleur.hold = active
        elif kind == 'slip' and active:
            engaged = derailleur.engaged
            derailleur.slip(self._brake if engaged == self._idle else self._idle)
        elif kind == 'strap_break' and active:
            model.break_strap()
        elif kind == 'drag_rise':
            model.extra_drag_nm = fault.params['torque_nm'] if active else 0.0
        elif kind == 'handle_stop':
            model.jammed = active
