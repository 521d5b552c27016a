"""mcap_logger and bag_replay as processes over real DDS, checked with independent readers."""

from __future__ import annotations

import math
from pathlib import Path
import resource
import signal
import subprocess
import sys
import time
from typing import Any

from conftest import RIG_YAML, ROOT, spin_until
import pytest

from rbla_ros.apps.processes import node_command, NodeProcess

SEDAN_YAML = str(ROOT / 'config' / 'sedan.yaml')
BAGS = ROOT / 'bags'
N = 200


def typestore() -> Any:
    from rosbags.typesys import get_typestore, Stores

    return get_typestore(Stores.ROS2_JAZZY)


def rosbags_messages(bag: Path) -> dict[str, list[Any]]:
    """Every message by topic, deserialized by rosbags (which also checks the type hashes)."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list[Any]] = {}
    with AnyReader([bag], default_typestore=typestore()) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


def finish(proc: NodeProcess, timeout_s: float = 60.0) -> int:
    """Wait for a process that ends by itself; its exit code."""
    try:
        proc.process.wait(timeout_s)
    except subprocess.TimeoutExpired:
        pass
    return proc.close()


def wait_matched(executor: object, publishers: list[Any], timeout_s: float = 15.0) -> bool:
    return spin_until(executor, lambda: all(p.get_subscription_count() > 0 for p in publishers),
                      timeout_s)


def test_logger_records_every_message_as_sent(ros: tuple[Any, Any], tmp_path: Path) -> None:
    """Five message types published by this process; the bag read back by rosbags and by
    mcap + mcap_ros2 holds every one, in order, with the values sent.  A topic that appears
    later is picked up, one outside the selection is not, and /diagnostics counts them."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, String, UInt8

    from rbla_ros.bag.format import bag_topics
    from rbla_ros.nodes.common import LATCHED_QOS, STATE_QOS

    context, executor = ros
    node = Node('bag_source', context=context)
    executor.add_node(node)
    pubs = {
        '/t/js': node.create_publisher(JointState, '/t/js', STATE_QOS),
        '/t/u8': node.create_publisher(UInt8, '/t/u8', LATCHED_QOS),
        '/t/s': node.create_publisher(String, '/t/s', STATE_QOS),
        '/t/f': node.create_publisher(Float64, '/t/f', STATE_QOS),
        '/extra_diag': node.create_publisher(DiagnosticArray, '/extra_diag', STATE_QOS),
    }
    ignored = node.create_publisher(Float64, '/not_recorded', STATE_QOS)
    diags: list[Any] = []
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diags.extend(
        s for s in m.status if 'mcap_logger' in s.name), 10)
    bag = tmp_path / 'rec'
    logger = NodeProcess(node_command('mcap_logger', overrides={
        'output': str(bag), 'regex': '^/t/', 'topics': ['/extra_diag', '/late']},
        scratch_dir=tmp_path), log_path=tmp_path / 'logger.log')
    try:
        assert wait_matched(executor, list(pubs.values())), logger.log()
        t_start = time.time_ns()
        for i in range(N):
            pubs['/t/js'].publish(JointState(name=['axle', 'spring'], position=[i * 0.5, -i],
                                             velocity=[1.0, 2.0], effort=[float(i), 0.0]))
            pubs['/t/u8'].publish(UInt8(data=i % 256))
            pubs['/t/s'].publish(String(data=f'text {i}'))
            pubs['/t/f'].publish(Float64(data=i / 3.0))
            status = DiagnosticStatus(level=DiagnosticStatus.WARN, name=f'd{i}', message='m',
                                      values=[KeyValue(key='k', value=str(i))])
            pubs['/extra_diag'].publish(DiagnosticArray(status=[status]))
            ignored.publish(Float64(data=1.0))
            executor.spin_once(timeout_sec=0.001)
        late = node.create_publisher(Float64, '/late', STATE_QOS)
        assert wait_matched(executor, [late]), logger.log()
        for i in range(10):
            late.publish(Float64(data=100.0 + i))
        assert spin_until(executor, lambda: any(
            kv.key == '/t/js messages' and kv.value == str(N) for d in diags for kv in d.values),
            15), logger.log()
    finally:
        code = logger.close()
    t_end = time.time_ns()
    assert code == 0, logger.log()

    got = rosbags_messages(bag)
    assert '/not_recorded' not in got
    assert [list(m.position) for m in got['/t/js']] == [[i * 0.5, -i] for i in range(N)]
    assert [m.name for m in got['/t/js']] == [['axle', 'spring']] * N
    assert [m.data for m in got['/t/u8']] == [i % 256 for i in range(N)]
    assert [m.data for m in got['/t/s']] == [f'text {i}' for i in range(N)]
    assert [m.data for m in got['/t/f']] == [i / 3.0 for i in range(N)]
    assert [m.status[0].values[0].value for m in got['/extra_diag']] == [str(i) for i in range(N)]
    assert [m.data for m in got['/late']] == [100.0 + i for i in range(10)]

    by_mcap: dict[str, list[Any]] = {}
    times: list[int] = []
    with open(bag / 'rec_0.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            by_mcap.setdefault(channel.topic, []).append(decoded)
            if channel.topic == '/t/f':
                times.append(message.log_time)
                assert schema is not None and schema.name == 'std_msgs/msg/Float64'
                assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
    assert [m.data for m in by_mcap['/t/f']] == [i / 3.0 for i in range(N)]
    assert [m.effort[0] for m in by_mcap['/t/js']] == [float(i) for i in range(N)]
    assert times == sorted(times) and t_start <= times[0] and times[-1] <= t_end

    topics = bag_topics(bag)
    store = typestore()
    for name in ('/t/js', '/t/f', '/extra_diag'):
        assert topics[name].type_hash == store.hash_rihs01(topics[name].type)
    assert topics['/t/u8'].qos[0].durability == 1  # transient_local, as offered
    assert topics['/t/f'].qos[0].reliability == 1
    lost = [kv.value for d in diags for kv in d.values if kv.key.endswith(' lost')]
    assert lost and set(lost) == {'0'}


def _publish_floats(executor: Any, pub: Any, values: list[float]) -> None:
    from std_msgs.msg import Float64

    for value in values:
        pub.publish(Float64(data=value))
        executor.spin_once(timeout_sec=0.0005)


def _float_logger(ros: tuple[Any, Any], tmp_path: Path, topic: str, bag: Path,
                  **overrides: object) -> tuple[Any, Any, NodeProcess]:
    """A Float64 publisher here and an mcap_logger recording its topic: (executor, pub, logger)."""
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from rbla_ros.nodes.common import STATE_QOS

    context, executor = ros
    node = Node(f'source{topic.replace("/", "_")}', context=context)
    executor.add_node(node)
    pub = node.create_publisher(Float64, topic, STATE_QOS)
    logger = NodeProcess(node_command('mcap_logger', overrides={
        'output': str(bag), 'topics': [topic], **overrides}, scratch_dir=tmp_path),
        log_path=tmp_path / 'logger.log')
    return executor, pub, logger


def test_sigkill_then_recover(ros: tuple[Any, Any], tmp_path: Path) -> None:
    """SIGKILL mid-recording; ``rbla_bag recover`` gives a bag rosbags opens.  Everything
    flushed before the kill is there; only what came after the last flush may be lost."""
    bag = tmp_path / 'killed'
    executor, pub, logger = _float_logger(ros, tmp_path, '/k', bag, flush_period_s=0.2)
    try:
        assert wait_matched(executor, [pub]), logger.log()
        _publish_floats(executor, pub, [float(i) for i in range(300)])
        spin_until(executor, lambda: False, 1.0)  # five flushes
        _publish_floats(executor, pub, [float(i) for i in range(300, 350)])
        logger.send(signal.SIGKILL)
    finally:
        logger.close()
    assert not (bag / 'metadata.yaml').exists()
    done = subprocess.run([sys.executable, '-m', 'rbla_ros.bag.cli', 'recover', str(bag)],
                          capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stdout + done.stderr
    values = [m.data for m in rosbags_messages(tmp_path / 'killed_recovered')['/k']]
    assert 300 <= len(values) <= 350
    assert values == [float(i) for i in range(len(values))]


def test_sigterm_closes_the_bag(ros: tuple[Any, Any], tmp_path: Path) -> None:
    bag = tmp_path / 'termed'
    executor, pub, logger = _float_logger(ros, tmp_path, '/term', bag)
    try:
        assert wait_matched(executor, [pub]), logger.log()
        _publish_floats(executor, pub, [float(i) for i in range(500)])
        spin_until(executor, lambda: False, 0.3)
    finally:
        code = logger.close(signal.SIGTERM)
    assert code == 0, logger.log()
    assert (bag / 'metadata.yaml').is_file() and 'bag closed' in logger.log()
    assert [m.data for m in rosbags_messages(bag)['/term']] == [float(i) for i in range(500)]


def test_full_disk_stops_with_a_clear_error(ros: tuple[Any, Any], tmp_path: Path) -> None:
    """A file-size limit (RLIMIT_FSIZE, so writes fail with EFBIG as on a full disk): the
    logger stops with an error naming the file and exits 1; what was flushed is recovered."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from rbla_ros.nodes.common import STATE_QOS

    context, executor = ros
    node = Node('full_source', context=context)
    executor.add_node(node)
    pub = node.create_publisher(JointState, '/big', STATE_QOS)
    bag = tmp_path / 'full'

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (40_000, 40_000))

    argv = node_command('mcap_logger', overrides={
        'output': str(bag), 'topics': ['/big'], 'flush_period_s': 0.05,
        'chunk_size_bytes': 4096}, scratch_dir=tmp_path)
    with open(tmp_path / 'logger.log', 'wb') as log:
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, preexec_fn=limit)
        try:
            assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 15)
            i = 0
            while proc.poll() is None and i < 20000:
                pub.publish(JointState(name=['a'], position=[float(i)] * 20))
                executor.spin_once(timeout_sec=0.0005)
                i += 1
            code = proc.wait(15)
        finally:
            if proc.poll() is None:
                proc.kill()
    text = (tmp_path / 'logger.log').read_text()
    assert code == 1, text
    assert 'recording stopped' in text and 'full_0.mcap' in text and 'File too large' in text
    from rbla_ros.bag.format import recover

    done = recover(bag)
    values = [m.position[0] for m in rosbags_messages(done.output)['/big']]
    assert values and values == [float(i) for i in range(len(values))]


def test_unusable_output_is_refused(tmp_path: Path) -> None:
    (tmp_path / 'exists').mkdir()
    (tmp_path / 'a_file').write_text('x')
    for output, reason in ((tmp_path / 'exists', 'already exists'),
                           (tmp_path / 'a_file' / 'bag', 'cannot create the bag')):
        proc = NodeProcess(node_command('mcap_logger', overrides={'output': str(output)},
                                        scratch_dir=tmp_path), log_path=tmp_path / 'l.log')
        assert finish(proc, 20) == 2
        assert 'invalid parameter output' in proc.log() and reason in proc.log()


def test_start_publishers_holds_every_other_topic_until_its_writers_are_heard(
        ros: tuple[Any, Any], tmp_path: Path) -> None:
    """With ``start_publishers: ['/gate=2']`` the logger does not subscribe to /data, which a
    writer here offers from the start, while /gate has one writer; a second writer on /gate
    (another node, as a second process of the graph would be) opens it, and the bag then holds
    both topics.  Its /diagnostics says what it waits for meanwhile."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from rbla_ros.nodes.common import DIAGNOSTICS_QOS, STATE_QOS

    context, executor = ros
    node = Node('gate_source', context=context)
    executor.add_node(node)
    data = node.create_publisher(Float64, '/data', STATE_QOS)
    first = node.create_publisher(Float64, '/gate', STATE_QOS)
    waiting: list[str] = []
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: waiting.extend(
        kv.value for st in m.status if 'mcap_logger' in st.name for kv in st.values
        if kv.key == 'waiting_for_publishers'), DIAGNOSTICS_QOS)
    bag = tmp_path / 'bag'
    logger = NodeProcess(node_command('mcap_logger', overrides={
        'output': str(bag), 'topics': ['/data', '/gate'], 'start_publishers': ['/gate=2'],
        'diagnostics_period_s': 0.2}, scratch_dir=tmp_path), log_path=tmp_path / 'logger.log')
    try:
        assert wait_matched(executor, [first]), logger.log()
        # Held: the logger hears /gate's one writer and keeps /data for 2 s of polls at 10 Hz.
        assert not spin_until(executor, lambda: data.get_subscription_count() > 0, 2.0)
        assert spin_until(executor, lambda: bool(waiting), 5.0)
        assert waiting[-1] == '/gate=2'
        other = Node('gate_source_2', context=context)
        executor.add_node(other)
        second = other.create_publisher(Float64, '/gate', STATE_QOS)
        assert wait_matched(executor, [data, second]), logger.log()
        for value in (1.0, 2.0):
            data.publish(Float64(data=value))
            second.publish(Float64(data=-value))
        executor.spin_once(timeout_sec=0.5)
    finally:
        assert logger.close() == 0
    messages = rosbags_messages(bag)
    assert [m.data for m in messages['/data']] == [1.0, 2.0]
    assert [m.data for m in messages['/gate']] == [-1.0, -2.0]
    assert 'heard /gate (2); recording every topic' in logger.log()


@pytest.mark.parametrize('entry', ['/gate', '/gate=0', '=2', '/gate=two'])
def test_a_bad_start_publishers_entry_is_refused(entry: str, tmp_path: Path) -> None:
    proc = NodeProcess(node_command('mcap_logger', overrides={
        'output': str(tmp_path / 'bag'), 'topics': ['/gate'], 'start_publishers': [entry]},
        scratch_dir=tmp_path), log_path=tmp_path / 'l.log')
    assert finish(proc, 20) == 2
    assert 'invalid parameter start_publishers' in proc.log() and repr(entry) in proc.log()
    assert not (tmp_path / 'bag').exists()


def test_a_start_publishers_topic_that_is_not_recorded_is_refused(tmp_path: Path) -> None:
    proc = NodeProcess(node_command('mcap_logger', overrides={
        'output': str(tmp_path / 'bag'), 'topics': ['/data'], 'start_publishers': ['/gate=1']},
        scratch_dir=tmp_path), log_path=tmp_path / 'l.log')
    assert finish(proc, 20) == 2
    assert '/gate: not recorded by this logger' in proc.log()


def _foreign_bag(path: Path) -> list[tuple[int, float]]:
    """A bag written by rosbags' own rosbag2 writer (MCAP storage, metadata v9)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = typestore()
    joint_state = store.types['sensor_msgs/msg/JointState']
    header = store.types['std_msgs/msg/Header']
    stamp = store.types['builtin_interfaces/msg/Time']
    f64 = store.types['std_msgs/msg/Float64']
    import numpy as np

    sent = []
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        js = writer.add_connection('/joint_states', 'sensor_msgs/msg/JointState',
                                   typestore=store)
        fl = writer.add_connection('/f', 'std_msgs/msg/Float64', typestore=store)
        for i in range(100):
            t = 1_000_000_000 + i * 10_000_000
            msg = joint_state(header=header(stamp=stamp(sec=1, nanosec=i), frame_id=''),
                              name=['axle'], position=np.array([i * 0.25]),
                              velocity=np.zeros(1), effort=np.zeros(1))
            writer.write(js, t, store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
            writer.write(fl, t + 1,
                         store.serialize_cdr(f64(data=-i / 2.0), 'std_msgs/msg/Float64'))
            sent.append((t, i * 0.25))
    return sent


def test_replay_plays_a_foreign_bag(ros: tuple[Any, Any], tmp_path: Path) -> None:
    """bag_replay plays rosbags' bag with /clock, a topic filter and a remapping."""
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from rbla_ros.nodes.common import STATE_QOS

    sent = _foreign_bag(tmp_path / 'foreign')
    context, executor = ros
    node = Node('replay_sink', context=context)
    executor.add_node(node)
    states: list[float] = []
    floats: list[float] = []
    clocks: list[int] = []
    node.create_subscription(JointState, '/joint_states',
                             lambda m: states.append(m.position[0]), STATE_QOS)
    node.create_subscription(Float64, '/renamed', lambda m: floats.append(m.data), STATE_QOS)
    node.create_subscription(Clock, '/clock', lambda m: clocks.append(
        m.clock.sec * 1_000_000_000 + m.clock.nanosec), 100)
    argv = node_command('bag_replay', overrides={
        'bag': str(tmp_path / 'foreign'), 'clock': True, 'rate': 2.0, 'start_delay_s': 0.5,
        'wait_for_subscribers': 1},
        scratch_dir=tmp_path) + ['-r', '/f:=/renamed']
    proc = NodeProcess(argv, log_path=tmp_path / 'replay.log')
    assert spin_until(executor, lambda: not proc.alive() and len(states) >= 100, 30), proc.log()
    spin_until(executor, lambda: False, 0.2)
    assert proc.close() == 0, proc.log()
    assert states == [v for _, v in sent]
    assert floats == [-i / 2.0 for i in range(100)]
    assert clocks and clocks == sorted(clocks)
    assert sent[0][0] <= clocks[0] and clocks[-1] <= sent[-1][0] + 1

    states.clear()
    floats.clear()
    only = NodeProcess(node_command('bag_replay', overrides={
        'bag': str(tmp_path / 'foreign'), 'topics': ['/f'], 'rate': 4.0,
        'start_offset_s': 0.5, 'start_delay_s': 0.5, 'wait_for_subscribers': 1},
        scratch_dir=tmp_path / 'o')
        + ['-r', '/f:=/renamed'], log_path=tmp_path / 'only.log')
    assert spin_until(executor, lambda: not only.alive(), 30), only.log()
    spin_until(executor, lambda: False, 0.2)
    assert only.close() == 0
    assert states == []
    assert floats == [-i / 2.0 for i in range(50, 100)]  # from 0.5 s on


def test_replay_loops_until_stopped(ros: tuple[Any, Any], tmp_path: Path) -> None:
    from rclpy.node import Node
    from std_msgs.msg import Float64

    from rbla_ros.nodes.common import STATE_QOS

    _foreign_bag(tmp_path / 'l')
    context, executor = ros
    node = Node('loop_sink', context=context)
    executor.add_node(node)
    got: list[float] = []
    node.create_subscription(Float64, '/f', lambda m: got.append(m.data), STATE_QOS)
    proc = NodeProcess(node_command('bag_replay', overrides={
        'bag': str(tmp_path / 'l'), 'topics': ['/f'], 'loop': True, 'rate': 10.0,
        'start_delay_s': 0.5, 'wait_for_subscribers': 1}, scratch_dir=tmp_path),
        log_path=tmp_path / 'loop.log')
    try:
        assert spin_until(executor, lambda: len(got) >= 250, 30), proc.log()
    finally:
        code = proc.close()
    assert code == 0, proc.log()
    one_pass = [-i / 2.0 for i in range(100)]
    assert got[:200] == one_pass + one_pass


def test_replay_refuses_bad_bags(ros: tuple[Any, Any], tmp_path: Path) -> None:
    """Missing metadata.yaml: exit 2 and why.  A truncated .mcap: its prefix is played, then
    exit 3 with the error."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from rbla_ros.nodes.common import STATE_QOS

    _foreign_bag(tmp_path / 'b')
    (tmp_path / 'b' / 'metadata.yaml').rename(tmp_path / 'saved.yaml')
    proc = NodeProcess(node_command('bag_replay', overrides={'bag': str(tmp_path / 'b')},
                                    scratch_dir=tmp_path), log_path=tmp_path / 'r1.log')
    assert finish(proc, 20) == 2
    assert 'no metadata.yaml' in proc.log()

    # rosbags writes its whole bag as one chunk, so cut one of ours, which has many.
    data = (BAGS / 'rig_k0p72' / 'rig_k0p72_0.mcap').read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[: len(data) // 3])
    full = [m.position[0] for m in rosbags_messages(BAGS / 'rig_k0p72')['/joint_states']]
    context, executor = ros
    node = Node('cut_sink', context=context)
    executor.add_node(node)
    got: list[float] = []
    node.create_subscription(JointState, '/joint_states', lambda m: got.append(m.position[0]),
                             STATE_QOS)
    proc = NodeProcess(node_command('bag_replay', overrides={
        'bag': str(cut), 'rate': 5.0, 'start_delay_s': 0.5, 'wait_for_subscribers': 1,
        'topics': ['/joint_states']},
        scratch_dir=tmp_path / 'c'), log_path=tmp_path / 'r2.log')
    assert spin_until(executor, lambda: not proc.alive(), 30)
    spin_until(executor, lambda: False, 0.2)
    assert proc.close() == 3, proc.log()
    assert 'truncated' in proc.log() or 'damaged' in proc.log()
    # In order and from the bag's start; the sink spins one callback at a time and may drop
    # some at 5x speed, so a subsequence of the valid prefix (a third of the file holds about
    # a third of the samples: at least a fifth must arrive).
    assert len(full) // 5 < len(got) < len(full) and got[0] == full[0]
    remaining = iter(full)
    assert all(any(v == w for w in remaining) for v in got)
    assert 'played' in proc.log()


@pytest.mark.parametrize(('bag', 'params', 'overrides'), [
    ('rig_k0p72', RIG_YAML, {'spring_stiffness_n_per_mm': 0.72, 'lockstep': True}),
    ('sedan_udds_300s', SEDAN_YAML, {}),
])
def test_sample_bags_replay_with_no_difference(bag: str, params: str,
                                               overrides: dict[str, object],
                                               tmp_path: Path) -> None:
    """Each bag in bags/ replayed into a fresh mode_controller (same parameters, sim time).

    The controller runs in lock-step for both: its answers then depend on the bag alone, so
    a host that stops this machine's processes cannot make a difference.  (The rig bag is a
    wall-time recording: its samples are stepped in log-time order, and the gear changes
    compared within regression_tolerance_s.  The wall-time controller's run is the next test.)
    """
    controller = NodeProcess(node_command('mode_controller', params_file=params, overrides={
        **overrides, 'use_sim_time': True}, scratch_dir=tmp_path), log_path=tmp_path / 'c.log')
    try:
        replay = NodeProcess(node_command('bag_replay', overrides={
            'bag': str(BAGS / bag), 'mode': 'regression',
            'report_file': str(tmp_path / 'report.csv')}, scratch_dir=tmp_path / 'r'),
            log_path=tmp_path / 'replay.log')
        code = finish(replay, 120)
    finally:
        controller.close()
    assert code == 0, replay.log() + controller.log()
    assert 'no difference' in replay.log()
    import csv

    rows = list(csv.DictReader(open(tmp_path / 'report.csv', encoding='utf-8')))
    gears = {s: [r['gear'] for r in rows if r['source'] == s] for s in ('recorded', 'replayed')}
    assert gears['recorded'] and gears['recorded'] == gears['replayed']


#: The full threshold of a controller whose strap limit is 4.0 rad (config/rig.yaml margins).
FULL_AT_4 = 4.0 - math.pi / 16 - 0.05 - 0.2


def test_a_wall_time_controller_with_a_lower_limit_idles_where_the_bag_crosses_it(
        tmp_path: Path) -> None:
    """The rig bag played on its schedule to a wall-time controller whose strap limit is 4.0
    rad, not 4.8: the recorded stop at full charge (10.34 s) is a difference, exit 1.

    Where the new controller stops: its full threshold is 4.0 - pi / 16 - 0.05 - 0.2 (the
    look-ahead, the charge and the slip margins, as for 4.8 in test_nodes.py) = 3.55 rad, so
    it idles before the bag's spring passes 3.55 rad.  From then to the recorded launch the
    spring only winds further or holds, so nothing brakes again: the replayed gear is idle (1)
    throughout, from 0.1 s after the crossing (a stale-timeout idle, which a busy host can
    cause, is idle too).  Played at twice the recorded speed; the controller is on sim time.
    """
    from rosbags.highlevel import AnyReader

    controller = NodeProcess(node_command('mode_controller', params_file=RIG_YAML, overrides={
        'spring_stiffness_n_per_mm': 0.72, 'spring_angle_max_rad': 4.0, 'use_sim_time': True},
        scratch_dir=tmp_path), log_path=tmp_path / 'c.log')
    try:
        replay = NodeProcess(node_command('bag_replay', overrides={
            'bag': str(BAGS / 'rig_k0p72'), 'mode': 'regression', 'rate': 2.0,
            'report_file': str(tmp_path / 'report.csv')}, scratch_dir=tmp_path / 'r'),
            log_path=tmp_path / 'replay.log')
        code = finish(replay, 120)
    finally:
        controller.close()
    log = replay.log()
    assert code == 1, log + controller.log()
    assert 'difference(s) in the gear changes' in log
    assert 'recorded change to gear 1' in log
    first, crossing, launch = None, None, None
    with AnyReader([BAGS / 'rig_k0p72'], default_typestore=typestore()) as reader:
        for conn, log_ns, raw in reader.messages():
            first = log_ns if first is None else min(first, log_ns)
            msg = reader.deserialize(raw, conn.msgtype)
            if (conn.topic == '/joint_states' and crossing is None
                    and msg.position[list(msg.name).index('spring')] >= FULL_AT_4):
                crossing = log_ns
            if conn.topic == '/derailleur/gear' and msg.data == 2 and launch is None:
                launch = log_ns
    assert first is not None and crossing is not None and launch is not None
    window = ((crossing - first) * 1e-9 + 0.1, (launch - first) * 1e-9 - 0.1)
    import csv

    replayed = [(float(r['t_s']), int(r['gear']))
                for r in csv.DictReader(open(tmp_path / 'report.csv', encoding='utf-8'))
                if r['source'] == 'replayed']
    before = [g for t, g in replayed if t <= window[0]]
    inside = [(t, g) for t, g in replayed if window[0] < t < window[1]]
    assert before and before[-1] == 1 and not inside, (window, replayed)


def test_regression_reports_a_changed_controller(tmp_path: Path) -> None:
    """A controller whose charge limit is lower answers differently: exit 1, with times."""
    controller = NodeProcess(node_command('mode_controller', params_file=SEDAN_YAML, overrides={
        'use_sim_time': True, 'spring_angle_max_rad': 6.0}, scratch_dir=tmp_path),
        log_path=tmp_path / 'c.log')
    try:
        replay = NodeProcess(node_command('bag_replay', overrides={
            'bag': str(BAGS / 'sedan_udds_300s'), 'mode': 'regression',
            'report_file': str(tmp_path / 'report.csv')},
            scratch_dir=tmp_path / 'r'), log_path=tmp_path / 'replay.log')
        code = finish(replay, 120)
    finally:
        controller.close()
    log = replay.log()
    assert code == 1, log
    assert 'difference(s) in the lock-step answers' in log
    assert 't = ' in log and 'recorded gear' in log and 'replayed gear' in log
    # The report holds every decision: one recorded and one replayed answer per stamp (3001
    # states, 0 to 300 s every 0.1 s), and the stamps where they differ are those listed.
    import csv

    rows = list(csv.DictReader(open(tmp_path / 'report.csv', encoding='utf-8')))
    by = {s: {r['t_s']: r['gear'] for r in rows if r['source'] == s}
          for s in ('recorded', 'replayed')}
    assert len(by['recorded']) == len(by['replayed']) == 3001
    differing = sum(1 for t in by['recorded'] if by['recorded'][t] != by['replayed'][t])
    assert f'{differing} difference(s)' in log
