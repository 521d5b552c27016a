"""The RB / idle / LA mode policy of §5, shared by the controller node and offline evaluations.

Rules, in priority order (the first that applies wins):

1. Interlocks (take effect at once, regardless of dwell):
   no sensor sample yet, a non-finite input, a fault the supervision detected
   (``PolicyInput.fault``, :mod:`rbla_ros.control.supervision`), a sample ``stale_timeout_s``
   old or older, or a controller that ran late (``PolicyInput.overrun``: a sample waited in its
   queue for longer than ``stale_timeout_s``) -> IDLE.  Once one has fired (any but "no sample
   yet"), the RBLA stays in IDLE until none has fired for ``recovery_s``: a stream that comes
   and goes (a babbling node on the bus) must not shift the derailleur with every sample that
   gets through.
2. Spring limits (at once): in BRAKE, a spring angle at or above
   ``spring_angle_max_rad - charge_lookahead_rad - charge_lookahead_s * |axle speed|`` -> IDLE
   ("full"); in LAUNCH, one at or below ``spring_angle_empty_rad + discharge_lookahead_rad +
   discharge_lookahead_s * |axle speed|`` -> IDLE ("empty").  The look-aheads are the spring angle
   still gained or lost while the shift to idle completes (its chain travel, and its duration at
   the current speed), so the spring never passes the configured limit.  Once full (empty), the
   spring must come back by ``refill_hysteresis_rad`` (``empty_hysteresis_rad``) before the mode is
   offered again.
   Demand matching (at once, when the caller supplies the spring's available acceleration): a
   spring that would brake or launch harder than the demand -> IDLE, the paper's "shifted
   towards idle mode before the interval is complete"; the brakes or the engine then do the
   rest, and the mode is offered again once the demand exceeds what the spring gives.
   A mode that ends this way goes straight to the opposite mode if the demand already asks
   for it (a full spring with a launch demanded launches at once; §5 steps the same way), and
   to IDLE otherwise.
3. Demand (respects a minimum dwell ``min_dwell_s`` in the current mode):
   demand below ``-demand_enter`` with the axle turning forward at ``min_brake_speed_rad_s`` or
   more -> BRAKE, kept while demand stays below ``-demand_exit``; demand above ``demand_enter``
   -> LAUNCH, kept while it stays above ``demand_exit``; otherwise IDLE.

Time is integer nanoseconds from whatever clock the caller runs on (ROS time, sim time, or the
index of an offline step), so ``use_sim_time`` works unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math

from rbla_ros.errors import check_number, ConfigError
from rbla_ros.model.drivetrain import Mode


@dataclass(frozen=True)
class PolicyConfig:
    """Thresholds of the policy; see the module docstring for how each is used.

    Attributes:
        spring_angle_max_rad: the charge limit [rad].
        spring_angle_empty_rad: at or below this the spring is empty [rad].
        charge_lookahead_rad: spring angle still gained after idle is commanded [rad].
        discharge_lookahead_rad: spring angle still lost after idle is commanded [rad].
        charge_lookahead_s: further spring angle per unit axle speed [rad per rad/s].
        discharge_lookahead_s: the same for launching [rad per rad/s].
        refill_hysteresis_rad: how far below full before charging resumes [rad].
        empty_hysteresis_rad: how far above empty before launching resumes [rad].
        demand_enter: |demand| that starts RB or LA [demand units].
        demand_exit: |demand| below which RB or LA ends [demand units].
        min_dwell_s: shortest stay in a mode for demand-driven changes [s].
        min_brake_speed_rad_s: slowest forward axle speed at which RB is used [rad/s].
        stale_timeout_s: oldest sensor sample that is still acted on [s].
        recovery_s: interlock-free time needed before leaving IDLE after an interlock [s].

    """

    spring_angle_max_rad: float
    spring_angle_empty_rad: float = 0.0
    charge_lookahead_rad: float = 0.0
    discharge_lookahead_rad: float = 0.0
    charge_lookahead_s: float = 0.0
    discharge_lookahead_s: float = 0.0
    refill_hysteresis_rad: float = 0.2
    empty_hysteresis_rad: float = 0.1
    demand_enter: float = 0.5
    demand_exit: float = 0.2
    min_dwell_s: float = 0.1
    min_brake_speed_rad_s: float = 0.5
    stale_timeout_s: float = 0.015
    recovery_s: float = 0.0

    def __post_init__(self) -> None:
        """Check each threshold and the ones that depend on each other.

        Raises:
            ConfigError: naming the parameter.

        """
        for name in ('charge_lookahead_rad', 'discharge_lookahead_rad', 'charge_lookahead_s',
                     'discharge_lookahead_s', 'refill_hysteresis_rad',
                     'empty_hysteresis_rad', 'demand_exit', 'min_dwell_s',
                     'min_brake_speed_rad_s', 'spring_angle_empty_rad', 'recovery_s'):
            check_number(name, getattr(self, name), minimum=0.0, strict=False)
        for name in ('spring_angle_max_rad', 'demand_enter', 'stale_timeout_s'):
            check_number(name, getattr(self, name), minimum=0.0)
        if self.demand_exit > self.demand_enter:
            raise ConfigError('demand_exit', f'{self.demand_exit} exceeds demand_enter = '
                              f'{self.demand_enter}; the hysteresis band would be inverted')
        if self.full_threshold_rad <= self.empty_threshold_rad:
            raise ConfigError(
                'spring_angle_max_rad',
                f'{self.spring_angle_max_rad} leaves no charging range: after the look-aheads '
                f'the spring is full at {self.full_threshold_rad:.4g} rad and empty at '
                f'{self.empty_threshold_rad:.4g} rad')

    @property
    def full_threshold_rad(self) -> float:
        """Spring angle at which BRAKE ends with the axle at rest [rad]."""
        return self.spring_angle_max_rad - self.charge_lookahead_rad

    @property
    def empty_threshold_rad(self) -> float:
        """Spring angle at which LAUNCH ends with the axle at rest [rad]."""
        return self.spring_angle_empty_rad + self.discharge_lookahead_rad

    def full_at(self, axle_speed_rad_s: float) -> float:
        """Spring angle at which BRAKE ends at this axle speed [rad]."""
        return self.full_threshold_rad - self.charge_lookahead_s * abs(axle_speed_rad_s)

    def empty_at(self, axle_speed_rad_s: float) -> float:
        """Spring angle at which LAUNCH ends at this axle speed [rad]."""
        return self.empty_threshold_rad + self.discharge_lookahead_s * abs(axle_speed_rad_s)


@dataclass(frozen=True)
class PolicyInput:
    """What the policy looks at for one decision.

    Attributes:
        now_ns: current time [ns].
        demand: requested acceleration; < 0 brake, > 0 launch [demand units].
        spring_angle_rad: theta_s [rad].
        axle_speed_rad_s: axle speed, forward positive [rad/s].
        sample_time_ns: when the last valid sensor sample arrived [ns]; None if none has.
        sample_valid: False if the latest sample carried non-finite values.
        overrun: True if the caller itself was late (rbla_ros.control.watchdog's own overrun).
        spring_brake_accel: |acceleration| the spring would give in the brake gear now, in
            demand units; None switches demand matching off.
        spring_launch_accel: the same for the launch gear.
        fault: what the supervision detected, if anything (None: nothing).

    """

    now_ns: int
    demand: float
    spring_angle_rad: float
    axle_speed_rad_s: float
    sample_time_ns: int | None
    sample_valid: bool = True
    overrun: bool = False
    spring_brake_accel: float | None = None
    spring_launch_accel: float | None = None
    fault: str | None = None


class Reason(enum.Enum):
    """Why the policy chose its mode (reported on /diagnostics)."""

    NO_DATA = 'no sensor data yet'
    NON_FINITE = 'non-finite input'
    DETECTED = 'fault detected'
    STALE = 'sensor data stale'
    OVERRUN = 'controller overrun'
    FULL = 'spring full'
    EMPTY = 'spring empty'
    EXCEEDS_DEMAND = 'spring would exceed the demand'
    BRAKE_DEMAND = 'brake demanded'
    LAUNCH_DEMAND = 'launch demanded'
    NO_DEMAND = 'no demand'
    DWELL = 'holding for minimum dwell'
    RECOVERING = 'recovering from an interlock'


#: Reasons that are faults rather than normal operation.
FAULT_REASONS = frozenset({Reason.NO_DATA, Reason.NON_FINITE, Reason.STALE, Reason.OVERRUN,
                           Reason.DETECTED})


@dataclass(frozen=True)
class Decision:
    """The outcome of one policy step."""

    mode: Mode
    reason: Reason
    changed: bool


class ModePolicy:
    """The stateful policy.  One instance per controlled RBLA."""

    def __init__(self, config: PolicyConfig) -> None:
        self.config = config
        self.mode = Mode.IDLE
        self._since_ns: int | None = None
        self._full = False
        self._empty = True
        self._interlock_ns: int | None = None

    def reconfigure(self, config: PolicyConfig) -> None:
        """Swap thresholds at run time; the current mode and latches are kept."""
        self.config = config

    def decide(self, inp: PolicyInput) -> Decision:
        """Choose the mode for ``inp``; see the module docstring for the rules."""
        cfg = self.config
        if inp.sample_time_ns is None:
            return self._set(Mode.IDLE, Reason.NO_DATA, inp.now_ns)
        interlock = self._interlock(inp)
        if interlock is not None:
            self._interlock_ns = inp.now_ns
            return self._set(Mode.IDLE, interlock, inp.now_ns)
        if (self._interlock_ns is not None
                and inp.now_ns - self._interlock_ns < cfg.recovery_s * 1e9):
            return self._set(Mode.IDLE, Reason.RECOVERING, inp.now_ns)

        theta = inp.spring_angle_rad
        full = cfg.full_at(inp.axle_speed_rad_s)
        empty = cfg.empty_at(inp.axle_speed_rad_s)
        if theta >= full:
            self._full = True
        elif theta < full - cfg.refill_hysteresis_rad:
            self._full = False
        if theta <= empty:
            self._empty = True
        elif theta > empty + cfg.empty_hysteresis_rad:
            self._empty = False

        if self.mode is Mode.BRAKE and self._full:
            return self._end(inp, Reason.FULL)
        if self.mode is Mode.LAUNCH and self._empty:
            return self._end(inp, Reason.EMPTY)
        if self.mode is not Mode.IDLE and self._exceeds(inp, self.mode):
            return self._end(inp, Reason.EXCEEDS_DEMAND)

        wanted, reason = self._wanted(inp)
        if wanted is not self.mode and self._dwelling(inp.now_ns):
            return Decision(self.mode, Reason.DWELL, False)
        return self._set(wanted, reason, inp.now_ns)

    def _interlock(self, inp: PolicyInput) -> Reason | None:
        """The interlock that applies to ``inp``, if any (rule 1 of the module docstring)."""
        if not (inp.sample_valid and math.isfinite(inp.demand)
                and math.isfinite(inp.spring_angle_rad) and math.isfinite(inp.axle_speed_rad_s)):
            return Reason.NON_FINITE
        if inp.fault is not None:
            return Reason.DETECTED
        assert inp.sample_time_ns is not None
        if inp.now_ns - inp.sample_time_ns >= self.config.stale_timeout_s * 1e9:
            return Reason.STALE
        if inp.overrun:
            return Reason.OVERRUN
        return None

    def _end(self, inp: PolicyInput, reason: Reason) -> Decision:
        """Leave the current mode now (no dwell): for the opposite one if it is demanded."""
        wanted, why = self._wanted(inp)
        if wanted is not Mode.IDLE and wanted is not self.mode:
            return self._set(wanted, why, inp.now_ns)
        return self._set(Mode.IDLE, reason, inp.now_ns)

    def _wanted(self, inp: PolicyInput) -> tuple[Mode, Reason]:
        cfg = self.config
        brake_level = cfg.demand_exit if self.mode is Mode.BRAKE else cfg.demand_enter
        launch_level = cfg.demand_exit if self.mode is Mode.LAUNCH else cfg.demand_enter
        if inp.demand < -brake_level:
            if self._full:
                return Mode.IDLE, Reason.FULL
            if self._exceeds(inp, Mode.BRAKE):
                return Mode.IDLE, Reason.EXCEEDS_DEMAND
            if inp.axle_speed_rad_s >= cfg.min_brake_speed_rad_s:
                return Mode.BRAKE, Reason.BRAKE_DEMAND
        elif inp.demand > launch_level:
            if self._empty:
                return Mode.IDLE, Reason.EMPTY
            if self._exceeds(inp, Mode.LAUNCH):
                return Mode.IDLE, Reason.EXCEEDS_DEMAND
            return Mode.LAUNCH, Reason.LAUNCH_DEMAND
        return Mode.IDLE, Reason.NO_DEMAND

    @staticmethod
    def _exceeds(inp: PolicyInput, mode: Mode) -> bool:
        available = inp.spring_brake_accel if mode is Mode.BRAKE else inp.spring_launch_accel
        return available is not None and available > abs(inp.demand)

    def _dwelling(self, now_ns: int) -> bool:
        return (self._since_ns is not None
                and now_ns - self._since_ns < self.config.min_dwell_s * 1e9)

    def _set(self, mode: Mode, reason: Reason, now_ns: int) -> Decision:
        changed = mode is not self.mode
        if changed or self._since_ns is None:
            self.mode = mode
            self._since_ns = now_ns
        return Decision(mode, reason, changed)
