"""The §6 benchtop prototype as a model: handle axle, derailleur, differential, strap and spring.

Model (every assumption here is also in docs/paper-notes.md, "Rig model")
------------------------------------------------------------------------
* One degree of freedom: the axle angle theta_w.  The spring coordinate (the spool angle that
  winds the strap) follows it through the engaged gear,
  d(theta_s) = spring_rate(gear) * d(theta_w) (:mod:`rbla_ros.model.drivetrain`).
* Inertia: one lumped ``inertia_kg_m2`` at the axle (handle, axle, gear pair, countershafts and
  side gears).  It is an estimate, not a measurement, and is configurable.  The carrier and spool
  turn at most (R_A - R_B)/2 = 1/16 of the axle speed on the rig, so their reflected inertia is
  below 1/256 of their own and is neglected; the effective inertia is then the same in every
  gear.
* Drag: Coulomb friction of ``drag_torque_nm`` (0.73 N·m measured in §6) opposing axle motion
  in every gear; at rest it holds up to that torque (static friction).
* Spring: :class:`~.springs.StrapSpring` (slack below zero, rigid stop when the strap is
  fully wound).  At the stop the axle locks: its speed drops to zero and the kinetic energy that
  had is counted as lost (``impact_loss_j``); each such event increments ``limit_events``.
* Shifts: a derailleur moves the chain only while the chain runs.  A requested gear engages once
  the axle has turned through ``shift_travel_rad`` *and* ``shift_time_s`` has passed since the
  request (the actuator's own travel).  Until then the old sprocket carries the chain and its
  ratio applies; the new ratio applies from the completing step on.  A request made while the
  axle stands still therefore waits for motion.  A new request during a shift restarts it.
* Mechanism faults (set by :mod:`rbla_ros.faults.plant`): ``strap_broken`` makes the spring
  torque zero at once and for good (its energy is counted in ``fault_loss_j``, and with no
  strap there is no stop either); ``extra_drag_nm`` adds to the Coulomb drag; ``jammed`` stops
  the axle dead (its kinetic energy is counted in ``fault_loss_j``) and holds it, whatever the
  operator does.
* Driving the axle, two ways (:class:`Drive`):
    - SPEED: the operator prescribes the handle speed (reached at most at
      ``operator_max_accel_rad_s2``) and the model reports the torque the operator must apply.
      This is the paper's Fig. 10 test.
    - TORQUE: the operator prescribes a handle torque (0 = let go) and the axle accelerates
      under it, the spring and drag, integrated with fourth-order Runge-Kutta.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math

from rbla_ros.errors import check_number, ProfileError
from rbla_ros.model.drivetrain import Derailleur, Transmission
from rbla_ros.model.springs import StrapSpring

#: Axle speeds below this are "at rest" for static friction [rad/s].
REST_SPEED_RAD_S = 1e-9


class Drive(enum.Enum):
    """How the operator drives the handle."""

    SPEED = 'speed'
    TORQUE = 'torque'


@dataclass(frozen=True)
class RigConfig:
    """Physical parameters of the benchtop rig (defaults: the §6 prototype).

    Attributes:
        transmission: the gear train.
        spring: the strap-and-extension-spring store.
        drag_torque_nm: baseline mechanism drag at the axle [N·m].
        inertia_kg_m2: lumped axle inertia [kg·m^2] (estimate, see module docstring).
        shift_travel_rad: axle rotation a shift needs [rad].
        shift_time_s: minimum time a shift takes [s].
        operator_max_accel_rad_s2: how fast the operator reaches a prescribed speed [rad/s^2].

    """

    transmission: Transmission
    spring: StrapSpring
    drag_torque_nm: float = 0.73
    inertia_kg_m2: float = 0.15
    shift_travel_rad: float = math.pi
    shift_time_s: float = 0.02
    operator_max_accel_rad_s2: float = 40.0

    def __post_init__(self) -> None:
        """Reject non-physical values.

        Raises:
            ConfigError: naming the parameter.

        """
        check_number('drag_torque_nm', self.drag_torque_nm, minimum=0.0, strict=False)
        check_number('inertia_kg_m2', self.inertia_kg_m2, minimum=0.0)
        check_number('shift_travel_rad', self.shift_travel_rad, minimum=0.0, strict=False)
        check_number('shift_time_s', self.shift_time_s, minimum=0.0, strict=False)
        check_number('operator_max_accel_rad_s2', self.operator_max_accel_rad_s2, minimum=0.0)


class RigModel:
    """State and stepping of the benchtop rig.  See the module docstring for the physics."""

    def __init__(self, config: RigConfig, *, initial_gear: int | None = None) -> None:
        self.config = config
        trans = config.transmission
        gear = trans.idle_gear if initial_gear is None else initial_gear
        self.derailleur = Derailleur(gear, gear_count=trans.gear_count,
                                     travel_rad=config.shift_travel_rad,
                                     time_s=config.shift_time_s)
        self._rates = trans.spring_rates
        self._k = config.spring.torsional_stiffness_nm_per_rad
        self._limit = config.spring.wound_limit_rad
        self.time_s = 0.0
        self.axle_angle_rad = 0.0
        self.axle_speed_rad_s = 0.0
        self.spring_angle_rad = 0.0
        self.handle_torque_nm = 0.0
        self.drag_torque_applied_nm = 0.0
        self.limit_events = 0
        self.drag_work_j = 0.0
        self.impact_loss_j = 0.0
        self.strap_broken = False
        self.extra_drag_nm = 0.0
        self.jammed = False
        self.fault_loss_j = 0.0

    # -- inputs ---------------------------------------------------------------------------

    def request_gear(self, gear: int) -> None:
        """Command the derailleur.

        Raises:
            ConfigError: ``gear`` is not an index into the sprocket list.

        """
        self.derailleur.request(gear)

    # -- outputs --------------------------------------------------------------------------

    @property
    def engaged_gear(self) -> int:
        """The gear the chain is on."""
        return self.derailleur.engaged

    @property
    def spring_rate(self) -> float:
        """d(theta_s)/d(theta_w) in the engaged gear."""
        return self._rates[self.derailleur.engaged]

    @property
    def spring_speed_rad_s(self) -> float:
        """Spool angular speed in the winding direction [rad/s]."""
        return self.spring_rate * self.axle_speed_rad_s

    @property
    def spring_torque_nm(self) -> float:
        """Spring torque about the spool [N·m]."""
        return self._spring_torque(self.spring_angle_rad)

    @property
    def spring_energy_j(self) -> float:
        """Energy in the spring, 1/2 k x^2 [J] (none once the strap has snapped)."""
        return 0.0 if self.strap_broken else self.config.spring.energy(self.spring_angle_rad)

    @property
    def axle_torque_nm(self) -> float:
        """Torque the RBLA, drag included, puts on the axle [N·m] (the joint effort)."""
        return -self.spring_rate * self.spring_torque_nm + self.drag_torque_applied_nm

    @property
    def kinetic_energy_j(self) -> float:
        """1/2 J omega^2 of the axle [J]."""
        return 0.5 * self.config.inertia_kg_m2 * self.axle_speed_rad_s ** 2

    # -- stepping -------------------------------------------------------------------------

    def break_strap(self) -> None:
        """The strap snaps: the spring's torque and energy are gone at once, for good."""
        if not self.strap_broken:
            self.fault_loss_j += self.spring_energy_j
            self.strap_broken = True

    def advance(self, dt: float, drive: Drive, value: float) -> None:
        """Advance ``dt`` seconds with the operator applying ``value`` as ``drive``.

        ``value`` is the target handle speed [rad/s] for SPEED and the handle torque [N·m] for
        TORQUE.
        """
        if self.jammed:
            self._hold_jammed(dt, drive, value)
            return
        g = self._rates[self.derailleur.engaged]
        omega0 = self.axle_speed_rad_s
        theta_s0 = self.spring_angle_rad
        drag_nm = self.config.drag_torque_nm + self.extra_drag_nm
        if drive is Drive.SPEED:
            dv = min(max(value - omega0, -self.config.operator_max_accel_rad_s2 * dt),
                     self.config.operator_max_accel_rad_s2 * dt)
            omega1 = omega0 + dv
            d_theta = 0.5 * (omega0 + omega1) * dt
        else:
            d_theta, omega1 = self._torque_step(dt, g, value, omega0, theta_s0)
        theta_s1 = theta_s0 + g * d_theta
        if theta_s1 > self._limit and g * d_theta > 0.0 and not self.strap_broken:
            # Rigid stop: the strap is fully wound and the axle locks.
            d_theta = (self._limit - theta_s0) / g
            theta_s1 = self._limit
            self.impact_loss_j += 0.5 * self.config.inertia_kg_m2 * omega1 * omega1
            omega1 = 0.0
            self.limit_events += 1
        spring_axle = -g * self._spring_torque(theta_s1)
        if abs(omega1) > REST_SPEED_RAD_S:
            drag = -math.copysign(drag_nm, omega1)
        else:
            # Static friction takes up to the drag torque of whatever else acts.
            other = spring_axle + (value if drive is Drive.TORQUE else 0.0)
            drag = -min(max(other, -drag_nm), drag_nm)
        if drive is Drive.SPEED:
            alpha = (omega1 - omega0) / dt
            self.handle_torque_nm = self.config.inertia_kg_m2 * alpha - spring_axle - drag
        else:
            self.handle_torque_nm = value
        if abs(omega0) > REST_SPEED_RAD_S or abs(omega1) > REST_SPEED_RAD_S:
            self.drag_work_j += drag_nm * abs(d_theta)
        self.drag_torque_applied_nm = drag
        self.axle_angle_rad += d_theta
        self.axle_speed_rad_s = omega1
        self.spring_angle_rad = theta_s1
        self.time_s += dt
        self.derailleur.advance(dt, d_theta)

    def _hold_jammed(self, dt: float, drive: Drive, value: float) -> None:
        """The axle is stopped dead: it keeps its angle, and the jam takes every torque."""
        self.fault_loss_j += self.kinetic_energy_j
        self.axle_speed_rad_s = 0.0
        spring_axle = -self._rates[self.derailleur.engaged] * self.spring_torque_nm
        self.handle_torque_nm = value if drive is Drive.TORQUE else -spring_axle
        self.drag_torque_applied_nm = 0.0
        self.time_s += dt
        self.derailleur.advance(dt, 0.0)

    def _torque_step(self, dt: float, g: float, torque: float, omega0: float,
                     theta_s0: float) -> tuple[float, float]:
        drag_max = self.config.drag_torque_nm + self.extra_drag_nm
        inertia = self.config.inertia_kg_m2
        if abs(omega0) <= REST_SPEED_RAD_S:
            driving = torque - g * self._spring_torque(theta_s0)
            if abs(driving) <= drag_max:
                return 0.0, 0.0
            drag = -math.copysign(drag_max, driving)
        else:
            drag = -math.copysign(drag_max, omega0)

        def accel(d_theta: float, omega: float) -> float:
            del omega  # the forces do not depend on speed within a step
            return (torque - g * self._spring_torque(theta_s0 + g * d_theta) + drag) / inertia

        k1x, k1v = omega0, accel(0.0, omega0)
        k2x = omega0 + 0.5 * dt * k1v
        k2v = accel(0.5 * dt * k1x, k2x)
        k3x = omega0 + 0.5 * dt * k2v
        k3v = accel(0.5 * dt * k2x, k3x)
        k4x = omega0 + dt * k3v
        k4v = accel(dt * k3x, k4x)
        d_theta = dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
        omega1 = omega0 + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        if omega0 != 0.0 and omega1 * omega0 < 0.0:
            # Friction stops the axle inside the step; it does not drive it backwards.
            omega1 = 0.0
        return d_theta, omega1

    def _spring_torque(self, theta: float) -> float:
        return self._k * theta if theta > 0.0 and not self.strap_broken else 0.0



