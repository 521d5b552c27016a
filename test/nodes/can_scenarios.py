"""CAN scenarios that must run inside a network namespace (udp_multicast between processes).

    unshare -n bash -c "$NETNS_SETUP" bash python test/nodes/can_scenarios.py SCENARIO OUT.json

(``rbla_ros.apps.processes.netns_command``: ``lo`` up for DDS, and the udp_multicast CAN bus on
a veth link of its own, ``CAN_LINK``.)

test/nodes/test_can_bridge.py makes the namespace and runs this; each scenario writes its findings
as JSON for the test to assert on.
"""

from __future__ import annotations

import json
from pathlib import Path
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[2]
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

    from rbla_ros.apps.processes import node_command, NodeProcess
    from rbla_ros.nodes.common import LATCHED_QOS, STATE_QOS

    db = cantools.database.load_file(str(ROOT / 'config' / 'rbla_rig.dbc'))
    bus = can.Bus(**CAN_ARGS)
    # Received in a thread from the start: a socket left unread for the whole run overflows.
    reader = can.BufferedReader()
    notifier = can.Notifier(bus, [reader])
    scratch = Path(tempfile.mkdtemp())
    raw_log = scratch / 'raw.log'
    bridge = NodeProcess(node_command('can_bridge', overrides={
        'side': 'rig', 'raw_log': str(raw_log), 'heartbeat_period_s': 0.05, **CAN_ARGS},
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
    frames: list[list[object]] = []
    time.sleep(1.0)
    code = bridge.close()  # stopped first, so the listener has heard all that it logged
    time.sleep(0.3)
    notifier.stop()
    while (frame := reader.get_message(timeout=0.0)) is not None:
        frames.append([frame.arbitration_id, frame.data.hex()])
        try:
            message = db.get_message_by_frame_id(frame.arbitration_id)
        except KeyError:
            continue
        got.setdefault(message.name, []).append(
            {k: float(v) for k, v in message.decode(frame.data, decode_choices=False).items()})
    bus.shutdown()
    rclpy.try_shutdown()
    # The bridge's raw log, read back with python-can's own candump reader.
    logged = [[m.arbitration_id, m.data.hex()] for m in can.LogReader(str(raw_log))]
    return {'sent': sent, 'got': got, 'frames': frames, 'logged': logged,
            'raw_log_head': raw_log.read_text(encoding='utf-8').splitlines()[:3],
            'exit_code': code, 'log': bridge.log()}


SCENARIOS = {'listener': listener}


def bad_frames() -> dict[str, object]:
    """A controller-side bridge gets valid samples and one frame of each bad class."""
    import can
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from rbla_ros.apps.processes import node_command, NodeProcess
    from rbla_ros.can.codec import CanCodec, encode_state, RigState
    from rbla_ros.nodes.common import STATE_QOS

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


def hil() -> dict[str, object]:
    """The rig profile direct, then over CAN (plant ⇄ bus ⇄ can_bridge ⇄ mode_controller, two ROS
    domains joined only by the bus), then over CAN again with the emulated rig killed mid-brake.

    One attempt each, at the controller's default 15 ms staleness limit.
    """
    import signal

    from diagnostic_msgs.msg import DiagnosticArray

    from rbla_ros.apps.monitor import monitor_session, spin_until
    from rbla_ros.apps.processes import node_command, NodeProcess
    from rbla_ros.apps.rig_demo import CanHop, IncompleteRunError, node_figures, run_spring
    from rbla_ros.evaluation.analysis import brake_torque_line, summarize
    from rbla_ros.params.specs import build_rig, load_params_file, PLANT_PARAMS

    rig_yaml = str(ROOT / 'config' / 'rig.yaml')
    k = {'spring_stiffness_n_per_mm': 0.72}
    values = load_params_file(rig_yaml, 'plant_emulator', PLANT_PARAMS)
    values.update(k)  # type: ignore[arg-type]
    config = build_rig(values)
    scratch = Path(tempfile.mkdtemp())
    hop = CanHop.for_here('udp_multicast', GROUP)
    out: dict[str, object] = {}

    def figures(run: object) -> dict[str, object]:
        rec = run.recording  # type: ignore[attr-defined]
        s = summarize(rec, config)
        line = brake_torque_line(rec)
        t0 = float(rec.t_s[0])
        nodes = node_figures(run.processes)  # type: ignore[attr-defined]
        return {'stored_j': s.stored_j, 'released_j': s.released_j,
                'kinetic_gain_j': s.kinetic_gain_j, 'operator_work_j': s.operator_work_brake_j,
                'offset_nm': line.offset_nm, 'slope_nm_per_rad': line.slope_nm_per_rad,
                'predicted_slope': run.predicted_slope,  # type: ignore[attr-defined]
                'gears': [(t - t0, g) for t, g in run.gear_events],  # type: ignore[attr-defined]
                'engaged': [(t - t0, g) for t, g in run.engaged_events],  # type: ignore
                'samples': len(rec.t_s), 'nodes': nodes}

    # The monitor times gear events by their arrival: it is scheduled as the demo's is.
    with monitor_session('hil_monitor', realtime_priority=40) as (context, monitor, executor):
        statuses: dict[str, dict[str, str]] = {}
        monitor.create_subscription(DiagnosticArray, '/diagnostics', lambda m: statuses.update(
            {s.name: {'message': s.message, **{kv.key: kv.value for kv in s.values}}
             for s in m.status}), 10)
        for name, via in (('direct', None), ('can', hop)):
            try:
                out[name] = figures(run_spring(0.72, params_file=rig_yaml,
                                               out_dir=scratch / name, context=context,
                                               monitor=monitor, executor=executor, hop=via))
            except IncompleteRunError as err:  # judged by the test, with the nodes' figures
                out[name] = {'incomplete': str(err), 'nodes': err.nodes}
            # The controller's WARN on each idle for lateness: where the newest sample's time
            # went and, for an overrun, its thread's time (the evidence a red run carries).
            out[name]['idle_lines'] = [
                line.strip()[-400:] for log in sorted((scratch / name).rglob('*.log'))
                for line in log.read_text(encoding='utf-8', errors='replace').splitlines()
                if 'derailleur to idle: ' in line and ('stale' in line or 'overrun' in line)]
            time.sleep(1.0)
        monitor.reset()
        statuses.clear()
        tag = scratch / 'killed'
        # Diagnostics every 0.1 s: the counts just before the kill are then at most 0.1 s old.
        controller = NodeProcess(node_command('mode_controller', params_file=rig_yaml,
                                              overrides={**k, 'diagnostics_period_s': 0.1},
                                              scratch_dir=tag),
                                 log_path=tag / 'ctl.log')
        bridge, plant = hop.processes(tag, 'k', params_file=rig_yaml, plant_overrides={
            **k, 'wait_for_controller': True, 'start_subscribers': 2})
        procs = [controller, bridge, plant]
        try:
            # The counts before the kill are the baseline: wait until one has arrived (the
            # monitor can match the controller's /diagnostics writer seconds after its gear
            # writer when discovery traffic is lost on a busy host).
            spin_until(executor, context, procs, monitor,
                       lambda: bool(monitor.gear_commands) and monitor.gear_commands[-1][1] == 0
                       and monitor.rows[-1][0] - monitor.rows[0][0] > 3.0
                       and 'stale_streams' in statuses.get('rbla_ros: /mode_controller', {}),
                       startup_timeout_s=30.0, timeout_s=60)
            before = dict(statuses.get('rbla_ros: /mode_controller', {}))
            killed_at = time.time()
            plant.close(signal.SIGKILL)
            count = len(monitor.rows)
            end = time.monotonic() + 1.5
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.01)
            last_rx = max(t for t, *_ in monitor.rows[count - 1:])
            control = statuses.get('rbla_ros: /mode_controller', {})
            out['killed'] = {
                'samples_after_kill': len(monitor.rows) - count,
                'last_stamp_after_kill_s': last_rx - killed_at,
                'gears_after_kill': [(t - killed_at, g)
                                     for t, g in monitor.gear_commands if t > killed_at],
                'stale_streams': int(control.get('stale_streams', -1)),
                'own_overruns': int(control.get('own_overruns', -1)),
                'stale_streams_before_kill': int(before.get('stale_streams', -1)),
                'own_overruns_before_kill': int(before.get('own_overruns', -1)),
            }
        finally:
            for p in procs:
                p.close()
    return out


SCENARIOS['hil'] = hil


def reconnect() -> dict[str, object]:
    """Two controller-side bridges: one on a SocketCAN interface that does not exist, one on
    udp_multicast whose CAN link is taken down for a second while samples flow, then brought up
    (DDS, on ``lo``, carries on: the bridge's ERROR must reach this observer)."""
    import subprocess
    import threading

    import can
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    import yaml

    from rbla_ros.apps.processes import CAN_LINK, CAN_LINK_UP, node_command, NodeProcess
    from rbla_ros.can.codec import CanCodec, encode_state, RigState
    from rbla_ros.nodes.common import STATE_QOS

    codec = CanCodec(ROOT / 'config' / 'rbla_rig.dbc')
    scratch = Path(tempfile.mkdtemp())
    common = {'side': 'controller', 'reconnect_min_s': 0.05, 'reconnect_max_s': 0.4,
              'heartbeat_period_s': 0.02, 'rx_timeout_s': 0.2, 'diagnostics_period_s': 0.1}
    procs = []
    for name, bus_args in (('can_bridge_nosuch', {'interface': 'socketcan',
                                                  'channel': 'nosuch0'}),
                           ('can_bridge_udp', CAN_ARGS)):
        params = scratch / f'{name}.yaml'
        params.write_text(yaml.safe_dump({'/**': {'ros__parameters': {**common, **bus_args}}}),
                          encoding='utf-8')
        argv = node_command('can_bridge') + ['--params-file', str(params),
                                             '-r', f'__node:={name}']
        procs.append(NodeProcess(argv, log_path=scratch / f'{name}.log'))
    rclpy.init()
    node = Node('can_reconnect_probe')
    stamps: list[float] = []
    diag: dict[str, list[tuple[float, int, str, dict[str, str]]]] = {}
    node.create_subscription(JointState, 'joint_states',
                             lambda m: stamps.append(time.monotonic()), STATE_QOS)

    def on_diag(m: DiagnosticArray) -> None:
        for s in m.status:
            diag.setdefault(s.name.rsplit('/', 1)[-1], []).append(
                (time.monotonic(), int.from_bytes(s.level, 'little'), s.message,
                 {kv.key: kv.value for kv in s.values}))

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)
    bus = can.Bus(**CAN_ARGS)
    running = True

    def feed() -> None:
        counter = 0
        while running:
            state = RigState(1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, counter * 5000)
            for f in encode_state(codec, state, counter % 16):
                try:
                    bus.send(can.Message(arbitration_id=f.frame_id, data=f.data,
                                         is_extended_id=False))
                except (can.CanError, OSError):
                    pass  # the loopback is down: the bridge is what is under test
            counter += 1
            time.sleep(0.005)

    def spin(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.02)

    feeder = threading.Thread(target=feed, daemon=True)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and len(diag) < 2:
        rclpy.spin_once(node, timeout_sec=0.05)
    feeder.start()
    spin(1.5)
    down_at = time.monotonic()
    subprocess.run(['ip', 'link', 'set', CAN_LINK, 'down'], check=True)
    spin(1.0)
    up_at = time.monotonic()
    subprocess.run(CAN_LINK_UP, shell=True, check=True)
    spin(2.5)
    running = False
    feeder.join()
    alive = [p.alive() for p in procs]
    codes = [p.close() for p in procs]
    bus.shutdown()
    rclpy.try_shutdown()
    return {'down_at': down_at, 'up_at': up_at, 'stamps': stamps, 'diag': diag, 'alive': alive,
            'codes': codes, 'log': '\n'.join(p.log() for p in procs)}


