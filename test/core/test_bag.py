"""The bag format without ROS: schema text, QoS, metadata, damage, recovery, splitting.

Messages are serialized with ``rosbags``' CDR serializer (an independent implementation), and
bags are read back with ``rosbags`` and with ``mcap`` + ``mcap_ros2``, never only with the
project's own reader.
"""

from __future__ import annotations

import functools
from pathlib import Path
import subprocess
import sys
from typing import Any

from conftest import ROOT
import pytest

from rbla_ros.bag.format import (
    BagWriter,
    DELIMITER,
    embedded_metadata,
    message_definition,
    parse_qos_profiles,
    Qos,
    qos_profiles_yaml,
    read_bag,
    ReadResult,
    recover,
)
from rbla_ros.errors import BagError

SHARE = Path(sys.prefix) / 'share'
BAGS = ROOT / 'bags'


def share_dir(package: str) -> Path:
    return SHARE / package


def msg_text(package: str, name: str) -> str:
    return (SHARE / package / 'msg' / f'{name}.msg').read_text(encoding='utf-8')


def test_joint_state_schema_is_built_as_rosbag2_builds_it() -> None:
    """rosbag2 Jazzy: root text, then each dependency once, depth first, sorted per message.

    JointState names one type, std_msgs/Header, whose only dependency is builtin_interfaces/Time,
    so the text is JointState.msg, then Header, then Time, each after a line of 80 '=' and a
    ``MSG: pkg/Type`` line.
    """
    expected = (msg_text('sensor_msgs', 'JointState')
                + '\n' + '=' * 80 + '\nMSG: std_msgs/Header\n' + msg_text('std_msgs', 'Header')
                + '\n' + '=' * 80 + '\nMSG: builtin_interfaces/Time\n'
                + msg_text('builtin_interfaces', 'Time'))
    assert message_definition('sensor_msgs/msg/JointState', share_dir) == expected
    assert DELIMITER == '=' * 80


def test_diagnostic_array_dependencies_are_sorted_and_nested() -> None:
    """DiagnosticArray needs DiagnosticStatus (which needs KeyValue) and std_msgs/Header.

    Sorted, ``diagnostic_msgs/DiagnosticStatus`` comes before ``std_msgs/Header``, and KeyValue
    follows its parent before Header does (depth first).
    """
    text = message_definition('diagnostic_msgs/msg/DiagnosticArray', share_dir)
    heads = [line for line in text.splitlines() if line.startswith('MSG: ')]
    assert heads == ['MSG: diagnostic_msgs/DiagnosticStatus', 'MSG: diagnostic_msgs/KeyValue',
                     'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']
    assert text.startswith(msg_text('diagnostic_msgs', 'DiagnosticArray'))


def test_schema_text_parses_with_mcap_ros2() -> None:
    from mcap_ros2._dynamic import generate_dynamic

    for name in ('sensor_msgs/msg/JointState', 'diagnostic_msgs/msg/DiagnosticArray',
                 'std_msgs/msg/Float64'):
        assert name in generate_dynamic(name, message_definition(name, share_dir))


def test_unknown_type_is_a_clear_error() -> None:
    with pytest.raises(BagError, match='no_such_msgs/msg/Nope'):
        message_definition('no_such_msgs/msg/Nope', share_dir)
    with pytest.raises(BagError, match='not a message type name'):
        message_definition('JointState', share_dir)


def test_qos_yaml_round_trip_and_old_numeric_form() -> None:
    qos = Qos(history=1, depth=100, reliability=1, durability=1, deadline_ns=2_500_000_000)
    text = qos_profiles_yaml([qos])
    assert 'reliability: reliable' in text and 'durability: transient_local' in text
    assert 'sec: 9223372036' in text and 'nsec: 854775807' in text  # RMW_DURATION_INFINITE
    assert parse_qos_profiles(text) == [qos]
    # rosbag2 before metadata v9 wrote the enums as numbers, and Foxy's Fast DDS wrote
    # {2147483647, 4294967295} for "infinite".
    old = ('- history: 1\n  depth: 5\n  reliability: 2\n  durability: 2\n'
           '  deadline: {sec: 2147483647, nsec: 4294967295}\n'
           '  lifespan: {sec: 0, nsec: 0}\n  liveliness: 1\n'
           '  liveliness_lease_duration: {sec: 1, nsec: 0}\n'
           '  avoid_ros_namespace_conventions: false\n')
    (parsed,) = parse_qos_profiles(old)
    assert (parsed.reliability, parsed.deadline_ns, parsed.lifespan_ns,
            parsed.liveliness_lease_duration_ns) == (2, 2**63 - 1, 0, 1_000_000_000)
    with pytest.raises(BagError, match='offered_qos_profiles'):
        parse_qos_profiles('- history: sometimes\n  depth: 1\n  reliability: 1\n'
                           '  durability: 1\n')


