"""What a scenario run recorded, as plain arrays on the model's time axis (pure).

The runner decodes the run's bag into a :class:`Recording` (``rbla_ros.apps.hil_bag``); the
checks and the plots read only this.  Times are model time [s]: in lock-step the stamps are
model time already; on wall time the plant's first ``rbla/truth`` sample is t = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]


def _empty() -> Array:
    return np.zeros(0)


@dataclass
class Series:
    """Samples of the rig's joints: the truth (``rbla/truth``) or the sensors (joint_states)."""

    t: Array = field(default_factory=_empty)
    axle_angle: Array = field(default_factory=_empty)
    axle_speed: Array = field(default_factory=_empty)
    axle_torque: Array = field(default_factory=_empty)
    spring_angle: Array = field(default_factory=_empty)
    spring_torque: Array = field(default_factory=_empty)
    handle_torque: Array = field(default_factory=_empty)
    engaged: Array = field(default_factory=_empty)

    def __len__(self) -> int:
        return len(self.t)


@dataclass(frozen=True)
class FaultWindow:
    """One injected fault as the plant reported it on ``rbla/faults`` (its last report)."""

    label: str
    kind: str
    fault_class: str
    start_s: float
    end_s: float
    affected: int


@dataclass(frozen=True)
class DiagnosticRecord:
    """One /diagnostics status: when, whose, how bad, what it said."""

    t_s: float
    node: str
    level: int
    message: str
    values: dict[str, str]


@dataclass
class Recording:
    """Everything the checks look at; see the module docstring."""

    truth: Series = field(default_factory=Series)
    measured: Series = field(default_factory=Series)
    #: (model time [s], gear) of each gear command, in order.
    commands: list[tuple[float, int]] = field(default_factory=list)
    faults: list[FaultWindow] = field(default_factory=list)
    diagnostics: list[DiagnosticRecord] = field(default_factory=list)
    #: Model time origin on the recording's clock [ns] (0 in lock-step).
    t0_ns: int = 0

    def gear_at(self, t_s: float, default: int) -> int:
        """The gear commanded last at or before ``t_s``."""
        gear = default
        for t, g in self.commands:
            if t > t_s:
                break
            gear = g
        return gear

    def last_values(self, node: str) -> dict[str, str]:
        """The values of the last /diagnostics status of ``node`` (a substring of its name)."""
        for record in reversed(self.diagnostics):
            if node in record.node:
                return record.values
        return {}
