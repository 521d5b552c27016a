"""Energy-storage springs seen from the spring coordinate theta_s: torque, energy, hard limits."""

from __future__ import annotations

from dataclasses import dataclass
import math

from rbla_ros.errors import check_number, ConfigError


@dataclass(frozen=True)
class TorsionSpring:
    """A linear torsion spring, the paper's storage element (§3, Eq. 16).

    Attributes:
        stiffness_nm_per_rad: k_theta [N·m/rad].
        max_angle_rad: the deflection at which the spring is fully wound [rad]; the design
            limit theta_smax.  The spring itself is linear on both sides of zero.

    """

    stiffness_nm_per_rad: float
    max_angle_rad: float = math.inf

    def __post_init__(self) -> None:
        """Reject non-physical values.

        Raises:
            ConfigError: naming the parameter.

        """
        check_number('spring_stiffness_nm_per_rad', self.stiffness_nm_per_rad, minimum=0.0)
        if not self.max_angle_rad > 0.0:
            raise ConfigError('spring_angle_max_rad', f'must be > 0, got {self.max_angle_rad}')

    def torque(self, theta_rad: float) -> float:
        """Spring torque about its own axis [N·m] at deflection ``theta_rad``."""
        return self.stiffness_nm_per_rad * theta_rad

    def energy(self, theta_rad: float) -> float:
        """Stored strain energy [J]."""
        return 0.5 * self.stiffness_nm_per_rad * theta_rad * theta_rad

    @property
    def wound_limit_rad(self) -> float:
        """The hard limit of theta_s [rad]."""
        return self.max_angle_rad


@dataclass(frozen=True)
class StrapSpring:
    """The §6 prototype's store: an extension spring pulled by a strap that winds onto a spool.

    The spring coordinate is the spool (= carrier, R_s = 1) angle theta in the winding
    direction.  The spring extends by ``spool_radius_m * theta`` while theta > 0.

    Physical limits, as modelled:
      * Slack: for theta < 0 the strap is slack and the spring exerts nothing; a spring cannot
        push.  The model assumes the slack strap does not wrap back onto the spool the other
        way round; the controller's empty interlock is what keeps a real rig out of that region.
      * Strap limit: the extension cannot exceed the strap length, because then the spring end
        reaches the spool.  ``wound_limit_rad = strap_length_m / spool_radius_m`` is a rigid
        stop (see :mod:`rbla_ros.model.rig` for how the stop acts on the axle).

    Attributes:
        stiffness_n_per_m: k of the extension spring [N/m] (0.36, 0.72 or 1.44 N/mm on the rig).
        spool_radius_m: r_d [m] (0.184 m).
        strap_length_m: length of strap that can be wound [m] (0.900 m).

    """

    stiffness_n_per_m: float
    spool_radius_m: float
    strap_length_m: float

    def __post_init__(self) -> None:
        """Reject non-physical values.

        Raises:
            ConfigError: naming the parameter.

        """
        check_number('spring_stiffness_n_per_mm', self.stiffness_n_per_m, minimum=0.0)
        check_number('spool_radius_m', self.spool_radius_m, minimum=0.0)
        check_number('strap_length_m', self.strap_length_m, minimum=0.0)

    @property
    def torsional_stiffness_nm_per_rad(self) -> float:
        """K * r_d^2: the spool torque per radian of winding while the strap is taut [N·m/rad]."""
        return self.stiffness_n_per_m * self.spool_radius_m * self.spool_radius_m

    @property
    def wound_limit_rad(self) -> float:
        """The spool angle at which the whole strap is wound [rad]."""
        return self.strap_length_m / self.spool_radius_m

    def extension_m(self, theta_rad: float) -> float:
        """Spring extension [m]; zero while the strap is slack."""
        return self.spool_radius_m * theta_rad if theta_rad > 0.0 else 0.0

    def torque(self, theta_rad: float) -> float:
        """Spool torque from the spring [N·m]: k r_d^2 theta when taut, 0 when slack."""
        return self.torsional_stiffness_nm_per_rad * theta_rad if theta_rad > 0.0 else 0.0

    def energy(self, theta_rad: float) -> float:
        """Stored energy 1/2 k x^2 [J]."""
        x = self.extension_m(theta_rad)
        return 0.5 * self.stiffness_n_per_m * x * x