@functools.cache
def _jazzy() -> Any:
    """rosbags' Jazzy type store (building one takes milliseconds: once per session)."""
    from rosbags.typesys import get_typestore, Stores

    return get_typestore(Stores.ROS2_JAZZY)


def _float64(value: float) -> bytes:
    store = _jazzy()
    cls = store.types['std_msgs/msg/Float64']
    return bytes(store.serialize_cdr(cls(data=value), 'std_msgs/msg/Float64'))


def _float64_hash() -> str:
    """RIHS01 of std_msgs/msg/Float64, computed by rosbags (which checks it on reading)."""
    from rosbags.typesys import get_typestore, Stores

    return str(get_typestore(Stores.ROS2_JAZZY).hash_rihs01('std_msgs/msg/Float64'))


def write_float_bag(path: Path, values: list[float], **kwargs: int) -> BagWriter:
    writer = BagWriter(path, **kwargs)  # type: ignore[arg-type]
    index = writer.add_topic('/x', 'std_msgs/msg/Float64',
                             message_definition('std_msgs/msg/Float64', share_dir),
                             [Qos()], _float64_hash())
    for i, value in enumerate(values):
        writer.write(index, _float64(value), 1_000_000_000 + i * 1_000_000)
    return writer


def rosbags_values(path: Path) -> list[float]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores

    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        return [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages()]


def test_closed_bag_reads_with_rosbags_and_its_metadata_reader(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Reader

    values = [float(i) / 7 for i in range(500)]
    write_float_bag(tmp_path / 'b', values).close()
    assert sorted(p.name for p in (tmp_path / 'b').iterdir()) == ['b_0.mcap', 'metadata.yaml']
    with Reader(tmp_path / 'b') as reader:  # rosbags' own rosbag2 metadata.yaml parser
        assert reader.message_count == 500
        (conn,) = reader.connections
        assert conn.msgtype == 'std_msgs/msg/Float64'
        assert conn.ext.offered_qos_profiles[0].reliability.name.lower() == 'reliable'
    assert rosbags_values(tmp_path / 'b') == values


def test_the_writer_is_a_context_manager_that_keeps_what_was_written(tmp_path: Path) -> None:
    """Leaving the block closes the bag; leaving it by an exception closes it too, and the
    exception is the one raised (the 200 messages written before it stay readable)."""
    with write_float_bag(tmp_path / 'ok', [1.0, 2.0]) as writer:
        pass
    assert writer.metadata()['message_count'] == 2
    assert rosbags_values(tmp_path / 'ok') == [1.0, 2.0]
    values = [float(i) for i in range(200)]
    with pytest.raises(KeyError, match='the block failed'), \
            write_float_bag(tmp_path / 'crash', values):
        raise KeyError('the block failed')
    assert (tmp_path / 'crash' / 'metadata.yaml').exists()
    assert rosbags_values(tmp_path / 'crash') == values


def test_split_by_size_gives_numbered_files_in_metadata(tmp_path: Path) -> None:
    values = [float(i) for i in range(3000)]
    writer = write_float_bag(tmp_path / 's', values, chunk_size=4096, max_file_bytes=20_000)
    writer.close()
    files = sorted((tmp_path / 's').glob('*.mcap'))
    assert len(files) >= 2 and files[0].name == 's_0.mcap' and files[1].name == 's_1.mcap'
    assert rosbags_values(tmp_path / 's') == values


def test_split_by_duration(tmp_path: Path) -> None:
    """3000 messages 1 ms apart, files of at most 1 s of log time: three files."""
    values = [float(i) for i in range(3000)]
    write_float_bag(tmp_path / 'd', values, max_file_duration_ns=1_000_000_000).close()
    assert sorted(p.name for p in (tmp_path / 'd').glob('*.mcap')) == [
        'd_0.mcap', 'd_1.mcap', 'd_2.mcap']
    assert rosbags_values(tmp_path / 'd') == values


def test_existing_directory_is_never_overwritten(tmp_path: Path) -> None:
    (tmp_path / 'old').mkdir()
    (tmp_path / 'old' / 'keep.txt').write_text('x')
    with pytest.raises(BagError, match='already exists'):
        BagWriter(tmp_path / 'old')
    assert (tmp_path / 'old' / 'keep.txt').read_text() == 'x'


def test_truncated_file_yields_its_prefix_and_a_clear_error(tmp_path: Path) -> None:
    """Flushed every 100 messages, then cut in the middle of the last chunk."""
    writer = BagWriter(tmp_path / 't', chunk_size=1 << 20)
    index = writer.add_topic('/x', 'std_msgs/msg/Float64',
                             message_definition('std_msgs/msg/Float64', share_dir), [Qos()])
    for i in range(1000):
        writer.write(index, _float64(float(i)), 10 + i)
        if i % 100 == 99:
            writer.flush()
    writer.close()
    mcap = tmp_path / 't' / 't_0.mcap'
    data = mcap.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[: int(len(data) * 0.6)])
    result = ReadResult()
    got = [m.log_time_ns - 10 for m in read_bag(cut, result)]
    assert result.error is not None and 'cut.mcap' in str(result.error)
    assert got == list(range(len(got))) and 400 <= len(got) < 1000
    assert got[-1] % 100 == 99  # whole chunks only


