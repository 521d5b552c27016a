"""CAN scenarios that must run inside a network namespace (udp_multicast between processes).

    unshare -n bash -c 'ip link set lo up; ip link set lo multicast on; \
        ip route add 239.0.0.0/8 dev lo; exec python test/can_scenarios.py SCENARIO OUT.json'

test/test_can_bridge.py makes the namespace and runs this; each scenario writes its findings
as JSON for the test to assert on.
"""

from __future__ import annotations

import json
from pathlib import Path
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

GROUP = '239.74.163.2'
CAN_ARGS = {'interface': 'udp_multicast', 'channel': GROUP}


def listener() -> dict[str, object]:
    """A rig-side bridge fed by this process; a plain python-can receiver decodes its frames."""
    import can
    import cantools
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, UInt8

    from rbla_ros.nodes.common import LATCHED_QOS, STATE_QOS
    from rbla_ros.nodes.processes import node_command, NodeProcess

    db = cantools.database.load_file(str(ROOT / 'config' / 'rbla_rig.dbc'))
    bus = can.Bus(**CAN_ARGS)
    scratch = Path(tempfile.mkdtemp())
    bridge = NodeProcess(node_command('can_bridge', overrides={'side': 'rig', **CAN_ARGS},
                                      scratch_dir=scratch), log_path=scratch / 'bridge.log')
    rclpy.init()
    node = Node('can_source')
    js = node.create_publisher(JointState, 'joint_states', STATE_QOS)
    demand = node.create_publisher(Float64, 'demand', STATE_QOS)
    engaged = node.create_publisher(UInt8, 'derailleur/engaged', LATCHED_QOS)
    deadline = time.monotonic() + 20
    while js.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.5)
    sent = []
    demand.publish(Float64(data=-1.5))
    engaged.publish(UInt8(data=2))
    time.sleep(0.2)
    for i in range(50):
        msg = JointState(name=['axle', 'spring', 'handle'],
                         position=[0.1 * i, 0.05 * i, 0.1 * i],
                         velocity=[0.3 * i, -0.01 * i, 0.3 * i],
                         effort=[0.02 * i, 1.5 * i, 0.01 * i])
        msg.header.stamp.sec, msg.header.stamp.nanosec = 100, i * 1_000_000
        js.publish(msg)
        sent.append([0.1 * i, 0.05 * i, 0.3 * i, -0.01 * i, 0.02 * i, 1.5 * i, 0.01 * i])
        time.sleep(0.005)
    got: dict[str, list[dict[str, float]]] = {}
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        frame = bus.recv(timeout=0.1)
        if frame is None:
            continue
        try:
            message = db.get_message_by_frame_id(frame.arbitration_id)
        except KeyError:
            continue
        got.setdefault(message.name, []).append(
            {k: float(v) for k, v in message.decode(frame.data).items()})
    bridge.close()
    bus.shutdown()
    rclpy.try_shutdown()
    return {'sent': sent, 'got': got, 'log': bridge.log()}


SCENARIOS = {'listener': listener}


def bad_frames() -> dict[str, object]:
    """A controller-side bridge gets valid samples and one frame of each bad class."""
    import can
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from rbla_ros.can_codec import CanCodec, encode_state, RigState
    from rbla_ros.nodes.common import STATE_QOS
    from rbla_ros.nodes.processes import node_command, NodeProcess

    codec = CanCodec(ROOT / 'config' / 'rbla_rig.dbc')
    bus = can.Bus(**CAN_ARGS)
    scratch = Path(tempfile.mkdtemp())
    bridge = NodeProcess(node_command('can_bridge', overrides={
        'side': 'controller', 'rx_timeout_s': 5.0, 'diagnostics_period_s': 0.2, **CAN_ARGS},
        scratch_dir=scratch), log_path=scratch / 'bridge.log')
    rclpy.init()
    node = Node('can_sink')
    speeds: list[float] = []
    diag: dict[str, str] = {}
    node.create_subscription(JointState, 'joint_states',
                             lambda m: speeds.append(m.velocity[0]), STATE_QOS)
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diag.update(
        {kv.key: kv.value for s in m.status if 'can_bridge' in s.name for kv in s.values}), 10)

    def send(frame_id: int, data: bytes, **kwargs: object) -> None:
        bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False,
                             **kwargs))  # type: ignore[arg-type]
        time.sleep(0.002)

    def sample(counter: int, speed: float) -> list[tuple[int, bytes]]:
        state = RigState(speed, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, counter * 1000)
        return [(f.frame_id, f.data) for f in encode_state(codec, state, counter)]

    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and not diag:
        rclpy.spin_once(node, timeout_sec=0.05)
    for counter in range(5):
        for frame_id, data in sample(counter, 1.0 + counter):
            send(frame_id, data)
    bad = sample(5, 111.11)
    crc = bytearray(bad[0][1])
    crc[2] ^= 0xFF  # the AxleSpeed bytes: the CRC no longer matches
    send(bad[0][0], bytes(crc))
    for frame_id, data in sample(4, 222.22):  # counter 4 again: repeated
        send(frame_id, data)
    send(bad[0][0], bad[0][1][:7])  # DLC 7 for an 8-byte frame
    send(0x555, bytes(8))  # not in the DBC
    send(0x0, bytes(8), is_error_frame=True)
    for counter in range(6, 14):
        for frame_id, data in sample(counter, 10.0 + counter):
            send(frame_id, data)
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    bridge.close()
    bus.shutdown()
    rclpy.try_shutdown()
    return {'speeds': speeds, 'diag': diag, 'log': bridge.log()}


SCENARIOS['bad_frames'] = bad_frames

if __name__ == '__main__':
    result = SCENARIOS[sys.argv[1]]()
    Path(sys.argv[2]).write_text(json.dumps(result), encoding='utf-8')
