"""Plausibility checks on the controller's inputs: the detections that idle the RBLA (pure).

The policy trusts its two inputs, the axle speed and the spring angle.  The fault scenarios
(``config/scenarios``) showed where that is unsafe: a spring-angle sensor that freezes or reads
low lets the brake wind the strap onto its stop, and a derailleur that slips into the brake
gear charges the spring while the controller believes it idles.  :class:`Supervisor` checks
each sample against what the rest of the sample says, and names what it found:

* ``sensor dropout``: a non-finite axle speed or spring angle (the sensor reads nothing).
* ``spring broken``: the measured spring torque (the strap's load cell) is below
  ``broken_fraction`` of what the measured angle needs, with the angle above
  ``min_angle_rad``: the strap has snapped.  Latched for good.
* ``spring sensor``: the torque and the angle disagree,
  ``|tau - tau(theta)| > torque_tolerance_nm + torque_tolerance * |tau(theta)|``
  (a frozen, biased or sign-flipped angle; a coarse one past the tolerance).
* ``kinematics``: over ``window_s`` the spring angle moved by more or less than the engaged
  gear's spring rate times the axle rotation integrated from the axle speed,
  ``|dtheta_s - rate * int(omega dt)| > kinematic_tolerance_rad + kinematic_tolerance *
  |rate * int(omega dt)|`` (a frozen or sign-flipped axle speed, or spring angle, while the
  spring moves).  Judged only on windows without a shift, and without a gap in the samples of
  more than ``stream_gap_s``: across a gap the axle's motion is not known.
* ``sensor disagreement``: the two sensors disagree persistently, by more than the kinematic
  check's coarse window can see (a bias or a scale error of 20 % on either).  Each
  ``agreement_window_s`` (50 ms) gives a residual r = dtheta_s - rate * int(omega dt) and a
  size p = min(|dtheta_s|, |rate * int(omega dt)|); a two-sided CUSUM sums them,
  ``g+ = max(0, g+ + r - drift p - noise)`` and ``g- = max(0, g- - r - drift p - noise)``,
  and the finding is ``max(g+, g-) > agreement_threshold_rad``.  Why it finds 20 % and stays
  quiet otherwise:

  - A scale error s on either sensor, or a bias worth s of the reading, makes |r| >= s p
    with p the smaller of the two (the moved angle 0.8 of the prediction is r = 0.25 p; a
    prediction 1.2 of the motion is r = 0.2 p).  With ``agreement_drift`` = 0.1 (half the
    smallest error to find, the classic CUSUM choice) a 20 % error adds at least
    0.1 p - noise per window, and a healthy stream, whose |r| is only its quantization,
    adds nothing: its sums stay at 0.
  - ``agreement_noise_rad`` is that quantization over one window: each of the two angle
    readings is rounded to 0.2 mrad (the CAN signal's step; 0.1 mrad each way), and the axle
    speed to 0.01 rad/s (0.005 rad/s each way) times the rate (|rate| <= 0.25 on the rig, the
    sedan's is smaller) over 50 ms, 0.06 mrad: 0.2 + 0.06 mrad, rounded up to 0.4 mrad.
  - It is the catch-all for what the specific checks cannot see, so it confirms only after
    ``confirm_s`` plus ``window_s``: a gross fault (a frozen sensor) is named first by the
    check that says which sensor it is (the torque, or the kinematic window).
  - Reaction: a 20 % error while the spring moves at v rad/s adds 0.1 v 0.05 - 0.0004 per
    window, so the sum crosses 10 mrad after 0.01 / (0.005 v - 0.0004) windows: 3 (0.15 s)
    on the rig's brake (v = 0.0625 * 12.57 = 0.79 rad/s), confirmed 0.12 s later; within
    0.5 s (one window of granularity, 0.12 s to confirm: 6 windows) for any v >= 0.41 rad/s.
  - Not judged where the motion is not known or not the gear's: across a gap in the stream,
    a shift or a change of gear (the sums restart), nor with the spring within
    ``min_angle_rad`` of empty, where the strap goes slack and the spool stops with the axle
    still turning.  Latched: a biased sensor stays biased, and in idle the spring stops
    moving, so the evidence would fade while the fault stays.
* ``derailleur no engage``: the engaged gear is not the commanded one ``engage_timeout_s``
  after the command *and* after ``engage_travel_rad`` of axle rotation (a shift needs the
  chain to run), whether or not it reports shifting.  After a gap in the samples of more
  than ``stream_gap_s`` both count again from the first sample after it: a command sent while
  the bus was down may only now have reached the rig.
* ``derailleur slip``: the engaged gear changed to one that was not commanded (the command
  before the current one is excused for ``command_latency_s``, the time a command may take
  to reach the rig).

A finding must persist for ``confirm_s`` before it counts (one noisy sample is not a fault),
and a detection then holds for ``hold_s`` after the last sample that showed it; a broken
spring, a derailleur that did not engage and one that slipped hold until cleared
(:meth:`Supervisor.clear`, the controller's ``~/clear_faults`` service).  Each reaction
time in docs/faults.md is ``confirm_s`` plus the sample period plus what the finding needs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import math

from rbla_ros.errors import check_number

DROPOUT = 'sensor dropout'
SPRING_BROKEN = 'spring broken'
SPRING_SENSOR = 'spring sensor'
KINEMATICS = 'kinematics'
DISAGREEMENT = 'sensor disagreement'
NO_ENGAGE = 'derailleur no engage'
SLIP = 'derailleur slip'
#: Findings that hold until :meth:`Supervisor.clear` (or a new run): hardware that broke or
#: misbehaved stays suspect, so the RBLA stays in idle rather than trying again.
LATCHED = frozenset({SPRING_BROKEN, NO_ENGAGE, SLIP, DISAGREEMENT})


@dataclass(frozen=True)
class SupervisionConfig:
    """Thresholds of the detections; see the module docstring for each."""

    spring_rates: tuple[float, ...]
    torque_tolerance_nm: float = 0.5
    torque_tolerance: float = 0.03
    broken_fraction: float = 0.1
    min_angle_rad: float = 0.2
    kinematic_tolerance_rad: float = 0.05
    kinematic_tolerance: float = 0.1
    window_s: float = 0.1
    agreement_window_s: float = 0.05
    agreement_drift: float = 0.1
    agreement_noise_rad: float = 0.0004
    agreement_threshold_rad: float = 0.01
    engage_timeout_s: float = 0.5
    engage_travel_rad: float = 2.0 * math.pi
    command_latency_s: float = 0.1
    stream_gap_s: float = 0.05
    confirm_s: float = 0.02
    hold_s: float = 1.0
    enabled: bool = True

    def __post_init__(self) -> None:
        """Raises ConfigError naming the threshold that is negative or not finite."""
        for name in ('torque_tolerance_nm', 'torque_tolerance', 'broken_fraction',
                     'min_angle_rad', 'kinematic_tolerance_rad', 'kinematic_tolerance',
                     'engage_travel_rad', 'command_latency_s', 'confirm_s', 'hold_s',
                     'stream_gap_s', 'agreement_drift', 'agreement_noise_rad'):
            check_number(name, getattr(self, name), minimum=0.0, strict=False)
        for name in ('window_s', 'engage_timeout_s', 'agreement_window_s',
                     'agreement_threshold_rad'):
            check_number(name, getattr(self, name), minimum=0.0)


@dataclass(frozen=True)
class Sample:
    """One sample as the controller reads it.

    Attributes:
        stamp_ns: the sample's time [ns].
        axle_speed_rad_s: measured axle speed.
        spring_angle_rad: measured spring angle.
        spring_torque_nm: measured spring torque (NaN: no torque sensor).
        engaged: the derailleur's engaged gear (None: not reported).
        shifting: True while the derailleur reports a shift under way.

    """

    stamp_ns: int
    axle_speed_rad_s: float
    spring_angle_rad: float
    spring_torque_nm: float = math.nan
    engaged: int | None = None
    shifting: bool = False


@dataclass(frozen=True)
class Detection:
    """What the supervisor found: the finding, a detail, and when it was confirmed [ns]."""

    finding: str
    detail: str
    since_ns: int

    def __str__(self) -> str:
        return f'{self.finding}: {self.detail}'


class Supervisor:
    """The detections of one controller; see the module docstring."""

    def __init__(self, config: SupervisionConfig, spring_torque: Callable[[float], float]) -> None:
        self.config = config
        self._torque = spring_torque
        self.detection: Detection | None = None
        self._pending: dict[str, int] = {}
        self._last_seen_ns = 0
        self._prev: Sample | None = None
        self._window: tuple[int, float, float] | None = None  # start, theta_s, predicted
        self._kinematic: list[tuple[str, str]] = []  # the last window's verdict, until the next
        #: The agreement test's window (start, theta_s, predicted) and its two sums [rad].
        self._agree_window: tuple[int, float, float] | None = None
        self._sums = [0.0, 0.0]
        self._commanded: int | None = None
        self._commanded_ns = 0
        self._previous_command: int | None = None
        self._travel = 0.0
        self._engaged: int | None = None
        self._last_ns: int | None = None
        #: Confirmed detections so far, by finding.
        self.counts: dict[str, int] = {}

    def clear(self) -> Detection | None:
        """Forget the detection in force (an operator's reset); returns what it was."""
        was, self.detection = self.detection, None
        self._pending.clear()
        return was

    def command(self, gear: int, now_ns: int) -> None:
        """The controller commanded ``gear`` at ``now_ns`` (a repeat changes nothing)."""
        if gear == self._commanded:
            return
        self._previous_command, self._commanded = self._commanded, gear
        self._commanded_ns = now_ns
        self._travel = 0.0

    def update(self, s: Sample) -> Detection | None:
        """Judge one sample; the detection in force afterwards (None: none)."""
        cfg = self.config
        if not cfg.enabled:
            return None
        found = self._findings(s)
        now = s.stamp_ns
        for key in list(self._pending):
            if key not in {f for f, _ in found}:
                del self._pending[key]
        confirmed: tuple[str, str] | None = None
        for finding, detail in found:
            first = self._pending.setdefault(finding, now)
            confirm_s = cfg.confirm_s + (cfg.window_s if finding == DISAGREEMENT else 0.0)
            if now - first >= confirm_s * 1e9 and confirmed is None:
                confirmed = (finding, detail)
        if confirmed is not None:
            self._last_seen_ns = now
            current = self.detection
            if current is None or current.finding != confirmed[0]:
                if current is None or current.finding not in LATCHED:
                    self.detection = Detection(confirmed[0], confirmed[1], now)
                    self.counts[confirmed[0]] = self.counts.get(confirmed[0], 0) + 1
        elif (self.detection is not None and self.detection.finding not in LATCHED
              and now - self._last_seen_ns >= cfg.hold_s * 1e9):
            self.detection = None
        self._prev = s
        return self.detection

    # -- the findings -------------------------------------------------------------------------

    def _findings(self, s: Sample) -> list[tuple[str, str]]:
        found: list[tuple[str, str]] = []
        speed, angle = s.axle_speed_rad_s, s.spring_angle_rad
        if not math.isfinite(speed) or not math.isfinite(angle):
            which = 'axle speed' if not math.isfinite(speed) else 'spring angle'
            found.append((DROPOUT, f'{which} reads {speed if which == "axle speed" else angle}'))
            self._window = None
            self._kinematic = []
            self._agree_window = None
            self._sums = [0.0, 0.0]
            self._prev = None
            return found
        # A gap in the stream (a bus that was down, a plant that skipped steps): the motion
        # across it is unknown, and a command sent into it may only now have reached the rig.
        gap = (self._last_ns is not None
               and s.stamp_ns - self._last_ns > self.config.stream_gap_s * 1e9)
        self._last_ns = s.stamp_ns
        found += self._torque_check(s)
        found += self._agreement(s, gap)
        found += self._kinematics(s, gap)
        found += self._derailleur(s, gap)
        return found

    def _torque_check(self, s: Sample) -> list[tuple[str, str]]:
        cfg = self.config
        tau = s.spring_torque_nm
        if not math.isfinite(tau):
            return []
        expected = self._torque(max(s.spring_angle_rad, 0.0))
        if (s.spring_angle_rad > cfg.min_angle_rad and abs(tau) < cfg.broken_fraction * expected
                and expected > cfg.torque_tolerance_nm):
            return [(SPRING_BROKEN, f'torque {tau:.3g} N·m at {s.spring_angle_rad:.3g} rad '
                                    f'(a whole spring gives {expected:.3g} N·m)')]
        if abs(tau - expected) > cfg.torque_tolerance_nm + cfg.torque_tolerance * abs(expected):
            return [(SPRING_SENSOR, f'angle {s.spring_angle_rad:.3g} rad needs {expected:.3g} '
                                    f'N·m, the torque reads {tau:.3g} N·m')]
        return []

    def _rate(self, s: Sample, gap: bool) -> float | None:
        """The engaged gear's spring rate, if the motion since the previous sample is known.

        None across a gap, a shift or a change of gear, or without an engaged gear or a finite
        previous axle speed: the windows that judge the motion then start afresh.
        """
        prev, rates = self._prev, self.config.spring_rates
        if (gap or s.engaged is None or s.shifting or prev is None or prev.engaged != s.engaged
                or not math.isfinite(prev.axle_speed_rad_s) or not 0 <= s.engaged < len(rates)):
            return None
        return rates[s.engaged]

    def _carry(self, window: tuple[int, float, float] | None, s: Sample,
               rate: float) -> tuple[int, float, float]:
        """A window (start [ns], spring angle at its start, predicted motion) one sample on."""
        prev = self._prev
        assert prev is not None
        if window is None:
            window = (prev.stamp_ns, prev.spring_angle_rad, 0.0)
        start, theta0, predicted = window
        dt = (s.stamp_ns - prev.stamp_ns) * 1e-9
        return start, theta0, predicted + rate * 0.5 * (prev.axle_speed_rad_s
                                                        + s.axle_speed_rad_s) * dt

    def _kinematics(self, s: Sample, gap: bool) -> list[tuple[str, str]]:
        cfg = self.config
        rate = self._rate(s, gap)
        if rate is None:
            self._window = None
            self._kinematic = []
            return []
        self._window = self._carry(self._window, s, rate)
        start, theta0, predicted = self._window
        if (s.stamp_ns - start) * 1e-9 < cfg.window_s:
            return self._kinematic
        self._window = (s.stamp_ns, s.spring_angle_rad, 0.0)
        moved = s.spring_angle_rad - theta0
        self._kinematic = []
        if abs(moved - predicted) > (cfg.kinematic_tolerance_rad
                                     + cfg.kinematic_tolerance * abs(predicted)):
            self._kinematic = [(KINEMATICS, f'spring moved {moved:.3g} rad in {cfg.window_s:g} '
                                            f's, the axle speed says {predicted:.3g} rad in '
                                            f'gear {s.engaged}')]
        return self._kinematic

    def _agreement(self, s: Sample, gap: bool) -> list[tuple[str, str]]:
        """The CUSUM of the two sensors' disagreement (module docstring)."""
        cfg = self.config
        rate = self._rate(s, gap)
        if rate is None:
            self._agree_window = None
            self._sums = [0.0, 0.0]
            return []
        self._agree_window = self._carry(self._agree_window, s, rate)
        start, theta0, predicted = self._agree_window
        if (s.stamp_ns - start) * 1e-9 >= cfg.agreement_window_s:
            self._agree_window = (s.stamp_ns, s.spring_angle_rad, 0.0)
            if min(theta0, s.spring_angle_rad) > cfg.min_angle_rad:
                moved = s.spring_angle_rad - theta0
                residual = moved - predicted
                allowed = cfg.agreement_drift * min(abs(moved), abs(predicted))
                allowed += cfg.agreement_noise_rad
                self._sums = [max(0.0, self._sums[0] + residual - allowed),
                              max(0.0, self._sums[1] - residual - allowed)]
        worst = max(self._sums)
        if worst <= cfg.agreement_threshold_rad:
            return []
        sign = 'more' if self._sums[0] >= self._sums[1] else 'less'
        return [(DISAGREEMENT, f'the spring angle moved {worst * 1e3:.0f} mrad {sign} than '
                               f'the axle speed says in gear {s.engaged} (CUSUM over '
                               f'{cfg.agreement_window_s * 1e3:g} ms windows; a biased or '
                               'mis-scaled sensor)')]

    def _derailleur(self, s: Sample, gap: bool) -> list[tuple[str, str]]:
        cfg = self.config
        engaged, commanded = s.engaged, self._commanded
        prev = self._prev
        if prev is not None and math.isfinite(prev.axle_speed_rad_s):
            dt = (s.stamp_ns - prev.stamp_ns) * 1e-9
            self._travel += 0.5 * abs(prev.axle_speed_rad_s + s.axle_speed_rad_s) * dt
        found: list[tuple[str, str]] = []
        if gap:
            self._commanded_ns = s.stamp_ns
            self._travel = 0.0
        if engaged is None or commanded is None:
            self._engaged = engaged
            return found
        since_s = (s.stamp_ns - self._commanded_ns) * 1e-9
        if engaged != self._engaged and self._engaged is not None and engaged != commanded:
            if engaged == self._previous_command and since_s < cfg.command_latency_s:
                self._engaged = engaged  # the previous command's shift, finishing late
            else:
                found.append((SLIP, f'gear {engaged} engaged, gear {commanded} commanded'))
        elif (engaged != commanded and since_s >= cfg.engage_timeout_s
              and self._travel >= cfg.engage_travel_rad):
            state = 'reports shifting' if s.shifting else 'not shifting'
            found.append((NO_ENGAGE, f'gear {commanded} commanded {since_s:.2f} s ago, '
                                     f'gear {engaged} engaged, {state}'))
        if engaged == self._engaged or engaged == commanded:
            self._engaged = engaged
        return found

