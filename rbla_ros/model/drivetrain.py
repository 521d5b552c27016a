"""Ratio kinematics of the RBLA: fixed drive R_A, variable drive R_B, differential, spring ratio.

Sign convention (one definition, used everywhere)
--------------------------------------------------
The differential carrier turns by theta_D = (theta_A - theta_B) / 2 with theta_A = R_A theta_w and
theta_B = R_B theta_w (the paper's §3, with the counter-rotation of countershaft A folded into
the difference).  The spring coordinate theta_s is R_s * theta_D, measured in the direction
that *winds* (charges) the spring.  Which direction of carrier rotation winds the spring is a
property of how the spring is attached, so it is configuration, not code:

* ``wind_direction = +1``: the spring winds when R_B > R_A.  This is the paper's §3 convention
  (R_BB > R_A brakes, R_BL < R_A launches), and Eq. (3) in the form
  d(theta_s)/d(theta_w) = R_s (R_B - R_A) / 2.
* ``wind_direction = -1``: the spring winds when R_B < R_A.  This is the §6 benchtop prototype,
  whose strap is wound on the spool the other way: it brakes in the 14-tooth sprocket
  (R_BB = 0.875 < R_A = 1.0) and launches in the 18-tooth one (R_BL = 1.125).

So, for every gear, ``spring_rate(gear) = wind_direction * R_s * (R_B - R_A) / 2`` is the spring
angle gained per radian of forward axle rotation: positive in the brake gear, zero in idle and
negative in the launch gear.  By virtual work the spring torque tau_s puts
``-spring_rate * tau_s`` on the axle, which is Eq. (4)'s ``R_s (R_A - R_B) k theta_s / 2`` term.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum

from rbla_ros.errors import check_number, ConfigError

#: Two ratios closer than this are the same sprocket (the idle gear must equal R_A).
RATIO_TOLERANCE = 1e-9


class Mode(enum.Enum):
    """The three operating modes of §2."""

    BRAKE = 'brake'
    IDLE = 'idle'
    LAUNCH = 'launch'


@dataclass(frozen=True)
class Transmission:
    """The gear train between axle and spring.

    Attributes:
        ratio_a: R_A, the fixed countershaft-A ratio [-].
        sprocket_ratios: R_B of each selectable gear, indexed by the gear number [-].
        spring_ratio: R_s = theta_s / theta_D [-]; 1.0 on the rig, whose spool sits on the carrier.
        wind_direction: +1 or -1, see the module docstring.
        brake_gear: index of the gear used for regenerative braking (RB).
        idle_gear: index of the gear whose ratio equals R_A.
        launch_gear: index of the gear used for launch assist (LA).

    """

    ratio_a: float
    sprocket_ratios: tuple[float, ...]
    spring_ratio: float
    wind_direction: int
    brake_gear: int
    idle_gear: int
    launch_gear: int

    def __post_init__(self) -> None:
        """Check the ratios and the gear roles against each other.

        Raises:
            ConfigError: naming the first parameter that is wrong.

        """
        check_number('ratio_a', self.ratio_a, minimum=0.0)
        check_number('spring_ratio', self.spring_ratio, minimum=0.0)
        if self.wind_direction not in (-1, 1):
            raise ConfigError('wind_direction', f'must be +1 or -1, got {self.wind_direction}')
        if not self.sprocket_ratios:
            raise ConfigError('sprocket_ratios', 'must list at least the idle gear')
        if len(self.sprocket_ratios) > 255:
            raise ConfigError('sprocket_ratios', 'more than 255 gears do not fit a UInt8 index')
        for ratio in self.sprocket_ratios:
            check_number('sprocket_ratios', ratio, minimum=0.0)
        if not any(abs(r - self.ratio_a) <= RATIO_TOLERANCE for r in self.sprocket_ratios):
            raise ConfigError(
                'sprocket_ratios',
                f'{list(self.sprocket_ratios)} does not contain R_A = {self.ratio_a}, '
                'so no gear can hold the spring (idle)')
        for name in ('brake_gear', 'idle_gear', 'launch_gear'):
            index = getattr(self, name)
            if not 0 <= index < len(self.sprocket_ratios):
                raise ConfigError(
                    name, f'{index} is not an index into sprocket_ratios '
                    f'(0..{len(self.sprocket_ratios) - 1})')
        if abs(self.sprocket_ratios[self.idle_gear] - self.ratio_a) > RATIO_TOLERANCE:
            raise ConfigError(
                'idle_gear', f'gear {self.idle_gear} has R_B = '
                f'{self.sprocket_ratios[self.idle_gear]}, not R_A = {self.ratio_a}')
        if self.spring_rate(self.brake_gear) <= 0.0:
            raise ConfigError(
                'brake_gear', f'gear {self.brake_gear} (R_B = '
                f'{self.sprocket_ratios[self.brake_gear]}) unwinds the spring with '
                f'wind_direction = {self.wind_direction} and R_A = {self.ratio_a}; '
                'braking needs R_B > R_A for +1 and R_B < R_A for -1')
        if self.spring_rate(self.launch_gear) >= 0.0:
            raise ConfigError(
                'launch_gear', f'gear {self.launch_gear} (R_B = '
                f'{self.sprocket_ratios[self.launch_gear]}) winds the spring with '
                f'wind_direction = {self.wind_direction} and R_A = {self.ratio_a}; '
                'launching needs R_B < R_A for +1 and R_B > R_A for -1')

    @property
    def spring_rates(self) -> tuple[float, ...]:
        """The spring rate of every gear, by gear index."""
        return tuple(self.spring_rate(g) for g in range(self.gear_count))

    @property
    def gear_count(self) -> int:
        """Number of selectable gears."""
        return len(self.sprocket_ratios)

    def ratio(self, gear: int) -> float:
        """R_B of ``gear``."""
        return self.sprocket_ratios[gear]

    def spring_rate(self, gear: int) -> float:
        """Spring angle gained per radian of forward axle rotation in ``gear`` [rad/rad]."""
        return self.wind_direction * self.spring_ratio * (self.sprocket_ratios[gear]
                                                          - self.ratio_a) / 2.0

    def gear_for(self, mode: Mode) -> int:
        """The gear index that realises ``mode``."""
        if mode is Mode.BRAKE:
            return self.brake_gear
        if mode is Mode.LAUNCH:
            return self.launch_gear
        return self.idle_gear

    def mode_of(self, gear: int) -> Mode:
        """The mode a gear puts the RBLA in, judged from its spring rate."""
        rate = self.spring_rate(gear)
        if rate > 0.0:
            return Mode.BRAKE
        if rate < 0.0:
            return Mode.LAUNCH
        return Mode.IDLE


def check_gear(gear: int, count: int) -> None:
    """Refuse a gear index outside 0..count-1.

    Raises:
        ConfigError: naming ``gear``.

    """
    if not 0 <= gear < count:
        raise ConfigError('gear', f'{gear} is not a gear index (0..{count - 1})')


class Derailleur:
    """The shift state machine of a chain drive (the rig's derailleur, the sedan's R_B).

    A requested gear engages once the chain has run ``travel_rad`` of axle rotation *and*
    ``time_s`` has passed since the request; until then the old gear carries the chain.  A new
    request during a shift restarts it.

    Fault hooks (:mod:`rbla_ros.faults.plant` sets them): ``ignore_requests`` drops requests
    (the derailleur does not engage), ``hold`` keeps a shift from ever completing (it reports
    shifting for ever), and ``extra_time_s`` adds to the time a shift takes (late engagement).
    """

    __slots__ = ('engaged', 'target', 'gear_count', '_travel_needed', '_time_needed', '_travel',
                 '_elapsed', 'ignore_requests', 'hold', 'extra_time_s')

    def __init__(self, engaged: int, *, gear_count: int, travel_rad: float,
                 time_s: float) -> None:
        check_gear(engaged, gear_count)
        self.gear_count = gear_count
        self.engaged = engaged
        self.target = engaged
        self._travel_needed = travel_rad
        self._time_needed = time_s
        self._travel = 0.0
        self._elapsed = 0.0
        self.ignore_requests = False
        self.hold = False
        self.extra_time_s = 0.0

    @property
    def shifting(self) -> bool:
        """True while a requested gear has not engaged yet."""
        return self.target != self.engaged

    def request(self, gear: int) -> None:
        """Ask for ``gear``; a repeated request for the current target changes nothing.

        Raises:
            ConfigError: ``gear`` is not an index into the gears.

        """
        check_gear(gear, self.gear_count)
        if gear == self.target or self.ignore_requests:
            return
        self.target = gear
        self._travel = 0.0
        self._elapsed = 0.0

    def advance(self, dt: float, axle_delta_rad: float) -> bool:
        """Let ``dt`` pass with the axle turning ``axle_delta_rad``; True if a gear engaged."""
        if self.target == self.engaged:
            return False
        self._travel += abs(axle_delta_rad)
        self._elapsed += dt
        if self.hold:
            return False
        if (self._travel >= self._travel_needed
                and self._elapsed >= self._time_needed + self.extra_time_s):
            self.engaged = self.target
            return True
        return False

    def slip(self, gear: int) -> None:
        """The chain jumps onto ``gear`` by itself; the derailleur then shifts back to target."""
        check_gear(gear, self.gear_count)
        self.engaged = gear
        self._travel = 0.0
        self._elapsed = 0.0