# --- The scripted operator ----------------------------------------------------------------


@dataclass(frozen=True)
class OperatorPhase:
    """One phase of the scripted operator.

    Attributes:
        name: label shown in logs and diagnostics.
        drive: SPEED or TORQUE.
        value: handle speed [rad/s] or handle torque [N·m].
        demand: requested axle acceleration [rad/s^2]; < 0 asks to brake, > 0 to launch.
        duration_s: length of the phase [s].

    """

    name: str
    drive: Drive
    value: float
    demand: float
    duration_s: float


#: What the operator does once a non-looping profile has ended: lets go and asks for nothing.
RELEASED = OperatorPhase('released', Drive.TORQUE, 0.0, 0.0, math.inf)


@dataclass(frozen=True)
class OperatorProfile:
    """A sequence of operator phases, optionally repeated."""

    phases: tuple[OperatorPhase, ...]
    loop: bool = False

    @classmethod
    def from_lists(cls, *, names: list[str], drives: list[str], values: list[float],
                   demands: list[float], durations: list[float],
                   loop: bool = False) -> OperatorProfile:
        """Build a profile from the parallel lists that ROS parameters can carry.

        Raises:
            ProfileError: naming the ``profile.*`` parameter that is wrong.

        """
        count = len(names)
        for key, items in (('profile.drive', drives), ('profile.value', values),
                           ('profile.demand', demands), ('profile.duration_s', durations)):
            if len(items) != count:
                raise ProfileError(key, f'has {len(items)} entries but profile.phase_names '
                                   f'has {count}')
        if count == 0:
            raise ProfileError('profile.phase_names', 'the profile needs at least one phase')
        phases = []
        for i in range(count):
            try:
                drive = Drive(drives[i])
            except ValueError as err:
                raise ProfileError('profile.drive', f'entry {i} is {drives[i]!r}; use '
                                   "'speed' or 'torque'") from err
            for key, value in (('profile.value', values[i]), ('profile.demand', demands[i])):
                if not math.isfinite(value):
                    raise ProfileError(key, f'entry {i} is {value}, not a finite number')
            if not (math.isfinite(durations[i]) and durations[i] > 0.0):
                raise ProfileError('profile.duration_s', f'entry {i} is {durations[i]}; '
                                   'durations must be finite and > 0')
            phases.append(OperatorPhase(names[i], drive, values[i], demands[i], durations[i]))
        return cls(tuple(phases), loop)

    @property
    def duration_s(self) -> float:
        """One pass through the phases [s]."""
        return sum(p.duration_s for p in self.phases)

    def phase_at(self, t_s: float) -> tuple[int, OperatorPhase]:
        """The phase index and phase in force at ``t_s``; past the end, ``RELEASED``."""
        total = self.duration_s
        if self.loop:
            t_s = math.fmod(t_s, total)
        elapsed = 0.0
        for i, phase in enumerate(self.phases):
            elapsed += phase.duration_s
            if t_s < elapsed:
                return i, phase
        return len(self.phases), RELEASED



class OperatedRig(RigModel):
    """The rig driven by its scripted operator: a :class:`~rbla_ros.model.plant.Plant`.

    It is the rig model itself, plus the operator: each :meth:`step` reads the profile's phase
    at the model time and drives the axle as that phase says.
    """

    #: A rig session never finishes by itself; past the profile the operator lets go.
    finished = False

    def __init__(self, config: RigConfig, profile: OperatorProfile) -> None:
        super().__init__(config)
        self.profile = profile
        self.demand = 0.0
        self.phase = profile.phases[0].name

    def energy_accounts(self) -> None:
        """The rig has no energy topic: its accounts come from joint_states offline."""
        return None

    def step(self, dt: float) -> None:
        """Advance the operator profile and the rig by ``dt``."""
        _, phase = self.profile.phase_at(self.time_s)
        self.phase = phase.name
        self.demand = phase.demand
        self.advance(dt, phase.drive, phase.value)
