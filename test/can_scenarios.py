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


def hil() -> dict[str, object]:
    """The rig profile direct, then over CAN (plant and controller in two ROS domains joined
    only by the bus), then over CAN again with the rig side's bridge killed mid-brake.

    The comparison pair runs both controllers with a 50 ms staleness limit (the bridge's own RX
    timeout) instead of 15 ms: a trip means this shared 2-core machine starved a process, which
    changes that run's decisions whatever the transport, and CI saw three pairs in a row trip
    at 15 ms.  A pair with a trip all the same is run again, up to three times, and the
    attempts are reported.  The killed run keeps the default 15 ms: it tests the interlock.
    """
    import os
    import signal

    from diagnostic_msgs.msg import DiagnosticArray

    from rbla_ros.analysis import summarize
    from rbla_ros.nodes.monitor import monitor_session, spin_until
    from rbla_ros.nodes.processes import node_command, NodeProcess
    from rbla_ros.nodes.rig_demo import run_spring
    from rbla_ros.params import build_profile, build_rig, load_params_file, PLANT_PARAMS

    rig_yaml = str(ROOT / 'config' / 'rig.yaml')
    k = {'spring_stiffness_n_per_mm': 0.72}
    COMPARE = {'stale_timeout_s': 0.05}  # noqa: N806 (a constant of this scenario)
    values = load_params_file(rig_yaml, 'plant_emulator', PLANT_PARAMS)
    values.update(k)  # type: ignore[arg-type]
    config, duration = build_rig(values), build_profile(values).duration_s
    here = os.environ.get('ROS_DOMAIN_ID', '0')
    rig_env = {'ROS_DOMAIN_ID': str((int(here) + 1) % 100)}
    scratch = Path(tempfile.mkdtemp())
    out: dict[str, object] = {'attempts': []}

    def figures(rec: object, gears: list[tuple[float, int]],
                engaged: list[tuple[float, int]]) -> dict[str, object]:
        s = summarize(rec, config)  # type: ignore[arg-type]
        t0 = float(rec.t_s[0])  # type: ignore[attr-defined]
        return {'stored_j': s.stored_j, 'released_j': s.released_j,
                'kinetic_gain_j': s.kinetic_gain_j, 'operator_work_j': s.operator_work_brake_j,
                'gears': [(t - t0, g) for t, g in gears],
                'engaged': [(t - t0, g) for t, g in engaged], 'samples': len(rec.t_s)}  # type: ignore

    with monitor_session('hil_monitor') as (context, monitor, executor):
        # The controller's and the bridge's last statuses: stale trips, and the error text.
        statuses: dict[str, dict[str, str]] = {}
        monitor.create_subscription(DiagnosticArray, '/diagnostics', lambda m: statuses.update(
            {s.name: {'message': s.message, **{kv.key: kv.value for kv in s.values}}
             for s in m.status}), 10)

        def stale_trips() -> int:
            return int(statuses.get('rbla_ros: /mode_controller', {}).get('stale_events', 0))

        def explain(err: RuntimeError) -> RuntimeError:
            tail = [round(r[0], 4) for r in monitor.rows[-5:]]
            return RuntimeError(f'{err}\nmonitor: {len(monitor.rows)} rows, first stamp '
                                f'{monitor.rows[0][0] if monitor.rows else None}, last {tail}, '
                                f'now {time.time():.3f}\nstatuses: {statuses}')

        def over_can(tag: Path, until: object, timeout_s: float,
                     after: object = None, controller: dict[str, object] | None = None) -> None:
            procs = [
                NodeProcess(node_command('can_bridge', overrides={'side': 'controller',
                                                                  **CAN_ARGS},
                                         scratch_dir=tag / 'b'), log_path=tag / 'bctl.log'),
                NodeProcess(node_command('mode_controller', params_file=rig_yaml,
                                         overrides={**k, **(controller or {})},
                                         scratch_dir=tag / 'c'), log_path=tag / 'ctl.log'),
            ]
            rig_bridge = NodeProcess(node_command('can_bridge', overrides={
                'side': 'rig', **CAN_ARGS}, scratch_dir=tag / 'r'), log_path=tag / 'brig.log',
                env=rig_env)
            plant = NodeProcess(node_command('plant_emulator', params_file=rig_yaml, overrides={
                **k, 'wait_for_controller': True}, scratch_dir=tag / 'p'),
                log_path=tag / 'plant.log', env=rig_env)
            try:
                try:
                    spin_until(executor, context, procs + [plant, rig_bridge], monitor,
                               until, startup_timeout_s=30.0, timeout_s=timeout_s)  # type: ignore
                except RuntimeError as err:
                    raise explain(err) from err
                if after is not None:
                    after(rig_bridge)  # type: ignore[operator]
                # The controller's final status (with its stale count) before it goes.
                end = time.monotonic() + 1.2
                while time.monotonic() < end:
                    executor.spin_once(timeout_sec=0.05)
            finally:
                for p in [plant, rig_bridge] + procs:
                    p.close()

        for attempt in range(3):
            statuses.clear()
            direct = run_spring(0.72, params_file=rig_yaml, out_dir=scratch / f'direct{attempt}',
                                context=context, monitor=monitor, executor=executor,
                                controller_extra=COMPARE)
            end = time.monotonic() + 1.2
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
            direct_trips = stale_trips()
            out['direct'] = figures(direct.recording, direct.gear_events, direct.engaged_events)
            time.sleep(1.0)
            monitor.reset()
            statuses.clear()
            over_can(scratch / f'can{attempt}',
                     lambda: bool(monitor.rows) and monitor.rows[-1][0]
                     - monitor.rows[0][0] >= duration + 0.25, 3 * duration + 30,
                     controller=COMPARE)
            out['can'] = figures(monitor.recording(), list(monitor.gear_commands),
                                 list(monitor.engaged))
            out['can']['statuses'] = dict(statuses)  # type: ignore[index]
            out['attempts'].append({'direct_stale_trips': direct_trips,  # type: ignore[attr-defined]
                                    'can_stale_trips': stale_trips()})
            if direct_trips == 0 and stale_trips() == 0:
                break

        time.sleep(1.0)
        monitor.reset()

        def kill(rig_bridge: NodeProcess) -> None:
            killed_at = time.time()
            rig_bridge.close(signal.SIGKILL)
            count = len(monitor.rows)
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.01)
            last_rx = max(t for t, *_ in monitor.rows[count - 1:])
            out['killed'] = {
                'samples_after_kill': len(monitor.rows) - count,
                'last_stamp_after_kill_s': last_rx - killed_at,
                'gears_after_kill': [(t - killed_at, g)
                                     for t, g in monitor.gear_commands if t > killed_at],
            }

        over_can(scratch / 'killed', lambda: bool(monitor.gear_commands)
                 and monitor.gear_commands[-1][1] == 0
                 and monitor.rows[-1][0] - monitor.rows[0][0] > 3.0, 60, after=kill)
    return out


SCENARIOS['hil'] = hil


def reconnect() -> dict[str, object]:
    """Two controller-side bridges: one on a SocketCAN interface that does not exist, one on
    udp_multicast whose loopback is taken down for a second while samples flow, then brought up."""
    import subprocess
    import threading

    import can
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    import yaml

    from rbla_ros.can_codec import CanCodec, encode_state, RigState
    from rbla_ros.nodes.common import STATE_QOS
    from rbla_ros.nodes.processes import node_command, NodeProcess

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
    subprocess.run(['ip', 'link', 'set', 'lo', 'down'], check=True)
    spin(1.0)
    up_at = time.monotonic()
    subprocess.run('ip link set lo up && ip link set lo multicast on && '
                   'ip route add 239.0.0.0/8 dev lo', shell=True, check=True)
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

if __name__ == '__main__':
    result = SCENARIOS[sys.argv[1]]()
    Path(sys.argv[2]).write_text(json.dumps(result), encoding='utf-8')
