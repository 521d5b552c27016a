"""SROS 2, as far as these wheels allow (docs/security.md).

The Fast DDS library of the pip wheels is built without DDS Security, so no secured graph can
run here.  What can be tested is tested:

* **The policy fits the code.**  The HIL graph's nodes run (plant, controller, logger, the
  controller-side bridge, the live view); every topic each one publishes or subscribes and
  every service it offers or calls must be allowed by its profile in
  ``config/sros2/rbla_policy.xml``, read as ``ros2 security generate_artifacts`` reads it.  A
  node that made an endpoint its permissions lack would be refused it under Enforce.  And only
  /mode_controller may publish derailleur/gear; only the plant and the controller-side bridge
  the sensors.
* **The nodes go to their enclaves, and Enforce refuses what it cannot secure.**  With
  ``ROS_SECURITY_ENABLE=true`` and ``Enforce``, a node started by ``node_command`` asks rcl for
  ``/rbla/<executable>``: without that enclave in the keystore rcl refuses to start it, naming
  the directory; with it, this Fast DDS refuses, saying it lacks the security libraries.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess

from conftest import RIG_YAML, ROOT, spin_until
import pytest

from rbla_ros.apps.processes import node_command, NodeProcess
from rbla_ros.middleware.security import allowed_to, expand, load_policy

POLICY = ROOT / 'config' / 'sros2' / 'rbla_policy.xml'
NODES = ('/plant_emulator', '/mode_controller', '/mcap_logger', '/can_bridge', '/live_view')
#: rclpy's four graph queries per node, and the rule each endpoint needs.
QUERIES = {'get_publisher_names_and_types_by_node': 'publish',
           'get_subscriber_names_and_types_by_node': 'subscribe',
           'get_service_names_and_types_by_node': 'reply',
           'get_client_names_and_types_by_node': 'request'}


def test_only_the_controller_may_command_and_only_the_rig_may_sense() -> None:
    profiles = load_policy(POLICY)
    assert set(profiles) == set(NODES)
    assert allowed_to(profiles, 'publish', '/derailleur/gear') == ['/mode_controller']
    assert allowed_to(profiles, 'publish', '/joint_states') == ['/can_bridge', '/plant_emulator']
    assert allowed_to(profiles, 'publish', '/rbla/truth') == ['/plant_emulator']
    assert expand('~/change_state', '/', 'plant_emulator') == '/plant_emulator/change_state'


def test_every_endpoint_of_the_running_graph_is_in_the_policy(ros: object,
                                                              tmp_path: Path) -> None:
    from rclpy.node import Node

    context, executor = ros  # type: ignore[misc]
    procs = [
        NodeProcess(node_command('plant_emulator', params_file=RIG_YAML,
                                 scratch_dir=tmp_path / 'p'), log_path=tmp_path / 'plant.log'),
        NodeProcess(node_command('mode_controller', params_file=RIG_YAML),
                    log_path=tmp_path / 'controller.log'),
        NodeProcess(node_command('mcap_logger', overrides={'output': str(tmp_path / 'bag')},
                                 scratch_dir=tmp_path / 'l'), log_path=tmp_path / 'logger.log'),
        NodeProcess(node_command('can_bridge', overrides={'interface': 'virtual',
                                                          'channel': 'security_test'},
                                 scratch_dir=tmp_path / 'b'), log_path=tmp_path / 'bridge.log'),
        NodeProcess(node_command('live_view', overrides={'port': 0},
                                 scratch_dir=tmp_path / 'v'), log_path=tmp_path / 'live.log'),
    ]
    probe = Node('policy_probe', context=context)
    executor.add_node(probe)
    try:
        def up() -> bool:
            names = {expand(n, ns, '') for n, ns in probe.get_node_names_and_namespaces()}
            return names >= set(NODES)

        assert spin_until(executor, up, 30.0), '\n'.join(p.log()[-500:] for p in procs)
        spin_until(executor, lambda: False, 2.0)  # every endpoint announced (configure)
        profiles = load_policy(POLICY)
        refused = []
        for fqn in NODES:
            ns, name = fqn.rsplit('/', 1)
            for query, rule in QUERIES.items():
                for topic, _ in getattr(probe, query)(name, ns or '/'):
                    if not profiles[fqn].allows(rule, topic):
                        refused.append(f'{fqn} {rule} {topic}')
        assert not refused, refused
    finally:
        NodeProcess.close_all(procs)


@pytest.mark.parametrize('with_enclave', [False, True])
def test_enforce_names_what_stops_a_secured_node_here(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, with_enclave: bool) -> None:
    keystore = tmp_path / 'keystore'
    folder = keystore / 'enclaves' / 'rbla' / 'mode_controller'
    folder.mkdir(parents=True)
    if with_enclave:  # the six files of an enclave; their contents never get read here
        for name in ('identity_ca.cert.pem', 'cert.pem', 'key.pem', 'permissions_ca.cert.pem',
                     'governance.p7s', 'permissions.p7s'):
            (folder / name).write_text('placeholder\n', encoding='utf-8')
    else:
        folder.rmdir()
    monkeypatch.setenv('ROS_SECURITY_ENABLE', 'true')
    monkeypatch.setenv('ROS_SECURITY_STRATEGY', 'Enforce')
    monkeypatch.setenv('ROS_SECURITY_KEYSTORE', str(keystore))
    argv = node_command('mode_controller', params_file=RIG_YAML)
    assert argv[argv.index('--enclave') + 1] == '/rbla/mode_controller'
    done = subprocess.run(argv, capture_output=True, text=True, timeout=60,
                          env=dict(os.environ))
    out = done.stdout + done.stderr
    assert done.returncode != 0, out[-2000:]
    if with_enclave:
        assert "This Fast DDS version doesn't have the security libraries" in out, out[-2000:]
    else:
        assert f"'{keystore}/enclaves/rbla/mode_controller' does not exist" in out, out[-2000:]
