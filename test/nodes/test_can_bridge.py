"""can_bridge over a real python-can bus between processes, in a network namespace of its own.

ROS-ON-PIP.md: CAN between processes only through a namespace the test makes.  Each test runs
test/nodes/can_scenarios.py inside ``unshare -n`` (DDS on ``lo``, the CAN bus on a veth link of
its own), and asserts on the JSON it writes.  Where namespaces cannot be made, the tests skip
and say why (under CI=true they fail instead, unless RBLA_ALLOW_CAN_SKIP allows it: see
conftest.skip_bus_test).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import subprocess
import sys

from conftest import ROOT, skip_bus_test
import pytest

from rbla_ros.apps.processes import netns_command, NETNS_MARK, netns_unavailable


def scenario(name: str, tmp_path: Path, timeout_s: float = 120) -> dict[str, object]:
    reason = netns_unavailable()
    if reason:
        skip_bus_test('netns', reason)
    out = tmp_path / f'{name}.json'
    script = ROOT / 'test' / 'nodes' / 'can_scenarios.py'
    command = netns_command([sys.executable, str(script), name, str(out)])
    env = dict(os.environ, **{NETNS_MARK: '1'})
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s, env=env)
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads(out.read_text(encoding='utf-8'))  # type: ignore[no-any-return]


@pytest.fixture(scope='module')
def listener_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """One rig-side bridge run, heard by an independent listener (two tests read it)."""
    return scenario('listener', tmp_path_factory.mktemp('listener'))


def test_independent_listener_decodes_the_bridge_frames(
        listener_run: dict[str, object]) -> None:
    """A plain python-can receiver with cantools and the project's DBC sees what was published:
    every state sample (A to D, one counter), the demand, and the engaged gear."""
    result = listener_run
    got = result['got']
    assert isinstance(got, dict)
    sent = result['sent']
    assert isinstance(sent, list)
    a, b, c, d = (got.get(n, []) for n in ('RigStateA', 'RigStateB', 'RigStateC', 'RigStateD'))
    assert len(a) == len(b) == len(c) == len(d) == len(sent), result['log']
    for i, row in enumerate(sent):
        axle, spring, speed, spring_speed, torque, spring_torque, handle = row
        assert abs(a[i]['AxleSpeed'] - speed) <= 0.01
        assert abs(a[i]['SpringAngle'] - spring) <= 2e-4
        assert abs(a[i]['AxleTorque'] - torque) <= 1e-3
        # The DBC: absolute angle = 2 pi AxleTurns + AxleTurnAngle, the angle at 0.1 mrad.
        assert abs(2 * math.pi * b[i]['AxleTurns'] + b[i]['AxleTurnAngle'] - axle) <= 1e-4
        assert abs(b[i]['SpringTorque'] - spring_torque) <= 0.01
        assert abs(c[i]['SpringSpeed'] - spring_speed) <= 1e-3
        assert abs(c[i]['HandleTorque'] - handle) <= 1e-3
        assert d[i]['Demand'] == pytest.approx(-1.5)
        assert d[i]['SampleTimeUs'] == (100 * 1_000_000 + i * 1000) % (1 << 32)
        assert a[i]['RigStateA_Counter'] == d[i]['RigStateD_Counter'] == i % 16
    assert {s['EngagedGear'] for s in got.get('GearStatus', [])} == {2.0}
    # Heartbeats every 50 ms, Alive counting up by one; State stays 'starting' (0): no
    # controller is on this bus, so no gear command ever arrived.
    beats = got.get('RigHeartbeat', [])
    assert len(beats) >= 10
    alive = [int(b['RigHeartbeat_Alive']) for b in beats]
    assert all((b - a) % 256 == 1 for a, b in zip(alive, alive[1:], strict=False)), alive
    assert {b['RigHeartbeat_State'] for b in beats} == {0.0}


def test_raw_log_is_the_bus_traffic_in_candump_format(listener_run: dict[str, object]) -> None:
    """The bridge's raw_log (candump .log through python-can's Logger), read back with
    python-can's LogReader, holds exactly the frames the independent listener heard, in order,
    each once (udp_multicast loops a sender's frames back; they are not logged again)."""
    result = listener_run
    assert result['exit_code'] == 0, result['log']
    frames, logged = result['frames'], result['logged']
    assert isinstance(frames, list) and len(frames) > 200
    assert logged == frames
    head = result['raw_log_head']
    assert isinstance(head, list)
    # candump -l: "(seconds.micro) interface ID#DATA", and T for a transmitted frame.
    assert head[0].startswith('(') and ' 701#' in head[0] and head[0].endswith(' T'), head


def test_bad_frames_are_dropped_counted_and_never_published(tmp_path: Path) -> None:
    """A bad CRC, a repeated counter, a wrong DLC, an unknown ID and an error frame: each is
    counted on /diagnostics, and no joint_states carries their values (111.11, 222.22)."""
    result = scenario('bad_frames', tmp_path)
    speeds = result['speeds']
    diag = result['diag']
    assert isinstance(speeds, list) and isinstance(diag, dict)
    assert not any(abs(s - 111.11) < 0.01 or abs(s - 222.22) < 0.01 for s in speeds)
    assert speeds[:5] == pytest.approx([1.0, 2.0, 3.0, 4.0, 5.0], abs=0.01), result['log']
    assert speeds[-1] == pytest.approx(23.0, abs=0.01)  # the valid ones after them do arrive
    for kind in ('crc', 'counter', 'dlc', 'unknown_id', 'error_frame'):
        assert int(diag[kind]) >= 1, (kind, diag)


def test_hil_over_can_matches_the_direct_run_and_times_out(tmp_path: Path) -> None:
    """Plant and controller in two ROS domains joined only by the bus, the emulated rig putting
    its frames on the bus itself; one attempt each, at the default 15 ms staleness limit.

    Over CAN the run gives the direct run's results: no stale trip of either cause in either
    run, the same gear sequence with each change within 20 ms, the energy figures within 0.5%
    (the signals are quantized: 0.01 rad/s, 0.2 mrad, 1 mN·m), and Fig. 10's line with the
    drag as its offset (0.73 ± 0.02 N·m, §6) and Eq. (5)'s slope within 1%.  Killing the rig
    mid-brake stops joint_states at once (the bridge publishes only what it receives); the
    controller calls it one more stale stream, not its own overrun, and sends the derailleur to
    idle (counts read 0.1 s before the kill and after it).

    A run that the host stopped is void for the comparison, and the test skips with its
    figures: the controller idled as it must, so the runs cannot agree.  The evidence is the
    run's own, either of:

    * the controller counted a host stall (a silence, or a wait in its queue, that the
      hypervisor's steal explains);
    * the rig's process was frozen by the host past what the staleness limit allows: every
      deadline it missed was the host's (steal or time the guest never scheduled), and its
      worst period error exceeds 15 ms - 5 ms = 10 ms.  A rig frozen F ms leaves a gap of
      5 + F ms between samples (5 ms apart), so past F = 10 ms the newest sample is older
      than 15 ms at the controller before the rig runs again.

    Without that evidence any stale stream or own overrun fails it.
    """
    result = scenario('hil', tmp_path, timeout_s=300)
    direct, can = result['direct'], result['can']
    assert isinstance(direct, dict) and isinstance(can, dict)
    for name, run in (('direct', direct), ('can', can)):
        why = _host_stopped(run['nodes'])  # type: ignore[arg-type]
        if why:
            pytest.skip(f'the {name} run is void: {why}')
    for name, run in (('direct', direct), ('can', can)):
        assert 'incomplete' not in run, run['incomplete']  # a phase missing, host not to blame
        control = run['nodes']['mode_controller']
        counts = {k: control[k] for k in ('stale_streams', 'own_overruns', 'host_stalls')}
        assert (counts['stale_streams'], counts['own_overruns']) == ('0', '0'), (
            name, counts, run['nodes'].get('can_bridge', {}).get('max_sample_gap'),
            run['nodes']['plant_emulator'], run.get('idle_lines'))
    for run in (direct, can):
        assert run['offset_nm'] == pytest.approx(0.73, abs=0.02), run
        assert run['slope_nm_per_rad'] == pytest.approx(run['predicted_slope'], rel=0.01), run
    # The decisions from the first brake command on (the start-up idle is not a decision), each
    # timed from what causes it.  Brake and launch follow the operator's demand: from the first
    # brake command (each run's own stamps start at a slightly different point, by the first
    # sample's latency, so the first demand is the anchor).  Idle follows the spring filling or
    # emptying: from the engagement of the gear it ends.  The shift takes half an axle turn of
    # chain travel from wherever the axle is when the command lands, so a command a millisecond
    # later can engage a tenth of a second later (docs/can.md: "Same decisions over CAN").
    def decisions(fig: dict[str, list[list[float]]]) -> list[tuple[float, int]]:
        command = next(t for t, g in fig['gears'] if g == 0)
        out = []
        for t, g in fig['gears']:
            if t < command:
                continue
            if g == 1:
                engaged = [te for te, ge in fig['engaged'] if ge != 1 and te <= t]
                assert engaged, fig
                t -= engaged[-1]
            else:
                t -= command
            out.append((t, int(g)))
        return out

    d_direct, d_can = decisions(direct), decisions(can)  # type: ignore[arg-type]
    assert [g for _, g in d_can] == [g for _, g in d_direct], (d_direct, d_can, can['nodes'])
    for (t_d, _), (t_c, _) in zip(d_direct[1:], d_can[1:], strict=True):
        assert abs(t_c - t_d) <= 0.02, (d_direct, d_can)
    for key in ('stored_j', 'released_j', 'kinetic_gain_j', 'operator_work_j'):
        assert can[key] == pytest.approx(direct[key], rel=0.005), key
    killed = result['killed']
    assert isinstance(killed, dict)
    assert killed['last_stamp_after_kill_s'] <= 0.05, killed
    assert [g for _, g in killed['gears_after_kill']][-1:] == [1], killed
    # What the kill did: one stale stream more (the rig is gone), no overrun of the controller.
    assert killed['stale_streams'] - killed['stale_streams_before_kill'] == 1, killed
    assert killed['own_overruns'] - killed['own_overruns_before_kill'] == 0, killed


def _rig_ms() -> tuple[float, float]:
    """The HIL runs' staleness limit and sample period [ms], from config/rig.yaml."""
    from rbla_ros.params.specs import CONTROLLER_PARAMS, load_params_file, PLANT_PARAMS

    rig = str(ROOT / 'config' / 'rig.yaml')
    stale = load_params_file(rig, 'mode_controller', CONTROLLER_PARAMS)['stale_timeout_s']
    rate = load_params_file(rig, 'plant_emulator', PLANT_PARAMS)['publish_rate_hz']
    return 1000.0 * float(stale), 1000.0 / float(rate)  # type: ignore[arg-type]


STALE_MS, SAMPLE_MS = _rig_ms()


def _host_stopped(nodes: dict[str, dict[str, str]]) -> str:
    """Why the host, not the graph, made a run's timing fail; '' if it did not (see above)."""
    control, plant = nodes['mode_controller'], nodes['plant_emulator']
    if control['host_stalls'] != '0':
        return (f'the host took the CPU (controller host_stalls {control["host_stalls"]}, '
                f'stale_streams {control["stale_streams"]}; plant {plant})')
    missed = int(plant['missed_deadlines'])
    worst_ms = float(plant['period_error_max_us']) / 1000.0
    if missed and missed == int(plant['host_missed_deadlines']) and \
            worst_ms > STALE_MS - SAMPLE_MS:
        return (f'the host froze the rig {worst_ms:.1f} ms (all {missed} missed deadlines '
                f"the host's; plant {plant})")
    return ''


def test_bus_failures_are_retried_with_backoff_and_never_crash(tmp_path: Path) -> None:
    """A SocketCAN channel that does not exist: the bridge stays up, reports ERROR with the
    reason and keeps retrying.  A bus that fails mid-run (the namespace's CAN link taken down
    for 1 s while samples flow, DDS unaffected on ``lo``): nothing is published while it is
    down, the bridge reopens the bus within the backoff (0.05 s doubling to 0.4 s) once it is
    back, and samples flow again."""
    result = scenario('reconnect', tmp_path)
    assert result['alive'] == [True, True] and result['codes'] == [0, 0], result['log']
    diag = result['diag']
    assert isinstance(diag, dict)
    nosuch = diag['can_bridge_nosuch']
    assert all(level == 2 and 'cannot open' in text and 'nosuch0' in text
               for _, level, text, _ in nosuch[2:])
    assert int(nosuch[-1][3]['connect_failures']) >= 5  # retried, with backoff
    assert int(nosuch[-1][3]['published']) == 0
    down, up = result['down_at'], result['up_at']
    assert isinstance(down, float) and isinstance(up, float)
    stamps = result['stamps']
    assert isinstance(stamps, list)
    assert not [t for t in stamps if down + 0.05 < t < up]  # nothing while the bus is down
    after = [t - up for t in stamps if t > up]
    assert after and after[0] < 1.0 and len(after) > 100, after[:3]
    udp = diag['can_bridge_udp']
    assert any(level == 2 for t, level, _, _ in udp if down < t < up)
    last = udp[-1][3]
    assert int(last['reconnects']) >= 1 and udp[-1][1] == 0, udp[-1]


def test_a_stalled_plant_node_cannot_stall_the_rig_on_the_bus(tmp_path: Path) -> None:
    """The plant node's side blocks 300 ms in one publish (RBLA_STALL_PUBLISH): the rig's own
    process misses no deadline of its own and skips no step, and the stall reaches neither the
    stream across the bus nor the controller.

    The controller's figures say how long its stream was silent (longest_gap_ms) and how long a
    sample waited in its queue (worst_queue_wait_ms).  Had the stall reached either, it would
    show as 300 ms; the host's own freezes here last up to 30 ms (docs/benchmarks.md, "the
    host under a busy loop"), and a host that freezes one vCPU can make the stream stale for
    that long (counted, but not this test's subject).  Half the stall tells the two apart.
    """
    result = scenario('stalled_node', tmp_path)
    assert result['alive'] == [True, True, True], result['log']
    found = result['summaries']
    assert isinstance(found, dict)
    plant, control = found['plant_emulator'], found['mode_controller']
    assert float(plant['middleware_blocked_max_ms']) >= 300.0, plant  # the stall happened
    assert plant['missed_deadlines'] == plant['host_missed_deadlines'], plant  # none its own
    assert plant['skipped_steps'] == '0', plant
    stall_ms = 300.0
    assert float(control['longest_gap_ms']) < stall_ms / 2, control
    assert float(control['worst_queue_wait_ms']) < stall_ms / 2, control


def _vcan_reason() -> str | None:
    if not Path('/sys/class/net/vcan0').exists():
        return ('no vcan0 here (create it with: modprobe vcan; ip link add dev vcan0 type vcan; '
                'ip link set up vcan0)')
    try:
        import can

        can.Bus(interface='socketcan', channel='vcan0').shutdown()
    except Exception as err:  # noqa: BLE001 (any reason the socket cannot be opened is the skip)
        return f'vcan0 exists but cannot be opened: {err}'
    return None


def test_socketcan_vcan0_round_trip() -> None:
    """On a rig PC with vcan0: a frame the codec builds goes through the kernel and back."""
    reason = _vcan_reason()
    if reason:
        skip_bus_test('vcan0', reason)
    import can

    from rbla_ros.can.codec import CanCodec

    codec = CanCodec(ROOT / 'config' / 'rbla_rig.dbc')
    frame = codec.encode('GearCommand', {'GearIndex': 2}, counter=7)
    with can.Bus(interface='socketcan', channel='vcan0', receive_own_messages=True) as bus:
        bus.set_filters([{'can_id': frame.frame_id, 'can_mask': 0x7FF, 'extended': False}])
        bus.send(can.Message(arbitration_id=frame.frame_id, data=frame.data,
                             is_extended_id=False))
        got = bus.recv(timeout=1.0)
    assert got is not None
    assert codec.decode(got.arbitration_id, bytes(got.data))[1]['GearIndex'] == 2


def test_the_controller_side_bridge_takes_gear_commands_from_its_commander_only(
        tmp_path: Path) -> None:
    """A second publisher on derailleur/gear is a WARN before it sends and an ERROR naming it
    once it does; none of its ten commands reaches the bus, the commander's still do."""
    result = scenario('stray_on_bridge', tmp_path)
    log = str(result['log'])[-3000:]
    first = result['commander']
    assert isinstance(first, list) and set(first) == {1}, log
    before = result['before_send']
    assert isinstance(before, list)
    # (The bridge hears no rig here, so its own ERROR comes first; the WARN follows it.)
    assert any(level >= 1 and '/stray_publisher besides the commander /mode_controller' in text
               and values['refused_commands'] == '0'
               for level, text, values in before), before[-3:]
    during = result['stray']
    assert isinstance(during, list) and set(during) == {1}, log  # the cyclic frames, gear 1
    after = result['after_send']
    assert isinstance(after, list)
    errors = [(text, values) for level, text, values in after if level == 2]
    assert errors and 'from /stray_publisher' in errors[-1][0], after[-3:]
    assert errors[-1][1]['refused_commands'] == '10'
    again = result['commander_again']  # gear 1's cyclic frames until gear 2 came, then 2 only
    assert isinstance(again, list) and 2 in again, log
    assert set(again[again.index(2):]) == {2}, log
