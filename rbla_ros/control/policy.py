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
from typing import Any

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


#: Mode and reason codes of the kernel, by index.
MODES = (Mode.IDLE, Mode.BRAKE, Mode.LAUNCH)
REASONS = tuple(Reason)
IDLE, BRAKE, LAUNCH = 0, 1, 2
(R_NO_DATA, R_NON_FINITE, R_DETECTED, R_STALE, R_OVERRUN, R_FULL, R_EMPTY, R_EXCEEDS,
 R_BRAKE_DEMAND, R_LAUNCH_DEMAND, R_NO_DEMAND, R_DWELL, R_RECOVERING) = range(len(REASONS))
#: Slots of the kernel's state: mode, since [ns], since set, full, empty, interlock [ns], set.
S_MODE, S_SINCE, S_HAS_SINCE, S_FULL, S_EMPTY, S_LOCK, S_HAS_LOCK = range(7)
#: Slots of the kernel's configuration (PolicyConfig.kernel_config).
(C_FULL, C_EMPTY, C_CHARGE_S, C_DISCHARGE_S, C_REFILL, C_EMPTY_H, C_ENTER, C_EXIT, C_DWELL_NS,
 C_MIN_BRAKE, C_STALE_NS, C_RECOVERY_NS) = range(12)


def kernel_config(config: PolicyConfig) -> list[float]:
    """The thresholds as the kernel reads them (times in ns)."""
    return [config.full_threshold_rad, config.empty_threshold_rad, config.charge_lookahead_s,
            config.discharge_lookahead_s, config.refill_hysteresis_rad,
            config.empty_hysteresis_rad, config.demand_enter, config.demand_exit,
            config.min_dwell_s * 1e9, config.min_brake_speed_rad_s,
            config.stale_timeout_s * 1e9, config.recovery_s * 1e9]


def initial_state() -> list[int]:
    """The kernel's state before the first decision: idle, empty, nothing latched."""
    return [IDLE, 0, 0, 0, 1, 0, 0]


def decide_step(cfg: Any, st: Any, now_ns: int, demand: float, theta: float, speed: float,
                has_sample: bool, sample_ns: int, sample_valid: bool, overrun: bool,
                brake_acc: float, launch_acc: float, fault: bool) -> tuple[int, int, bool]:
    """The policy's one decision (the module docstring's rules), on plain numbers.

    This is the one implementation of the rules.  :class:`ModePolicy` runs it interpreted, on
    Python lists, for the controller node; the cycle evaluation runs it compiled by numba
    (:mod:`rbla_ros.jit`), on numpy arrays, inside its step loop.  So it calls nothing but
    ``math`` and ``abs``, and takes:

    * ``cfg``: :func:`kernel_config`; ``st``: :func:`initial_state`, updated in place;
    * the :class:`PolicyInput` fields, with ``has_sample`` for ``sample_time_ns is not None``,
      NaN for a spring acceleration that is not supplied, and ``fault`` as a bool.

    Returns (mode code, reason code, changed).
    """
    mode = st[S_MODE]
    new = IDLE
    why = R_NO_DATA
    if has_sample:
        lock = -1
        if not (sample_valid and math.isfinite(demand) and math.isfinite(theta)
                and math.isfinite(speed)):
            lock = R_NON_FINITE
        elif fault:
            lock = R_DETECTED
        elif now_ns - sample_ns >= cfg[C_STALE_NS]:
            lock = R_STALE
        elif overrun:
            lock = R_OVERRUN
        if lock >= 0:
            st[S_LOCK] = now_ns
            st[S_HAS_LOCK] = 1
            why = lock
        elif st[S_HAS_LOCK] and now_ns - st[S_LOCK] < cfg[C_RECOVERY_NS]:
            why = R_RECOVERING
        else:
            full = cfg[C_FULL] - cfg[C_CHARGE_S] * abs(speed)
            empty = cfg[C_EMPTY] + cfg[C_DISCHARGE_S] * abs(speed)
            if theta >= full:
                st[S_FULL] = 1
            elif theta < full - cfg[C_REFILL]:
                st[S_FULL] = 0
            if theta <= empty:
                st[S_EMPTY] = 1
            elif theta > empty + cfg[C_EMPTY_H]:
                st[S_EMPTY] = 0
            # Demand matching: NaN (not supplied) never exceeds.
            exceeds_brake = brake_acc > abs(demand)
            exceeds_launch = launch_acc > abs(demand)
            # The mode the demand asks for (rule 3), before dwell.
            wanted = IDLE
            wanted_why = R_NO_DEMAND
            if demand < -(cfg[C_EXIT] if mode == BRAKE else cfg[C_ENTER]):
                if st[S_FULL]:
                    wanted_why = R_FULL
                elif exceeds_brake:
                    wanted_why = R_EXCEEDS
                elif speed >= cfg[C_MIN_BRAKE]:
                    wanted = BRAKE
                    wanted_why = R_BRAKE_DEMAND
            elif demand > (cfg[C_EXIT] if mode == LAUNCH else cfg[C_ENTER]):
                if st[S_EMPTY]:
                    wanted_why = R_EMPTY
                elif exceeds_launch:
                    wanted_why = R_EXCEEDS
                else:
                    wanted = LAUNCH
                    wanted_why = R_LAUNCH_DEMAND
            # Rule 2: a mode that ends now goes to the opposite mode if it is demanded.
            end = -1
            if mode == BRAKE and st[S_FULL]:
                end = R_FULL
            elif mode == LAUNCH and st[S_EMPTY]:
                end = R_EMPTY
            elif ((mode == BRAKE and exceeds_brake) or (mode == LAUNCH and exceeds_launch)):
                end = R_EXCEEDS
            if end >= 0:
                if wanted != IDLE and wanted != mode:
                    new = wanted
                    why = wanted_why
                else:
                    why = end
            elif (wanted != mode and st[S_HAS_SINCE]
                  and now_ns - st[S_SINCE] < cfg[C_DWELL_NS]):
                return mode, R_DWELL, False
            else:
                new = wanted
                why = wanted_why
    changed = new != mode
    if changed or not st[S_HAS_SINCE]:
        st[S_MODE] = new
        st[S_SINCE] = now_ns
        st[S_HAS_SINCE] = 1
    return new, why, changed


class ModePolicy:
    """The stateful policy.  One instance per controlled RBLA; it runs :func:`decide_step`."""

    def __init__(self, config: PolicyConfig) -> None:
        self.state = initial_state()
        self.reconfigure(config)

    def reconfigure(self, config: PolicyConfig) -> None:
        """Swap thresholds at run time; the current mode and latches are kept."""
        self.config = config
        self.kernel = kernel_config(config)

    @property
    def mode(self) -> Mode:
        """The mode in force."""
        return MODES[self.state[S_MODE]]

    def decide(self, inp: PolicyInput) -> Decision:
        """Choose the mode for ``inp``; see the module docstring for the rules."""
        nan = math.nan
        mode, reason, changed = decide_step(
            self.kernel, self.state, inp.now_ns, inp.demand, inp.spring_angle_rad,
            inp.axle_speed_rad_s, inp.sample_time_ns is not None, inp.sample_time_ns or 0,
            inp.sample_valid, inp.overrun,
            nan if inp.spring_brake_accel is None else inp.spring_brake_accel,
            nan if inp.spring_launch_accel is None else inp.spring_launch_accel,
            inp.fault is not None)
        return Decision(MODES[mode], REASONS[reason], changed)
