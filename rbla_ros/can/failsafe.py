"""The rig's own fail-safe, as its firmware must have it: idle when the controller falls silent.

Pure: the rig's CAN port calls it with its clock.  docs/can.md ("The rig's fail-safe") is the
firmware specification and derives every time below; in short:

* **Silence.**  The controller's side sends GearCommand every ``command_cycle_s`` (10 ms) and
  ControllerHeartbeat every ``heartbeat_cycle_s`` (100 ms).  The rig counts it silent when no
  valid GearCommand came for ``command_timeout_s`` (the link's RX timeout, 5 command cycles) or
  no heartbeat for ``heartbeat_timeout_s`` (3 heartbeat cycles).  Then it commands its
  derailleur to idle itself, ignores every GearCommand, and reports it (GearStatus ``Fault``,
  /diagnostics).
* **Bound.**  At worst the controller falls silent just as braking should stop, at its full
  threshold: one shift's travel in the brake gear plus its slip margin (``room_rad``) below
  the stop.  The spring then winds at ``brake_rate`` times the fastest axle speed until the
  silence is seen; then the shift to idle winds the shift's travel more.  It must still stop
  short of the strap's stop, so ``derive`` refuses a command timeout with
  ``command_timeout_s * brake_rate * max_axle_speed >= room_rad``.  (Heartbeats alone missing
  while commands still come is no winding risk: the controller's idle still reaches the rig.)
* **Hearing again.**  Commands are taken again only once the controller has been heard for
  ``rehear_s`` without a gap (every command cycle and a heartbeat in it): a flapping bus then
  cannot shift the derailleur faster than a shift takes.
* **Two senders.**  When the rig can no longer tell its controller's GearCommand frames from a
  second sender's (``CanLink.take_contest``), it idles on its own as if the controller had
  fallen silent (:meth:`RigFailSafe.contested`), and takes commands again only once they have
  come for ``rehear_s`` with no such frame.  A second sender it can tell apart is refused by
  the link, and the rig goes on following its controller.
* **Interlock.**  Whatever is commanded, the rig refuses the brake gear while its own spring
  angle is at or above ``interlock_rad`` (the stop less one shift's travel in the brake gear
  and a margin), and idles if it is braking there: the last line if the controller brakes on
  a wrong angle.
"""

from __future__ import annotations

from dataclasses import dataclass

from rbla_ros.errors import ConfigError

#: The status key that says the fail-safe holds idle (the rig port writes it, the plant reads it).
FAILSAFE_HOLDING = 'can_failsafe_holding'
#: The status key that names a second GearCommand sender (the rig port writes it, the plant
#: reads it; CanLink.sender_fault).
SENDER_FAULT = 'can_sender_fault'
#: Heartbeat cycles without one before the controller counts as silent.
HEARTBEAT_CYCLES = 3
#: The interlock's margin below the stop, beyond one shift's travel [rad].
INTERLOCK_MARGIN_RAD = 0.05


@dataclass(frozen=True)
class FailSafeConfig:
    """The fail-safe's times and angles; :meth:`derive` checks them against the stop."""

    command_timeout_s: float
    heartbeat_timeout_s: float
    rehear_s: float
    interlock_rad: float
    idle_gear: int
    brake_gear: int

    @classmethod
    def derive(cls, *, command_cycle_s: float, heartbeat_cycle_s: float, rx_timeout_s: float,
               stop_rad: float, room_rad: float, brake_rate: float, shift_travel_rad: float,
               max_axle_speed_rad_s: float, shift_time_s: float, idle_gear: int,
               brake_gear: int) -> FailSafeConfig:
        """The times from the frame cycles, checked against how fast the spring reaches its stop.

        Raises:
            ConfigError: naming ``can_rx_timeout_s`` if the silence would be seen too late for
                the rig to idle before the stop, or shorter than two command cycles.

        """
        heartbeat_timeout = HEARTBEAT_CYCLES * heartbeat_cycle_s
        wind = abs(brake_rate)
        shift_wind = wind * shift_travel_rad
        speed = wind * max_axle_speed_rad_s  # the spring's fastest winding [rad/s]
        if speed > 0 and rx_timeout_s * speed >= room_rad:
            raise ConfigError('can_rx_timeout_s', f'a silence seen after {rx_timeout_s:g} s '
                                                  f'lets the spring wind '
                                                  f'{rx_timeout_s * speed:.3f} rad, past the '
                                                  f'{room_rad:.3f} rad left before its stop')
        if rx_timeout_s < 2 * command_cycle_s:
            raise ConfigError('can_rx_timeout_s', f'{rx_timeout_s:g} s is under two GearCommand '
                                                  f'cycles ({command_cycle_s:g} s)')
        return cls(command_timeout_s=rx_timeout_s, heartbeat_timeout_s=heartbeat_timeout,
                   rehear_s=max(heartbeat_timeout, shift_time_s),
                   interlock_rad=stop_rad - shift_wind - INTERLOCK_MARGIN_RAD,
                   idle_gear=idle_gear, brake_gear=brake_gear)


