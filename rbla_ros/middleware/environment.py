"""The DDS environment every process of the project starts with, unless the user chose one.

Fast DDS's shared-memory transport can freeze a process for a third of a second: its port health
check sleeps ``healthy_check_timeout_ms / 3`` = 333 ms holding the participant's send lock, and
rclpy holds the GIL through ``publish()`` (docs/timing.md has the trace).  rmw_fastrtps (jazzy,
``rmw_fastrtps_shared_cpp/src/participant.cpp``) appends that transport itself under
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, after any XML profile; under ``SYSTEM_DEFAULT`` it
leaves the transports to the profile.  So the default here is ``SYSTEM_DEFAULT`` with the
package's UDPv4 loopback profile (``config/fastdds_loopback.xml``): one UDPv4 transport on
``lo``, unicast locators and initial peer 127.0.0.1, no multicast anywhere.

The user's choice wins: if ``ROS_AUTOMATIC_DISCOVERY_RANGE``, ``FASTRTPS_DEFAULT_PROFILES_FILE``
or ``ROS_LOCALHOST_ONLY`` is set, nothing is changed (with a profile of the user's and no range,
the range is ``SYSTEM_DEFAULT``, so that the profile governs).  If the package's profile cannot
be found the fall-back is ``LOCALHOST``, never ``SYSTEM_DEFAULT`` without a profile: that
would multicast on every interface.  ``python -m rbla_ros.middleware.environment`` prints the
choice as shell ``export`` lines (``.ci/run`` uses it).
"""

from __future__ import annotations

from collections.abc import Mapping, MutableMapping
from dataclasses import dataclass, field
import os
from pathlib import Path
import sys

from rbla_ros.errors import ConfigError
from rbla_ros.params.paths import config_file

#: The package's UDPv4 loopback profile, a file in config/.
PROFILE_NAME = 'fastdds_loopback.xml'
RANGE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
PROFILE = 'FASTRTPS_DEFAULT_PROFILES_FILE'
LOCALHOST_ONLY = 'ROS_LOCALHOST_ONLY'
#: Variables that would add transports or peers behind the profile's back.
CONFLICTING = ('ROS_LOCALHOST_ONLY', 'FASTDDS_BUILTIN_TRANSPORTS', 'ROS_STATIC_PEERS')


@dataclass(frozen=True)
class DdsChoice:
    """The variables to set and to remove, and why, in one line."""

    kind: str  # 'profile', 'localhost' (fall-back) or 'user'
    set: dict[str, str] = field(default_factory=dict)
    unset: tuple[str, ...] = ()
    reason: str = ''

    def apply(self, env: MutableMapping[str, str]) -> None:
        """Make ``env`` (``os.environ`` or a child's environment) follow this choice."""
        for name in self.unset:
            env.pop(name, None)
        env.update(self.set)

    def describe(self) -> str:
        """One line for a log: the range and the profile."""
        return self.reason


def _profile() -> Path | None:
    try:
        return config_file(PROFILE_NAME)
    except ConfigError:
        return None


def choose(env: Mapping[str, str], profile: Path | None | str = 'find') -> DdsChoice:
    """What to do to ``env``; ``profile`` is the package's profile (found if not given)."""
    ours = env.get(PROFILE, '')
    if (ours and Path(ours).name == PROFILE_NAME and env.get(RANGE) == 'SYSTEM_DEFAULT'
            and not any(env.get(name) for name in CONFLICTING)):
        return DdsChoice('profile', {RANGE: 'SYSTEM_DEFAULT', PROFILE: ours}, CONFLICTING,
                         f'{RANGE}=SYSTEM_DEFAULT with the UDPv4 loopback profile {ours}')
    if env.get(RANGE) or env.get(PROFILE) or env.get(LOCALHOST_ONLY):
        chosen = {RANGE: env.get(RANGE, '')} if env.get(RANGE) else {}
        if not env.get(RANGE) and env.get(PROFILE) and not env.get(LOCALHOST_ONLY):
            chosen = {RANGE: 'SYSTEM_DEFAULT'}  # the user's profile governs the transports
        return DdsChoice('user', chosen, (), "the user's DDS settings: "
                         + ', '.join(f'{k}={env.get(k)}' for k in (RANGE, PROFILE, LOCALHOST_ONLY)
                                     if env.get(k)))
    path = _profile() if profile == 'find' else (Path(profile) if profile else None)
    if path is None or not path.is_file():
        return DdsChoice('localhost', {RANGE: 'LOCALHOST'}, (),
                         f'{RANGE}=LOCALHOST: the UDPv4 loopback profile {PROFILE_NAME} was not '
                         'found (Fast DDS shared memory is in use: it can stall a process 333 ms)')
    return DdsChoice('profile', {RANGE: 'SYSTEM_DEFAULT', PROFILE: str(path)}, CONFLICTING,
                     f'{RANGE}=SYSTEM_DEFAULT with the UDPv4 loopback profile {path}')


def prepare(env: MutableMapping[str, str] | None = None) -> DdsChoice:
    """Apply :func:`choose` to ``env`` (``os.environ`` by default) and return the choice.

    Idempotent: once applied, the variables it set make the next call a 'user' choice that
    changes nothing.
    """
    target = os.environ if env is None else env
    choice = choose(target)
    choice.apply(target)
    return choice


def main(argv: list[str] | None = None) -> int:
    """Print the choice for this environment as shell lines (``eval "$(python -m ...)"``)."""
    import shlex

    choice = choose(os.environ)
    for name in choice.unset:
        print(f'unset {name}')
    for name, value in choice.set.items():
        print(f'export {name}={shlex.quote(value)}')
    print(f'echo {shlex.quote("DDS: " + choice.describe())} >&2')
    return 0


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))
