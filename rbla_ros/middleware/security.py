"""SROS 2 on a ROS install: each process's enclave, and what the project's policy allows (pure).

With ``ROS_SECURITY_ENABLE=true`` every node the project starts (``apps.processes.node_command``)
runs in the enclave :func:`enclave` names, ``/rbla/<executable>``; the keystore's permissions
come from ``config/sros2/rbla_policy.xml`` (``ros2 security generate_artifacts``).  This
module reads that policy the way its permissions are made from it (SROS 2's policy format
0.2.0: a ``~`` name is the node's own, a relative one is in the profile's namespace, and
``*`` matches as in a DDS permissions expression), so that a test can hold every endpoint
the running nodes make to it.  docs/security.md says what it protects, and what not.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fnmatch import fnmatchcase
from pathlib import Path
from xml.etree import ElementTree

from rbla_ros.errors import ConfigError

#: The environment switch of ROS 2 security (rcl).
SECURITY_ENABLE = 'ROS_SECURITY_ENABLE'
#: What each kind of endpoint needs in a profile: (element, attribute).
RULES = {'publish': ('topics', 'publish'), 'subscribe': ('topics', 'subscribe'),
         'reply': ('services', 'reply'), 'request': ('services', 'request')}


def enclave(executable: str) -> str:
    """The enclave the project's process ``executable`` runs in."""
    return f'/rbla/{executable}'


def security_enabled(environ: dict[str, str]) -> bool:
    """True if rcl will enable security in a process started with ``environ``."""
    return environ.get(SECURITY_ENABLE, '').lower() == 'true'


def expand(name: str, namespace: str, node: str) -> str:
    """A policy (or ROS) name as a fully qualified one."""
    ns = namespace.rstrip('/')
    if name.startswith('~'):
        return f'{ns}/{node}' + name[1:]
    return name if name.startswith('/') else f'{ns}/{name}'


@dataclass
class Profile:
    """One node's profile: the expressions each rule allows, fully qualified."""

    enclave: str
    namespace: str
    node: str
    allow: dict[str, list[str]] = field(default_factory=dict)

    @property
    def fqn(self) -> str:
        """The node's fully qualified name."""
        return expand(self.node, self.namespace, '')

    def allows(self, rule: str, name: str) -> bool:
        """Whether ``rule`` (publish, subscribe, reply, request) is allowed on ``name``."""
        return any(fnmatchcase(name, pattern) for pattern in self.allow.get(rule, []))


def load_policy(path: str | Path) -> dict[str, Profile]:
    """The profiles of an SROS 2 policy file, by node (fully qualified name).

    Raises:
        ConfigError: naming the file and what is wrong in it.

    """
    try:
        root = ElementTree.parse(path).getroot()
    except (OSError, ElementTree.ParseError) as err:
        raise ConfigError(str(path), f'cannot read the policy: {err}') from err
    if root.tag != 'policy' or root.get('version') != '0.2.0':
        raise ConfigError(str(path), 'is not an SROS 2 policy of version 0.2.0')
    profiles: dict[str, Profile] = {}
    for enc in root.iter('enclave'):
        for prof in enc.iter('profile'):
            ns, node = prof.get('ns'), prof.get('node')
            if not ns or not node:
                raise ConfigError(str(path), f'a profile of {enc.get("path")} lacks ns or node')
            profile = Profile(str(enc.get('path')), ns, node)
            for rule, (element, attribute) in RULES.items():
                profile.allow[rule] = [
                    expand((item.text or '').strip(), ns, node)
                    for group in prof.findall(element) if group.get(attribute) == 'ALLOW'
                    for item in group]
            profiles[profile.fqn] = profile
    return profiles


def allowed_to(profiles: dict[str, Profile], rule: str, name: str) -> list[str]:
    """The nodes whose profile allows ``rule`` on ``name``."""
    return sorted(fqn for fqn, p in profiles.items() if p.allows(rule, name))
