"""The sedan fitted with the RBLA, following a drive cycle (the paper's §5 case, stepped finely).

Model (also in docs/paper-notes.md, "Vehicle model")
----------------------------------------------------
* Driver: the vehicle follows the cycle's speed exactly, as the paper assumes; between the 1 Hz
  samples the speed is linear, so each step's distance and mean acceleration are exact.
* Forces at the tyres (Eq. 1 with Eq. 5): the motion needs
  F_req = (m_c + J/r_w^2) a + 1/2 C_D S rho_a v^2 + m_c g sin(psi).  The spring supplies
  F_s = -spring_rate * k_theta theta_s / r_w (negative while it brakes); the engine supplies
  F_req - F_s when that is positive, the brakes take it when it is negative.
* Spring: a linear torsion spring, k_theta from Eq. (16).  theta_s follows the axle through the
  engaged gear.  ``spring_angle_limit_rad`` (theta_smax) is a hard limit: a step that would pass
  it is clamped there and counted in ``limit_events`` (the controller must never let it happen).
* J: the effective inertia of Eq. (32) with each part reflected by kinetic energy (see
  :func:`rbla_ros.model.design.effective_inertia_kinetic`), so it depends on the engaged gear.
* Energy account, exact for a linear spring (trapezoid of a linear torque): spring energy
  absorbed in RB and delivered in LA, engine and brake work, and the positive kinetic energy of
  Eq. (19) accumulated as the cycle is driven.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from rbla_ros.errors import check_number, ConfigError
from rbla_ros.model.cycle import DriveCycle
from rbla_ros.model.design import GRAVITY
from rbla_ros.model.drivetrain import Derailleur, Transmission
from rbla_ros.model.springs import TorsionSpring


@dataclass(frozen=True)
class VehicleConfig:
    """The sedan and its RBLA.

    Attributes:
        transmission: gears [R_BL, R_A, R_BB] with ``wind_direction = +1`` (paper §3).
        spring: the torsion spring; ``max_angle_rad`` is theta_smax.
        mass_kg: m_c [kg].
        wheel_radius_m: r_w [m].
        inertia_by_gear: J at the axle in each gear [kg·m^2].
        cycle: the speed trace to follow (None where only the spring's reach is wanted, as
            in the controller).
        drag_area_cd: C_D * S [m^2] (0: no aerodynamic drag, the paper's assumption).
        air_density: rho_a [kg/m^3].
        grade_rad: psi [rad] (0: flat, the paper's assumption).
        shift_travel_rad: axle rotation a ratio change needs [rad].
        shift_time_s: minimum time a ratio change takes [s].

    """

    transmission: Transmission
    spring: TorsionSpring
    mass_kg: float
    wheel_radius_m: float
    inertia_by_gear: tuple[float, ...]
    cycle: DriveCycle | None = None
    drag_area_cd: float = 0.0
    air_density: float = 1.225
    grade_rad: float = 0.0
    shift_travel_rad: float = 0.0
    shift_time_s: float = 0.05

    def __post_init__(self) -> None:
        """Reject non-physical values.

        Raises:
            ConfigError: naming the parameter.

        """
        check_number('vehicle_mass_kg', self.mass_kg, minimum=0.0)
        check_number('wheel_radius_m', self.wheel_radius_m, minimum=0.0)
        check_number('drag_area_cd', self.drag_area_cd, minimum=0.0, strict=False)
        check_number('air_density', self.air_density, minimum=0.0)
        check_number('grade_rad', abs(self.grade_rad), minimum=0.0, strict=False)
        for j in self.inertia_by_gear:
            check_number('wheel_inertia_kg_m2', j, minimum=0.0, strict=False)

    def spring_acceleration(self, gear: int, theta_s: float) -> float:
        """|vehicle acceleration| the spring alone gives in ``gear`` at ``theta_s`` [m/s^2].

        This is Eqs. (23)/(26): |R_s (R_A - R_B) r_w k theta_s / (2 (J + m_c r_w^2))|.
        """
        rate = abs(self.transmission.spring_rate(gear))
        r = self.wheel_radius_m
        torque = abs(self.spring.torque(theta_s))
        return rate * torque * r / (self.inertia_by_gear[gear] + self.mass_kg * r * r)


class VehicleModel:
    """State and stepping of the sedan; see the module docstring."""

    def __init__(self, config: VehicleConfig) -> None:
        if config.cycle is None:
            raise ConfigError('cycle_file', 'the vehicle model needs a drive cycle')
        self.config = config
        self.cycle: DriveCycle = config.cycle
        trans = config.transmission
        self.derailleur = Derailleur(trans.idle_gear, gear_count=trans.gear_count,
                                     travel_rad=config.shift_travel_rad,
                                     time_s=config.shift_time_s)
        self._rates = trans.spring_rates
        self._k = config.spring.stiffness_nm_per_rad
        self._limit = config.spring.max_angle_rad
        self.steps = 0
        self.time_s = float(self.cycle.t_s[0])
        self.position_m = 0.0
        self.speed_m_s = float(self.cycle.v_m_s[0])
        self.spring_angle_rad = 0.0
        self.demand = self.cycle.acceleration(0)
        self.limit_events = 0
        self.spring_absorbed_j = 0.0
        self.spring_delivered_j = 0.0
        self.engine_j = 0.0
        self.brake_j = 0.0
        self.cycle_positive_ke_j = 0.0
        self._t_start = self.time_s
        # Plain floats and a forward-only segment pointer: the hot path touches no numpy.
        self._ts: list[float] = self.cycle.t_s.tolist()
        self._vs: list[float] = self.cycle.v_m_s.tolist()
        self._accels = [self.cycle.acceleration(i) for i in range(len(self._ts) - 1)]
        self._seg = 0

    # -- the Plant interface ----------------------------------------------------------------

    @property
    def finished(self) -> bool:
        """True once the whole cycle has been driven."""
        return self.time_s >= self._ts[-1] - 1e-9

    @property
    def phase(self) -> str:
        """A label for diagnostics."""
        return 'done' if self.finished else 'driving'

    def request_gear(self, gear: int) -> None:
        """Command the variable transmission.

        Raises:
            ConfigError: ``gear`` is not a gear index.

        """
        self.derailleur.request(gear)

    @property
    def engaged_gear(self) -> int:
        """The engaged ratio's index."""
        return self.derailleur.engaged

    @property
    def axle_angle_rad(self) -> float:
        """theta_w = x_c / r_w [rad]."""
        return self.position_m / self.config.wheel_radius_m

    @property
    def axle_speed_rad_s(self) -> float:
        """Axle speed [rad/s]."""
        return self.speed_m_s / self.config.wheel_radius_m

    @property
    def spring_speed_rad_s(self) -> float:
        """d(theta_s)/dt [rad/s]."""
        return self._rates[self.derailleur.engaged] * self.axle_speed_rad_s

    @property
    def spring_torque_nm(self) -> float:
        """k_theta theta_s [N·m]."""
        return self._k * self.spring_angle_rad

    @property
    def axle_torque_nm(self) -> float:
        """Torque of the RBLA on the axle, Eq. (4)'s spring term [N·m]."""
        return -self._rates[self.derailleur.engaged] * self.spring_torque_nm

    @property
    def handle_torque_nm(self) -> float:
        """The vehicle has no handle: 0."""
        return 0.0

    @property
    def spring_energy_j(self) -> float:
        """1/2 k theta_s^2 [J]."""
        return self.config.spring.energy(self.spring_angle_rad)

    def step(self, dt: float) -> None:
        """Drive ``dt`` seconds of the cycle."""
        cfg = self.config
        ts, vs, accels = self._ts, self._vs, self._accels
        last = len(ts) - 2
        t0 = self.time_s
        t1 = self._t_start + (self.steps + 1) * dt
        v0 = self.speed_m_s
        i = self._seg
        while i < last and t0 >= ts[i + 1] - 1e-12:
            i += 1
        self._seg = i
        self.demand = accels[i]
        boundary = ts[i + 1]
        if t1 >= ts[-1]:
            v1 = vs[-1]
            dx = 0.5 * (v0 + v1) * dt
        elif t1 > boundary + 1e-12:
            # The step straddles a sample: integrate the two linear pieces separately.
            vb = vs[i + 1]
            v1 = vb + accels[i + 1] * (t1 - boundary)
            dx = 0.5 * (v0 + vb) * (boundary - t0) + 0.5 * (vb + v1) * (t1 - boundary)
        else:
            v1 = vs[i] + accels[i] * (t1 - ts[i])
            dx = 0.5 * (v0 + v1) * dt
        accel = (v1 - v0) / dt
        gear = self.derailleur.engaged
        g = self._rates[gear]
        r = cfg.wheel_radius_m
        theta0 = self.spring_angle_rad
        theta1 = theta0 + g * dx / r
        if theta1 > self._limit:
            theta1 = self._limit
            self.limit_events += 1
        work_on_spring = 0.5 * self._k * (theta1 * theta1 - theta0 * theta0)
        if work_on_spring >= 0.0:
            self.spring_absorbed_j += work_on_spring
        else:
            self.spring_delivered_j -= work_on_spring
        v_mid = 0.5 * (v0 + v1)
        f_req = ((cfg.mass_kg + cfg.inertia_by_gear[gear] / (r * r)) * accel
                 + 0.5 * cfg.drag_area_cd * cfg.air_density * v_mid * abs(v_mid)
                 + cfg.mass_kg * GRAVITY * math.sin(cfg.grade_rad))
        f_spring = -work_on_spring / dx if dx > 0.0 else 0.0
        remainder = f_req - f_spring
        if remainder >= 0.0:
            self.engine_j += remainder * dx
        else:
            self.brake_j -= remainder * dx
        if accel > 0.0:
            self.cycle_positive_ke_j += 0.5 * cfg.mass_kg * (v1 * v1 - v0 * v0)
        self.steps += 1
        self.time_s = t1  # counted from the start, not summed: no drift
        self.position_m += dx
        self.speed_m_s = v1
        self.spring_angle_rad = theta1
        self.derailleur.advance(dt, dx / r)

    def energy_accounts(self) -> tuple[float, float, float, float, float, float]:
        """(spring absorbed, spring delivered, engine, brake, Eq. 19 so far, stored) [J]."""
        return (self.spring_absorbed_j, self.spring_delivered_j, self.engine_j, self.brake_j,
                self.cycle_positive_ke_j, self.spring_energy_j)


#: Labels of :meth:`VehicleModel.energy_accounts`, in order (also the energy topic's layout).
ACCOUNT_LABELS = ('spring_absorbed_j', 'spring_delivered_j', 'engine_j', 'brake_j',
                  'cycle_positive_ke_j', 'spring_stored_j')
