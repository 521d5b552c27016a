"""The network rule, proven on the running nodes, not assumed from the environment.

* On the project's default DDS set-up (the UDPv4 loopback profile) a plant and a controller
  bind every UDP socket to 127.0.0.1 and map no Fast DDS shared memory.  The sockets are read
  with ``ss`` (iproute2, the kernel's own socket table by process), the segments from
  /proc/PID/maps, and each node's /diagnostics must say the same.
* On ``LOCALHOST`` (rmw_fastrtps's own shared-memory transport) the wall-time plant WARNs and
  names the shared memory, and its sockets are seen bound to the wildcard address.
* Inside a network namespace with only ``lo`` up the plant and the controller still run the rig
  loop: the controller's brake command reaches the plant and comes back as the engaged gear.
"""

from __future__ import annotations

import ipaddress
import json
import os
from pathlib import Path
import re
import subprocess
import sys
import time

from conftest import RIG_YAML, ROOT, skip_bus_test
import pytest

from rbla_ros.apps.processes import netns_unavailable, node_command, NodeProcess

#: The rig's brake gear (config/rig.yaml: gears 0 brake, 1 idle, 2 launch).
BRAKE = 0


def udp_sockets(pid: int) -> list[str]:
    """Local addresses of ``pid``'s UDP sockets, as ``ss`` reports them."""
    out = subprocess.run(['ss', '-H', '-uanp'], capture_output=True, text=True, check=True,
                         timeout=10).stdout
    found = []
    for line in out.splitlines():
        if re.search(rf'pid={pid},', line):
            local = line.split()[3]  # State Recv-Q Send-Q Local:Port Peer:Port Process
            found.append(local.rsplit(':', 1)[0].strip('[]').split('%')[0])
    return found


def shm_files(pid: int) -> set[str]:
    text = Path(f'/proc/{pid}/maps').read_text()
    return {line.split()[-1] for line in text.splitlines() if '/dev/shm/fast' in line}


def _diagnostics(env: dict[str, str] | None, tmp_path: Path, seconds: float
                 ) -> tuple[dict[str, dict[str, str]], dict[str, str], dict[str, list[str]],
                            dict[str, set[str]]]:
    """Run a wall-time plant and a controller; what /diagnostics said last, each node's level
    and message, and each process's UDP sockets and shared-memory files at the end."""
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    node = Node('network_probe', context=context)
    executor.add_node(node)
    values: dict[str, dict[str, str]] = {}
    levels: dict[str, str] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for s in msg.status:
            name = s.name.rsplit('/', 1)[-1]
            values[name] = {kv.key: kv.value for kv in s.values}
            levels[name] = f'{int.from_bytes(s.level, "little")} {s.message}'

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)
    try:
        with NodeProcess(node_command('mode_controller', params_file=RIG_YAML),
                         log_path=tmp_path / 'controller.log', env=env) as ctl, \
                NodeProcess(node_command('plant_emulator', params_file=RIG_YAML),
                            log_path=tmp_path / 'plant.log', env=env) as plant:
            # At least ``seconds``, and until both nodes have reported (a reader can match a
            # new participant's writers up to 3 s late: Fast DDS re-announces every 3 s).
            start = time.monotonic()
            while time.monotonic() - start < 30 and (
                    time.monotonic() - start < seconds
                    or not {'plant_emulator', 'mode_controller'} <= set(values)):
                executor.spin_once(timeout_sec=0.05)
            sockets = {'plant_emulator': udp_sockets(plant.process.pid),
                       'mode_controller': udp_sockets(ctl.process.pid)}
            shm = {'plant_emulator': shm_files(plant.process.pid),
                   'mode_controller': shm_files(ctl.process.pid)}
            assert plant.alive() and ctl.alive(), plant.log() + ctl.log()
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return values, levels, sockets, shm


def test_on_the_default_profile_every_socket_is_loopback(tmp_path: Path) -> None:
    from conftest import DDS

    assert DDS.kind == 'profile', DDS.describe()  # what the suite runs on unless told
    values, levels, sockets, shm = _diagnostics(None, tmp_path, 6.0)
    for name in ('plant_emulator', 'mode_controller'):
        assert sockets[name], f'{name}: no UDP socket seen'
        for address in sockets[name]:
            assert ipaddress.ip_address(address).is_loopback, (name, sockets[name])
        assert shm[name] == set(), (name, shm[name])
        said = values[name]
        assert said['dds_transports'] == 'UDP loopback', said
        assert said['dds_shm_segments'] == '0' and said['dds_udp_non_loopback'] == 'none'
        assert int(said['dds_udp_sockets']) == len(sockets[name]), (said, sockets[name])
    assert 'shared memory' not in levels['plant_emulator']


def test_on_localhost_shared_memory_is_seen_and_the_wall_plant_warns(tmp_path: Path) -> None:
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'FASTRTPS_DEFAULT_PROFILES_FILE': ''}
    values, levels, sockets, shm = _diagnostics(env, tmp_path, 6.0)
    plant = values['plant_emulator']
    assert shm['plant_emulator'], 'no shared-memory file mapped under LOCALHOST'
    assert int(plant['dds_shm_segments']) >= 1
    assert plant['dds_transports'].startswith('shared memory + UDP'), plant
    # rmw_fastrtps binds its UDPv4 transport to the wildcard under LOCALHOST.
    assert any(not ipaddress.ip_address(a).is_loopback for a in sockets['plant_emulator'])
    level, _, message = levels['plant_emulator'].partition(' ')
    assert level == '1' and 'Fast DDS shared memory' in message, levels['plant_emulator']