SCENARIOS['reconnect'] = reconnect

def stalled_node() -> dict[str, object]:
    """Over CAN, the plant node's side stalls 300 ms in one publish, 3 s in (RBLA_STALL_PUBLISH):
    the rig's own process keeps its deadlines and its frames, so the controller, on the far
    side of the bus, sees no stale stream.  The summaries of all three nodes come back."""
    import os

    from rbla_ros.apps.processes import node_command, NodeProcess, summaries
    from rbla_ros.apps.rig_demo import CanHop

    rig_yaml = str(ROOT / 'config' / 'rig.yaml')
    scratch = Path(tempfile.mkdtemp())
    hop = CanHop.for_here('udp_multicast', GROUP)
    os.environ['RBLA_STALL_PUBLISH'] = '3.0:0.3'  # read by the plant alone
    controller = NodeProcess(node_command('mode_controller', params_file=rig_yaml,
                                          scratch_dir=scratch), log_path=scratch / 'ctl.log')
    bridge, plant = hop.processes(scratch, 'st', params_file=rig_yaml, plant_overrides={
        'wait_for_controller': True, 'start_subscribers': 1})
    procs = [controller, bridge, plant]
    try:
        deadline = time.monotonic() + 60
        while 'starting:' not in plant.log() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(6.0)  # past the stall at 3 s, into the brake phase
        alive = [p.alive() for p in procs]
    finally:
        for p in procs:  # the controller first: it must not see the rig stop
            p.close()
    found: dict[str, dict[str, str]] = {}
    for p in procs:
        found.update(summaries(p.log()))
    return {'alive': alive, 'summaries': found, 'log': '\n'.join(p.log() for p in procs)}