def test_corrupt_chunk_is_detected_by_crc(tmp_path: Path) -> None:
    write_float_bag(tmp_path / 'c', [float(i) for i in range(2000)], chunk_size=4096).close()
    from mcap.reader import make_reader

    mcap = tmp_path / 'c' / 'c_0.mcap'
    with open(mcap, 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes  # type: ignore[union-attr]
    target = chunks[len(chunks) // 2]
    data = bytearray(mcap.read_bytes())
    # The last bytes of a chunk record are its compressed records: flip them.
    end = target.chunk_start_offset + target.chunk_length
    data[end - 40:end - 8] = bytes(b ^ 0xFF for b in data[end - 40:end - 8])
    mcap.write_bytes(bytes(data))
    result = ReadResult()
    got = list(read_bag(tmp_path / 'c', result))
    assert result.error is not None and 'c_0.mcap' in str(result.error)
    assert 0 < len(got) < 2000
    assert [m.log_time_ns for m in got] == [1_000_000_000 + i * 1_000_000 for i in range(len(got))]


def test_missing_metadata_is_a_clear_error(tmp_path: Path) -> None:
    write_float_bag(tmp_path / 'm', [1.0]).close()
    (tmp_path / 'm' / 'metadata.yaml').unlink()
    with pytest.raises(BagError, match='no metadata.yaml.*rbla_bag recover'):
        list(read_bag(tmp_path / 'm'))


def test_recover_rewrites_a_crashed_bag(tmp_path: Path) -> None:
    """A bag whose writer died: no metadata.yaml, no summary, the last chunk half written."""
    writer = write_float_bag(tmp_path / 'k', [float(i) for i in range(300)])
    writer.flush()
    index = 0
    for i in range(300, 400):  # in the open chunk, never flushed: lost
        writer.write(index, _float64(float(i)), 2_000_000_000 + i)
    writer.abandon()
    done = recover(tmp_path / 'k')
    assert done.output == tmp_path / 'k_recovered' and done.messages == 300
    assert rosbags_values(done.output) == [float(i) for i in range(300)]
    cli = subprocess.run([sys.executable, '-m', 'rbla_ros.bag.cli', 'recover',
                          str(tmp_path / 'k')], capture_output=True, text=True, cwd=ROOT)
    assert cli.returncode == 2 and 'already exists' in cli.stderr  # never overwritten


def test_bagtool_info_exit_status(tmp_path: Path) -> None:
    write_float_bag(tmp_path / 'i', [1.0, 2.0]).close()
    ok = subprocess.run([sys.executable, '-m', 'rbla_ros.bag.cli', 'info', str(tmp_path / 'i')],
                        capture_output=True, text=True, cwd=ROOT)
    assert ok.returncode == 0 and '/x' in ok.stdout and 'std_msgs/msg/Float64' in ok.stdout
    missing = subprocess.run([sys.executable, '-m', 'rbla_ros.bag.cli', 'info',
                              str(tmp_path / 'nope')], capture_output=True, text=True, cwd=ROOT)
    assert missing.returncode == 2 and 'no such bag' in missing.stderr


@pytest.mark.parametrize('name', ['rig_k0p72', 'sedan_udds_300s'])
def test_sample_bags_read_with_rosbags_and_mcap_ros2(name: str) -> None:
    """The project's own recordings open in both independent readers, with the ros2 profile,
    zstd chunks, a summary and the embedded ``rosbag2`` metadata record."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores

    bag = BAGS / name
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        topics = {c.topic for c in reader.connections}
        counted = sum(1 for _ in reader.messages())
        assert counted == reader.message_count
    assert {'/joint_states', '/derailleur/gear', '/diagnostics'} <= topics
    with open(bag / f'{name}_0.mcap', 'rb') as stream:
        reader2 = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader2.get_header().profile == 'ros2'
        summary = reader2.get_summary()
        assert summary is not None and summary.chunk_indexes
        assert {c.compression for c in summary.chunk_indexes} == {'zstd'}
        assert all(c.message_index_offsets for c in summary.chunk_indexes)
        assert [m.name for m in reader2.iter_metadata()] == ['rosbag2']
        decoded = sum(1 for _ in reader2.iter_decoded_messages())
    assert decoded == counted
    embedded = embedded_metadata(bag / f'{name}_0.mcap')
    assert embedded is not None and embedded['version'] == 9
    assert embedded['message_count'] == counted and embedded['ros_distro'] == 'jazzy'


def test_sequence_gaps_count_losses_per_writer() -> None:
    """Two writers interleaved, A numbered 1..10 and B 1..6, each in order.  A loses 4 and 5,
    B loses 3: three lost.  A late joiner's first number (a latched topic's 57) counts none."""
    from rbla_ros.bag.format import SequenceGaps

    gaps = SequenceGaps()
    a = [1, 2, 3, 6, 7, 8, 9, 10]
    b = [1, 2, 4, 5, 6]
    for pair in zip(a, b + [None] * 3, strict=True):
        for seq in pair:
            gaps.add(seq)
    assert gaps.lost == 3
    late = SequenceGaps()
    late.add(57)
    late.add(58)
    assert late.lost == 0


def test_topic_selection_follows_rosbag2s_rules() -> None:
    """An exclusion wins; hidden topics only when asked; no list and no pattern: everything."""
    from rbla_ros.bag.selection import TopicSelection
    from rbla_ros.errors import ConfigError

    every = TopicSelection.build([], '', '', False)
    assert every.wanted('/joint_states') and not every.wanted('/_internal/x')
    assert every.describe() == 'all topics'
    some = TopicSelection.build(['/demand'], '^/rbla/', 'energy', True)
    assert some.wanted('/demand') and some.wanted('/rbla/mode') and some.wanted('/rbla/_x')
    assert not some.wanted('/rbla/energy') and not some.wanted('/joint_states')
    assert some.describe() == "/demand + regex '^/rbla/'"
    with pytest.raises(ConfigError, match=r"^exclude_regex: '\(' is not a regular expression"):
        TopicSelection.build([], '', '(', False)


def test_subscription_qos_is_the_weakest_publishers() -> None:
    """Reliable only if every publisher is; transient local only if every publisher is."""
    from rbla_ros.bag.format import Qos
    from rbla_ros.bag.selection import subscription_qos

    reliable_latched = Qos(reliability=1, durability=1)
    best_effort = Qos(reliability=2, durability=2)
    assert subscription_qos([reliable_latched]) == (True, True)
    assert subscription_qos([reliable_latched, best_effort]) == (False, False)
    assert subscription_qos([Qos(reliability=1, durability=2)]) == (True, False)


def test_the_snapshot_ring_stays_bounded_over_ten_minutes(tmp_path: Path) -> None:
    """Ten minutes of a 1 kHz, 200 B stream (600 000 messages) through a ring that keeps 10 s:
    it never holds more than 10 s of messages (10 001 of them, 3.2 MB with 120 B of overhead
    each), and with a 1 MB cap never more than 1 MB.  A trigger at 5 min writes exactly the
    10 s before it and the 5 s after it: 15 001 messages."""
    from rbla_ros.bag.format import bag_topics
    from rbla_ros.bag.snapshot import ENTRY_OVERHEAD, SnapshotRecorder

    ms = 1_000_000
    for cap, bound in ((1 << 40, 10_001 * (200 + ENTRY_OVERHEAD)), (1 << 20, 1 << 20)):
        ring = SnapshotRecorder(tmp_path / f'cap{cap}', before_ns=10_000 * ms,
                                after_ns=5_000 * ms, max_bytes=cap)
        index = ring.add_topic('/js', 'std_msgs/msg/String', 'string data', [], '')
        payload = bytes(200)
        worst = 0
        for i in range(600_000):
            ring.write(index, payload, i * ms)
            worst = max(worst, ring.bytes)
            if i == 300_000 and cap > bound:
                (tmp_path / f'cap{cap}').mkdir()
                ring.trigger(i * ms)
        assert worst <= bound
        ring.close()
    topics = bag_topics(tmp_path / f'cap{1 << 40}' / 'snapshot_000')
    assert topics['/js'].message_count == 15_001