class RigFailSafe:
    """The state machine; see the module docstring.

    ``state`` is ``waiting`` (no controller heard yet: the rig holds its gear, as at power-up),
    ``following`` (commands are taken), ``silent`` (the controller fell silent: idle, commands
    ignored) or ``hearing`` (heard again, not yet for ``rehear_s``).
    """

    def __init__(self, config: FailSafeConfig) -> None:
        self.config = config
        self.state = 'waiting'
        self._command_s: float | None = None
        self._heartbeat_s: float | None = None
        self._heard_since: float | None = None
        self.trips = 0
        self.interlocks = 0
        self.refused_commands = 0
        self.reason = ''
        self._contested = False

    def heard_command(self, now_s: float) -> None:
        """A valid GearCommand arrived (the link passes none while it is contested)."""
        self._contested = False
        self._heard(now_s)
        self._command_s = now_s

    def heard_heartbeat(self, now_s: float) -> None:
        """A valid ControllerHeartbeat arrived (no hearing again on it alone while contested)."""
        if not self._contested:
            self._heard(now_s)
        self._heartbeat_s = now_s

    def _heard(self, now_s: float) -> None:
        if self.state == 'waiting':
            self.state = 'following'
        elif self.state == 'silent':
            self.state, self._heard_since = 'hearing', now_s

    def contested(self, now_s: float, why: str) -> bool:
        """The commands' sender is in doubt: idle now; True if that is a new trip."""
        was = self.state
        self.state, self.reason, self._heard_since = 'silent', why, None
        self._contested = True
        if was == 'following':
            self.trips += 1
            return True
        return False

    def silence(self, now_s: float) -> str:
        """Why the controller counts as silent now ('' if it does not)."""
        cfg = self.config
        for what, last, limit in (('GearCommand', self._command_s, cfg.command_timeout_s),
                                  ('ControllerHeartbeat', self._heartbeat_s,
                                   cfg.heartbeat_timeout_s)):
            if last is not None and now_s - last > limit:
                return f'no {what} for {now_s - last:.3f} s (limit {limit:g} s)'
        return ''

    def tick(self, now_s: float, spring_angle_rad: float, engaged: int) -> int | None:
        """Once per tick: the gear the rig must command itself now (idle), or None."""
        cfg = self.config
        why = self.silence(now_s)
        if why and self.state in ('following', 'hearing'):
            was = self.state
            self.state, self.reason = 'silent', why
            if was == 'following':
                self.trips += 1
                return cfg.idle_gear
        if (self.state == 'hearing' and self._heard_since is not None
                and now_s - self._heard_since >= cfg.rehear_s):
            self.state, self.reason = 'following', ''
        if engaged == cfg.brake_gear and spring_angle_rad >= cfg.interlock_rad:
            self.interlocks += 1
            return cfg.idle_gear
        return None

    def allow(self, gear: int, spring_angle_rad: float) -> bool:
        """Whether a GearCommand for ``gear`` is taken now (counted if refused)."""
        refused = self.active or (gear == self.config.brake_gear
                                  and spring_angle_rad >= self.config.interlock_rad)
        self.refused_commands += refused
        return not refused

    @property
    def active(self) -> bool:
        """True while the rig holds idle on its own (GearStatus ``Fault``)."""
        return self.state in ('silent', 'hearing')

    def describe(self) -> str:
        """For /diagnostics."""
        text = {'waiting': 'waiting for the controller', 'following': 'following the controller',
                'silent': f'idle on its own: {self.reason}',
                'hearing': f'idle on its own, the controller heard again ({self.reason})'}[
                    self.state]
        return (f'{text}; {self.trips} trips, {self.interlocks} interlock ticks, '
                f'{self.refused_commands} commands refused, interlock at '
                f'{self.config.interlock_rad:.3f} rad')
