"""The one interface the emulator steps: both the operated rig and the sedan implement it.

:class:`~rbla_ros.model.rig.OperatedRig` (the §6 benchtop rig with its scripted operator) and
:class:`~rbla_ros.model.vehicle.VehicleModel` (the §5 sedan on a drive cycle) are structural
implementations: the plant node holds a ``Plant`` and never asks which one it is.
"""

from __future__ import annotations

from typing import Protocol

from rbla_ros.model.drivetrain import Derailleur


class Plant(Protocol):
    """A plant stepped at a fixed ``dt``, commanded by gear, read as joint quantities.

    The axle is the handle axle on the rig and the wheel axle (x_c / r_w) on the sedan; the
    spring is the spool angle on the rig and theta_s on the sedan.
    """

    derailleur: Derailleur
    #: Stops at the store's hard limit so far (the strap's stop, or theta_smax); the controller
    #: must never cause one.
    limit_events: int

    @property
    def time_s(self) -> float:
        """Model time [s]."""

    @property
    def engaged_gear(self) -> int:
        """The gear the chain is on."""

    @property
    def axle_angle_rad(self) -> float:
        """[rad]."""

    @property
    def axle_speed_rad_s(self) -> float:
        """[rad/s]."""

    @property
    def axle_torque_nm(self) -> float:
        """The store's torque on the axle [N·m]."""

    @property
    def spring_angle_rad(self) -> float:
        """[rad]."""

    @property
    def spring_speed_rad_s(self) -> float:
        """[rad/s]."""

    @property
    def spring_torque_nm(self) -> float:
        """[N·m]."""

    @property
    def spring_energy_j(self) -> float:
        """Energy in the store [J]."""

    @property
    def handle_torque_nm(self) -> float:
        """The operator's torque on the handle [N·m] (0 where there is no handle)."""

    @property
    def demand(self) -> float:
        """The operator's or driver's demand now (rig: rad/s, sedan: m/s^2)."""

    @property
    def phase(self) -> str:
        """The name of the profile phase or cycle state now."""

    @property
    def finished(self) -> bool:
        """True once a finite profile or cycle is over."""

    def energy_accounts(self) -> tuple[float, ...] | None:
        """The energy accounts published on rbla/energy, or None where there are none."""

    def request_gear(self, gear: int) -> None:
        """Command the derailleur.

        Raises:
            ConfigError: ``gear`` is not a gear index.

        """

    def step(self, dt: float) -> None:
        """Advance by ``dt`` [s]."""
