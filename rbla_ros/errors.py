"""The package's one error tree: every failure rbla_ros raises on purpose is one of these.

RblaError
ConfigError (also a ValueError): a parameter; ProfileError: the operator profile
BagError: a bag file
FrameError: a CAN frame or lock-step message, with its ``kind``
InjectedFaultError: a fault injected on purpose
"""

from __future__ import annotations

import math
import os
import time


class RblaError(Exception):
    """Base class of every error that rbla_ros raises on purpose."""


class ConfigError(RblaError, ValueError):
    """A parameter or a set of parameters is invalid.

    The message always starts with the name of the offending parameter, so that a node can
    refuse to start with a line that tells the user what to fix.
    """

    def __init__(self, name: str, problem: str) -> None:
        self.name = name
        self.problem = problem
        super().__init__(f'{name}: {problem}')


class ProfileError(ConfigError):
    """The scripted operator profile is malformed."""


class BagError(RblaError):
    """A bag that cannot be written or read; the message names the file and the problem."""


class FrameError(RblaError):
    """A CAN frame or lock-step message that must not be acted on.

    ``kind`` is what the diagnostics count it as (``crc``, ``counter``, ``range``, ...).
    """

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


class InjectedFaultError(RblaError):
    """A fault injected on purpose (``RBLA_FAIL_THREAD``): how a thread's death is shown."""


#: ``NAME:DELAY_S``: the thread called NAME raises InjectedFaultError DELAY_S after it started.
FAIL_THREAD_ENV = 'RBLA_FAIL_THREAD'


def injected_fault(name: str) -> float | None:
    """After how many seconds thread ``name`` must fail, or None (the usual case)."""
    spec = os.environ.get(FAIL_THREAD_ENV, '')
    target, _, delay = spec.partition(':')
    if not spec or target != name:
        return None
    return float(delay or 0.0)


def check_injected(name: str, started_s: float, delay_s: float | None) -> None:
    """Raise InjectedFaultError in ``name`` once ``delay_s`` passed since ``started_s``."""
    if delay_s is not None and time.monotonic() - started_s >= delay_s:
        raise InjectedFaultError(f'{FAIL_THREAD_ENV} asked thread {name} to fail')


def check_number(name: str, value: float, *, minimum: float, strict: bool = True) -> None:
    """Require a finite ``value`` above ``minimum`` (or at least it, with ``strict=False``).

    Raises:
        ConfigError: naming ``name``, the bound and the value.

    """
    ok = math.isfinite(value) and (value > minimum if strict else value >= minimum)
    if not ok:
        relation = '>' if strict else '>='
        raise ConfigError(name, f'must be a finite number {relation} {minimum:g}, got {value}')