def _inside() -> dict[str, object]:
    """Inside the namespace: the plant and the controller; the engaged gear the plant reports."""
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import UInt8

    from rbla_ros.nodes.common import LATCHED_QOS, STATE_QOS

    # /proc/net/dev is the namespace's own (sysfs, unless remounted, still shows the host's).
    links = sorted(line.split(':')[0].strip()
                   for line in Path('/proc/self/net/dev').read_text().splitlines()[2:])
    scratch = Path(sys.argv[3])
    rclpy.init()
    node = Node('netns_probe')
    engaged: list[float] = []
    commanded: list[int] = []
    node.create_subscription(JointState, 'joint_states',
                             lambda m: engaged.append(m.position[-1]), STATE_QOS)
    node.create_subscription(UInt8, 'derailleur/gear', lambda m: commanded.append(m.data),
                             LATCHED_QOS)
    with NodeProcess(node_command('mode_controller', params_file=RIG_YAML),
                     log_path=scratch / 'controller.log') as ctl, \
            NodeProcess(node_command('plant_emulator', params_file=RIG_YAML, overrides={
                'wait_for_controller': True, 'start_subscribers': 2}, scratch_dir=scratch),
                log_path=scratch / 'plant.log') as plant:
        # The plant waits for this probe too: it sees the run from t = 0 (a probe that matched
        # late saw one sample, in a fresh-clone repeat).
        # The command comes before the engagement, but one spin_once serves one callback, and
        # at 200 Hz joint_states can be served first: wait for both (a loaded run stopped on
        # the engagement with the command still unserved).
        end = time.monotonic() + 25
        while time.monotonic() < end and not (BRAKE in engaged and BRAKE in commanded):
            rclpy.spin_once(node, timeout_sec=0.05)
        alive = plant.alive() and ctl.alive()
    rclpy.try_shutdown()
    return {'links': links, 'samples': len(engaged), 'commanded': sorted(set(commanded)),
            'brake_engaged': BRAKE in engaged, 'alive': alive,
            'dds': os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '')}


def test_plant_and_controller_run_in_a_namespace_with_only_lo(tmp_path: Path) -> None:
    reason = netns_unavailable()
    if reason:
        skip_bus_test('netns', reason)
    out = tmp_path / 'inside.json'
    command = ['unshare', '-n', 'bash', '-c', 'ip link set lo up && exec "$@"', 'bash',
               sys.executable, __file__, 'inside', str(out), str(tmp_path)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=90,
                          env=dict(os.environ, PYTHONPATH=os.pathsep.join(
                              [str(ROOT), str(ROOT / 'test')])))
    assert done.returncode == 0, done.stdout + done.stderr
    result = json.loads(out.read_text())
    assert result['links'] == ['lo'], result
    assert result['dds'] == 'SYSTEM_DEFAULT', result
    assert result['alive'] and result['brake_engaged'], result
    assert BRAKE in result['commanded'] and result['samples'] > 100, result


#: A subscriber in a process of its own: a reliable reader that acknowledges what it gets.
ACK_READER = """
import rclpy
from std_msgs.msg import Float64
from rbla_ros.nodes.common import prepare_environment, STATE_QOS
prepare_environment()
rclpy.init()
node = rclpy.create_node('ack_reader')
node.create_subscription(Float64, 'ack_probe', lambda msg: None, STATE_QOS)
try:
    rclpy.spin(node)
except BaseException:
    pass
"""


def test_on_the_default_profile_readers_acknowledge_within_a_heartbeat(
        ros: tuple[object, object], tmp_path: Path) -> None:
    """The profile's reliable writers heartbeat every 50 ms (Fast DDS's default is 3 s).

    A reader acknowledges on a heartbeat, and a node that exits when it is done waits for its
    readers' acknowledgements first (``wait_for_all_acked``): a plant's exit used to wait 2.5-3
    s for them.  Five messages 0.3 s apart are each acknowledged within 1 s.  With the 3 s
    heartbeat at most three of the five can be: the five waits and pauses last at most 6.5 s,
    so at most three heartbeats fall in them.
    """
    from rclpy.duration import Duration
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from rbla_ros.nodes.common import STATE_QOS

    context, _ = ros
    reader = NodeProcess([sys.executable, '-c', ACK_READER], log_path=tmp_path / 'reader.log')
    node = Node('ack_writer', context=context)  # type: ignore[arg-type]
    try:
        pub = node.create_publisher(Float64, 'ack_probe', STATE_QOS)
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert pub.get_subscription_count() == 1, reader.log()
        acked = []
        for k in range(5):
            pub.publish(Float64(data=float(k)))
            acked.append(pub.wait_for_all_acked(Duration(seconds=1.0)))
            time.sleep(0.3)
        assert acked == [True] * 5, acked
    finally:
        node.destroy_node()
        reader.close()


if __name__ == '__main__' and sys.argv[1] == 'inside':
    Path(sys.argv[2]).write_text(json.dumps(_inside()))
elif __name__ == '__main__':
    pytest.main([__file__])
