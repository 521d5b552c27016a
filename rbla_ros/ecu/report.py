"""What the plant says on /diagnostics: its level and message from its status values.

Pure, one rule for every timing mode.  ``status`` holds the rig's figures (the rig process's
status line, or the in-process runner's and timing's) and the node adds what only it knows:
its own failure, what it is waiting for, whether the controller is gone, whether Fast DDS's
shared memory is in use, and its slow publishes.
"""

from __future__ import annotations

from collections.abc import Mapping

from rbla_ros.can.failsafe import FAILSAFE_HOLDING, SENDER_FAULT

#: /diagnostics levels (diagnostic_msgs/DiagnosticStatus).
OK, WARN, ERROR = 0, 1, 2


def count(status: Mapping[str, object], key: str) -> int:
    """``status[key]`` as a count (0 if absent)."""
    value = status.get(key, 0)
    return int(value) if isinstance(value, (int, float, str, bool)) else 0


def plant_level(status: Mapping[str, object], *, failure: str, waiting_for: str, lost: bool,
                shared_memory: bool, slow_publishes: int, blocked_max_ms: float,
                lockstep_timeouts: int = 0, inactive: bool = False) -> tuple[int, str]:
    """The level and the message.

    WARN for skipped steps, refused gear commands, limit events, a lost controller, the rig's
    fail-safe holding idle, lock-step time-outs, rows the ring dropped, or a wall-time plant
    on Fast DDS's shared memory (which can block a publish 333 ms); ERROR for a failure (the
    rig's loop or a node thread died) and for a second GearCommand sender on the rig's bus
    (``can_sender_fault``: refused, or the rig cannot tell the senders apart and idles).
    """
    holding = bool(status.get(FAILSAFE_HOLDING, False))
    trouble = any(count(status, k) for k in ('skipped_steps', 'rejected_gear_commands',
                                               'limit_events', 'ring_overflows')) or lost \
        or shared_memory or lockstep_timeouts or holding
    level = WARN if trouble else OK
    if failure:
        return ERROR, failure
    sender = str(status.get(SENDER_FAULT, '') or '')
    if sender and not inactive:
        return ERROR, f'rig CAN: {sender}'
    if inactive:
        message = 'inactive (lifecycle): the derailleur idle, nothing published'
    elif waiting_for:
        message = waiting_for
    elif status.get('finished'):
        message = 'cycle complete'
    elif holding:
        message = f'rig fail-safe: {str(status.get("can_failsafe", "")).split(";")[0]}'
    elif lost:
        message = 'no controller: running on the last gear'
    else:
        message = 'running' if not trouble else 'running with faults (see values)'
    if shared_memory:
        message += ('; DDS uses Fast DDS shared memory, which can block a publish 333 ms '
                    '(use the UDPv4 loopback profile: docs/running.md)')
    if slow_publishes:
        message += (f'; {slow_publishes} DDS publish(es) blocked over one sample period, the '
                    f'longest {blocked_max_ms:.0f} ms, collections excluded (middleware_stalls)')
    return level, message