SCENARIOS['stalled_node'] = stalled_node


def stray_on_bridge() -> dict[str, object]:
    """The controller-side bridge takes derailleur/gear from /mode_controller only.

    The commander (a node named mode_controller) commands gear 1; a second node's publisher
    appears (a WARN before it sends), then it publishes gear 0 ten times; then the commander
    commands gear 2.  A plain python-can listener records every GearCommand on the bus.
    """
    import can
    import cantools
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import UInt8

    from rbla_ros.apps.processes import node_command, NodeProcess
    from rbla_ros.nodes.common import LATCHED_QOS, STATE_QOS

    db = cantools.database.load_file(str(ROOT / 'config' / 'rbla_rig.dbc'))
    bus = can.Bus(**CAN_ARGS)
    reader = can.BufferedReader()
    notifier = can.Notifier(bus, [reader])
    scratch = Path(tempfile.mkdtemp())
    bridge = NodeProcess(node_command('can_bridge', overrides={
        'side': 'controller', 'rx_timeout_s': 5.0, 'diagnostics_period_s': 0.2, **CAN_ARGS},
        scratch_dir=scratch), log_path=scratch / 'bridge.log')
    rclpy.init()
    commander, stray = Node('mode_controller'), Node('stray_publisher')
    statuses: list[tuple[int, str, dict[str, str]]] = []
    commander.create_subscription(JointState, 'joint_states', lambda m: None, STATE_QOS)
    commander.create_subscription(DiagnosticArray, '/diagnostics', lambda m: statuses.extend(
        (s.level[0], s.message, {kv.key: kv.value for kv in s.values})
        for s in m.status if 'can_bridge' in s.name), 10)
    gear = commander.create_publisher(UInt8, 'derailleur/gear', LATCHED_QOS)

    def spin(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(commander, timeout_sec=0.02)

    def commanded() -> list[int]:
        seen = []
        while (msg := reader.get_message(timeout=0.0)) is not None:
            if msg.arbitration_id == db.get_message_by_name('GearCommand').frame_id:
                seen.append(int(db.decode_message(msg.arbitration_id, msg.data)['GearIndex']))
        return seen

    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and gear.get_subscription_count() == 0:
        spin(0.05)
    spin(0.5)
    gear.publish(UInt8(data=1))
    spin(1.0)
    phases: dict[str, object] = {'commander': commanded()}
    mark = len(statuses)
    stray_pub = stray.create_publisher(UInt8, 'derailleur/gear', LATCHED_QOS)
    spin(1.0)
    phases['before_send'] = statuses[mark:]
    mark = len(statuses)
    commanded()
    for _ in range(10):
        stray_pub.publish(UInt8(data=0))
        spin(0.05)
    spin(0.6)
    phases['stray'] = commanded()
    phases['after_send'] = statuses[mark:]
    gear.publish(UInt8(data=2))
    spin(0.5)
    phases['commander_again'] = commanded()
    bridge.close()
    notifier.stop()
    bus.shutdown()
    rclpy.try_shutdown()
    return {**phases, 'log': bridge.log()}


SCENARIOS['stray_on_bridge'] = stray_on_bridge


if __name__ == '__main__':
    result = SCENARIOS[sys.argv[1]]()
    Path(sys.argv[2]).write_text(json.dumps(result), encoding='utf-8')
