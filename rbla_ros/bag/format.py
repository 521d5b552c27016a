"""rosbag2 (Jazzy) bags in MCAP: layout, metadata.yaml v9, schemas, QoS, reading and recovery.

No rclpy here: the logger and replay nodes hand this module bytes, times and plain QoS values.
The MCAP records are written and read by the ``mcap`` library; this module only decides what
goes into them, the way rosbag2's ``rosbag2_storage_mcap`` plugin does (Jazzy):

* one bag is a directory ``NAME/`` with ``metadata.yaml`` and ``NAME_0.mcap``, ``NAME_1.mcap``…;
* the MCAP header profile is ``ros2``;
* a schema per message type: name ``pkg/msg/Type``, encoding ``ros2msg``, and the text built as
  ``LocalMessageDefinitionSource::get_full_text`` builds it (:func:`message_definition`);
* a channel per topic: message encoding ``cdr``, metadata ``offered_qos_profiles`` (the YAML of
  the publishers' QoS profiles) and ``topic_type_hash`` (``RIHS01_…``);
* a metadata record ``rosbag2`` with key ``serialized_metadata``, the bag metadata in YAML, in
  every file;
* message log time = receive time, publish time = the publisher's source timestamp.

Unlike rosbag2's default, chunks are zstd-compressed and carry CRCs, so that a damaged chunk is
detected rather than played.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
import io
from pathlib import Path
import re
import struct
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer
import yaml
import zstandard

from rbla_ros.errors import BagError

ROS_DISTRO = 'jazzy'
METADATA_VERSION = 9
METADATA_FILE = 'metadata.yaml'
PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
LIBRARY = 'rbla_ros mcap_logger (python mcap)'
DELIMITER = '=' * 80

# rmw enums, by value, with rmw_qos_*_policy_to_str()'s names (rosbag2 writes the names in v9).
HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
               4: 'best_available'}
DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
              4: 'best_available'}
LIVELINESS = {0: 'system_default', 1: 'automatic', 2: 'manual_by_node', 3: 'manual_by_topic',
              4: 'unknown', 5: 'best_available'}
#: RMW_DURATION_INFINITE, as rosbag2 writes it: {sec: 9223372036, nsec: 854775807}.
INFINITE_NS = 2**63 - 1


#: What reading a damaged or truncated MCAP file raises: the mcap library's own errors, short or
#: garbled records (EOFError, struct.error, ValueError, KeyError, IndexError), a corrupt
#: zstd chunk, and a length field so wrong that its allocation fails.
DAMAGE: tuple[type[BaseException], ...] = (McapError, ValueError, EOFError, OSError,
                                           MemoryError, KeyError, IndexError, struct.error,
                                           zstandard.ZstdError)


# -- QoS ----------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Qos:
    """One offered QoS profile, as rosbag2 stores it.  Durations in ns; enums by rmw value."""

    history: int = 1
    depth: int = 10
    reliability: int = 1
    durability: int = 2
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: int = 1
    liveliness_lease_duration_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def to_yaml(self) -> dict[str, Any]:
        """The rosbag2 metadata v9 form: policy names, durations as {sec, nsec}."""
        return {
            'history': HISTORY[self.history],
            'depth': self.depth,
            'reliability': RELIABILITY[self.reliability],
            'durability': DURABILITY[self.durability],
            'deadline': _duration(self.deadline_ns),
            'lifespan': _duration(self.lifespan_ns),
            'liveliness': LIVELINESS[self.liveliness],
            'liveliness_lease_duration': _duration(self.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_yaml(cls, node: dict[str, Any]) -> Qos:
        """Parse one profile, written by rosbag2 as policy names (v9) or numbers (v8 and older)."""
        try:
            return cls(
                history=_policy(node['history'], HISTORY),
                depth=int(node['depth']),
                reliability=_policy(node['reliability'], RELIABILITY),
                durability=_policy(node['durability'], DURABILITY),
                deadline_ns=_nanoseconds(node.get('deadline')),
                lifespan_ns=_nanoseconds(node.get('lifespan')),
                liveliness=_policy(node.get('liveliness', 1), LIVELINESS),
                liveliness_lease_duration_ns=_nanoseconds(node.get('liveliness_lease_duration')),
                avoid_ros_namespace_conventions=bool(
                    node.get('avoid_ros_namespace_conventions', False)),
            )
        except (KeyError, TypeError, ValueError) as err:
            raise BagError(f'offered_qos_profiles: cannot read {node!r} ({err})') from err


def _duration(ns: int) -> dict[str, int]:
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def _nanoseconds(node: Any) -> int:
    if node is None:
        return INFINITE_NS
    ns = int(node['sec']) * 1_000_000_000 + int(node['nsec'])
    # The "infinite" values of Foxy-era rmw implementations mean RMW_DURATION_INFINITE.
    if ns >= INFINITE_NS or (int(node['sec']), int(node['nsec'])) in (
            (0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF)):
        return INFINITE_NS
    return ns


def _policy(value: Any, names: dict[int, str]) -> int:
    if isinstance(value, str):
        for number, name in names.items():
            if name == value:
                return number
        raise ValueError(f'unknown policy {value!r}')
    number = int(value)
    if number not in names:
        raise ValueError(f'unknown policy value {number}')
    return number


def qos_profiles_yaml(profiles: list[Qos]) -> str:
    """The channel metadata ``offered_qos_profiles``: a YAML sequence, as rosbag2 dumps it."""
    return str(yaml.safe_dump([p.to_yaml() for p in profiles], sort_keys=False,
                              default_flow_style=False))


def parse_qos_profiles(text: str) -> list[Qos]:
    """Inverse of :func:`qos_profiles_yaml`, also for the older numeric form."""
    if not text.strip():
        return []
    try:
        nodes = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise BagError(f'offered_qos_profiles is not YAML: {err}') from err
    if not isinstance(nodes, list):
        raise BagError(f'offered_qos_profiles is not a list: {text[:80]!r}')
    return [Qos.from_yaml(n) for n in nodes]


# -- message definitions ----------------------------------------------------------------------

# The three regular expressions and the primitive set of rosbag2's
# local_message_definition_source.cpp (Jazzy).
TYPE_NAME = re.compile(r'^([a-zA-Z0-9_]+)/(?:msg/|srv/)?([a-zA-Z0-9_]+)$')
FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
PRIMITIVES = frozenset({'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
                        'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string'})


def message_definition(type_name: str, share_dir: Callable[[str], Path]) -> str:
    r"""The ``ros2msg`` schema text of ``type_name``, exactly as rosbag2 Jazzy builds it.

    The root type's .msg text, then each dependency the first time it is met, depth first and
    in sorted order within one message (rosbag2 keeps them in a ``std::set``): ``\n``, a line
    of 80 ``=``, ``MSG: pkg/Type`` and that type's .msg text.  ``share_dir(pkg)`` is the
    package's installed share directory (the ament index lookup, done by the caller).
    """
    seen: set[str] = set()

    def text_of(name: str) -> tuple[str, list[str]]:
        match = TYPE_NAME.match(name)
        if not match:
            raise BagError(f'{name}: not a message type name (pkg/msg/Type)')
        package, short = match.groups()
        path = share_dir(package) / 'msg' / f'{short}.msg'
        try:
            text = path.read_text(encoding='utf-8')
        except OSError as err:
            raise BagError(f'{name}: no message definition at {path} ({err.strerror})') from err
        deps = set()
        for field_type in FIELD_TYPE.findall(text):
            if field_type in PRIMITIVES:
                continue
            deps.add(field_type if '/' in field_type else f'{package}/{field_type}')
        return text, sorted(deps)

    def full(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f'{type_name}: message definitions nest too deep')
        text, deps = text_of(name)
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                text += f'\n{DELIMITER}\nMSG: {dep}\n' + full(dep, depth - 1)
        return text

    return full(type_name, 50)


# -- metadata ---------------------------------------------------------------------------------

@dataclass
class BagTopic:
    """A topic of a bag, as metadata.yaml and the channel records describe it."""

    name: str
    type: str
    qos: list[Qos] = field(default_factory=list)
    type_hash: str = ''
    message_count: int = 0
    serialization_format: str = MESSAGE_ENCODING
    #: The schema text, where it was read from a channel's schema record ('' otherwise).
    definition: str = ''

    def to_yaml(self) -> dict[str, Any]:
        """One ``topics_with_message_count`` entry."""
        return {'topic_metadata': {'name': self.name, 'type': self.type,
                                   'serialization_format': self.serialization_format,
                                   'offered_qos_profiles': [q.to_yaml() for q in self.qos],
                                   'type_description_hash': self.type_hash},
                'message_count': self.message_count}


@dataclass
class BagFile:
    """One ``NAME_i.mcap`` of a bag."""

    path: str
    start_ns: int = 0
    end_ns: int = 0
    message_count: int = 0


def bag_metadata(topics: list[BagTopic], files: list[BagFile]) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` version 9, as ``rosbag2_storage::BagMetadata`` encodes."""
    counted = [f for f in files if f.message_count]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.end_ns for f in counted), default=0)
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f.message_count for f in files),
        'topics_with_message_count': [t.to_yaml() for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': [{'path': f.path,
                   'starting_time': {'nanoseconds_since_epoch': f.start_ns},
                   'duration': {'nanoseconds': f.end_ns - f.start_ns},
                   'message_count': f.message_count} for f in files],
        'custom_data': None,
        'ros_distro': ROS_DISTRO,
    }


def metadata_text(metadata: dict[str, Any]) -> str:
    """The text of metadata.yaml."""
    return str(yaml.safe_dump({'rosbag2_bagfile_information': metadata}, sort_keys=False,
                              default_flow_style=False))


def write_metadata_file(directory: Path, metadata: dict[str, Any]) -> None:
    """Write ``metadata.yaml`` through a temporary file, so a crash never leaves half of one."""
    target = directory / METADATA_FILE
    scratch = directory / (METADATA_FILE + '.tmp')
    try:
        scratch.write_text(metadata_text(metadata), encoding='utf-8')
        scratch.replace(target)
    except OSError as err:
        raise BagError(f'{target}: cannot write ({err.strerror})') from err


def read_metadata_file(directory: Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of a bag directory, checked enough to be used."""
    path = directory / METADATA_FILE
    if not path.is_file():
        raise BagError(f'{directory}: no {METADATA_FILE}; a rosbag2 bag directory needs one '
                       f'(after a crash: rbla_bag recover {directory})')
    try:
        doc = yaml.safe_load(path.read_text(encoding='utf-8'))
        info = doc['rosbag2_bagfile_information']
        if info['storage_identifier'] != 'mcap':
            raise BagError(f'{path}: storage {info["storage_identifier"]!r}, only mcap is read')
        if not isinstance(info['relative_file_paths'], list):
            raise BagError(f'{path}: relative_file_paths is not a list')
        return dict(info)
    except (yaml.YAMLError, KeyError, TypeError) as err:
        raise BagError(f'{path}: not a rosbag2 metadata file ({err!r})') from err


# -- writing ----------------------------------------------------------------------------------

class BagWriter:
    """Writes a rosbag2-layout MCAP bag; splits files by size or duration when asked.

    Every ``OSError`` (full disk, unwritable directory) becomes a :class:`BagError` naming the
    file.  What was flushed before it stays readable: chunks are complete records, and
    :func:`recover` rewrites them into a closed bag.
    """

    def __init__(self, directory: Path, *, chunk_size: int = 256 * 1024,
                 max_file_bytes: int = 0, max_file_duration_ns: int = 0,
                 library: str = LIBRARY) -> None:
        self.directory = Path(directory)
        if self.directory.exists():
            raise BagError(f'{self.directory}: already exists; a bag is never overwritten')
        try:
            self.directory.mkdir(parents=True)
        except OSError as err:
            raise BagError(f'{self.directory}: cannot create the bag ({err.strerror})') from err
        self._chunk_size = chunk_size
        self._max_bytes = max_file_bytes
        self._max_ns = max_file_duration_ns
        self._splits = bool(max_file_bytes or max_file_duration_ns)
        self._library = library
        self.topics: list[BagTopic] = []
        self._definitions: list[str] = []
        self.files: list[BagFile] = []
        self._channels: dict[int, int] = {}
        self._schemas: dict[str, int] = {}
        self._stream: io.BufferedWriter | None = None
        self._writer: Writer | None = None
        self._file_start_ns: int | None = None
        self.broken: BagError | None = None
        self._open_file()

    @property
    def current_path(self) -> Path:
        """The file being written."""
        return self.directory / self.files[-1].path

    def _guard(self, what: str, err: OSError) -> BagError:
        self.broken = BagError(f'{self.current_path}: {what} failed ({err.strerror}); what was '
                               f'flushed before is kept, see rbla_bag recover')
        return self.broken

    def _open_file(self) -> None:
        name = f'{self.directory.name}_{len(self.files)}.mcap'
        self.files.append(BagFile(name))
        try:
            self._stream = open(self.directory / name, 'wb')  # noqa: SIM115 (closed in _close)
            self._writer = Writer(self._stream, chunk_size=self._chunk_size,
                                  compression=CompressionType.ZSTD, index_types=IndexType.ALL,
                                  enable_crcs=True)
            self._writer.start(profile=PROFILE, library=self._library)
        except OSError as err:
            raise self._guard('opening', err) from err
        self._channels = {}
        self._schemas = {}
        self._file_start_ns = None
        for index in range(len(self.topics)):
            self._register(index)

    def _register(self, index: int) -> None:
        assert self._writer is not None
        topic = self.topics[index]
        schema = self._schemas.get(topic.type)
        if schema is None:
            schema = self._writer.register_schema(topic.type, SCHEMA_ENCODING,
                                                  self._definitions[index].encode())
            self._schemas[topic.type] = schema
        self._channels[index] = self._writer.register_channel(
            topic.name, MESSAGE_ENCODING, schema,
            {'offered_qos_profiles': qos_profiles_yaml(topic.qos),
             'topic_type_hash': topic.type_hash})

    def add_topic(self, name: str, type_name: str, definition: str, qos: list[Qos],
                  type_hash: str = '') -> int:
        """Register a topic; returns the index :meth:`write` takes."""
        self._check()
        self.topics.append(BagTopic(name, type_name, list(qos), type_hash))
        self._definitions.append(definition)
        try:
            self._register(len(self.topics) - 1)
        except OSError as err:
            raise self._guard('writing', err) from err
        return len(self.topics) - 1

    def write(self, index: int, data: bytes, log_ns: int, publish_ns: int = 0) -> None:
        """Append one serialized message, rolling to the next file first if one is full.

        This is the recorder's hot path (about 4 us, most of it in ``mcap``'s own
        ``add_message``), so the checks are inlined.
        """
        writer = self._writer
        if writer is None:
            self._check()
            return
        try:
            if self._file_start_ns is None:
                self._file_start_ns = log_ns
            elif self._splits and self._roll_due(log_ns):
                self._close_file()
                self._open_file()
                self._file_start_ns = log_ns
                writer = self._writer
                assert writer is not None
            writer.add_message(self._channels[index], log_ns, data, publish_ns or log_ns)
        except OSError as err:
            raise self._guard('writing', err) from err
        self.topics[index].message_count += 1
        file = self.files[-1]
        if not file.message_count or log_ns < file.start_ns:
            file.start_ns = log_ns
        if log_ns > file.end_ns:
            file.end_ns = log_ns
        file.message_count += 1

    def _roll_due(self, log_ns: int) -> bool:
        assert self._stream is not None and self._file_start_ns is not None
        return bool((self._max_bytes and self._stream.tell() >= self._max_bytes)
                    or (self._max_ns and log_ns - self._file_start_ns >= self._max_ns))

    def flush(self) -> None:
        """Close the open chunk and hand it to the OS: a crash now loses nothing written."""
        self._check()
        assert self._writer is not None
        try:
            self._writer.flush()
        except OSError as err:
            raise self._guard('flushing', err) from err

    def metadata(self) -> dict[str, Any]:
        """The bag metadata so far."""
        return bag_metadata(self.topics, self.files)

    def _close_file(self) -> None:
        assert self._writer is not None and self._stream is not None
        self._writer.add_metadata('rosbag2', {'serialized_metadata': yaml.safe_dump(
            self.metadata(), sort_keys=False, default_flow_style=False)})
        self._writer.finish()
        self._stream.close()
        self._writer = None
        self._stream = None

    def close(self) -> dict[str, Any]:
        """Finish the last file (summary, indexes, metadata record) and write metadata.yaml."""
        if self.broken is not None:
            self.abandon()
            raise self.broken
        if self._writer is not None:
            try:
                self._close_file()
            except OSError as err:
                self.abandon()
                raise self._guard('closing', err) from err
        metadata = self.metadata()
        write_metadata_file(self.directory, metadata)
        return metadata

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: object) -> None:
        """Close the bag, also when the block raised, so that what was written stays readable.

        If the block raised, a failure to close is not raised over it: the file is let go.
        """
        if self._writer is None and self.broken is None:
            return  # closed already
        if error is None:
            self.close()
            return
        try:
            self.close()
        except BagError:
            pass  # the block's own error is the one to report

    def abandon(self) -> None:
        """After a write error: let go of the file without writing anything more."""
        if self._stream is not None:
            try:
                self._stream.close()
            except OSError:
                pass  # the data that could not be written is what the error already reported
        self._writer = None
        self._stream = None

    def _check(self) -> None:
        if self.broken is not None:
            raise self.broken
        if self._writer is None:
            raise BagError(f'{self.directory}: the bag is closed')


# -- reading ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class BagMessage:
    """One serialized message read back, with its channel's topic and type."""

    topic: str
    type: str
    data: bytes
    log_time_ns: int
    publish_time_ns: int


@dataclass
class ReadResult:
    """What a read found: the messages' topics, and the error that stopped it, if any."""

    topics: dict[str, BagTopic] = field(default_factory=dict)
    error: BagError | None = None
    messages: int = 0


def bag_files(path: Path) -> tuple[list[Path], dict[str, Any] | None]:
    """The .mcap files of a bag directory (from metadata.yaml) or of a bare .mcap file."""
    path = Path(path)
    if path.is_dir():
        info = read_metadata_file(path)
        files = [path / f for f in info['relative_file_paths']]
        for f in files:
            if not f.is_file():
                raise BagError(f'{path}: metadata.yaml lists {f.name}, which is missing')
        return files, info
    if path.is_file():
        return [path], None
    raise BagError(f'{path}: no such bag (a rosbag2 directory or an .mcap file)')


def read_bag(path: Path, result: ReadResult | None = None) -> Iterator[BagMessage]:
    """Every message of the bag in file order, with its channel's topic and type.

    The files are read as streams, record by record, with chunk CRCs checked.  A truncated or
    damaged file ends the read: the messages before the damage have been yielded, and the
    error is put in ``result.error`` (a :class:`BagError` naming file, offset and problem).
    """
    result = result if result is not None else ReadResult()
    files, _ = bag_files(path)
    for file in files:
        for record in _records(file, result):
            if isinstance(record, Message):
                topic = result.topics.get(_channel_key(file, record.channel_id))
                if topic is None:
                    result.error = BagError(f'{file}: message on unknown channel '
                                            f'{record.channel_id}')
                    return
                topic.message_count += 1
                result.messages += 1
                yield BagMessage(topic.name, topic.type, record.data, record.log_time,
                                 record.publish_time)
        if result.error is not None:
            return


def _channel_key(file: Path, channel_id: int) -> str:
    return f'{file}#{channel_id}'


def _records(file: Path, result: ReadResult) -> Iterator[Any]:
    """Records of one file; channels are entered into ``result.topics`` as they come."""
    schemas: dict[int, Schema] = {}
    by_name = {t.name: t for t in result.topics.values()}
    try:
        stream = open(file, 'rb')  # noqa: SIM115 (closed below)
    except OSError as err:
        result.error = BagError(f'{file}: cannot open ({err.strerror})')
        return
    with stream:
        reader = StreamReader(stream, validate_crcs=True)
        try:
            for record in reader.records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    schema = schemas.get(record.schema_id)
                    topic = by_name.get(record.topic) or BagTopic(
                        record.topic, schema.name if schema else '',
                        parse_qos_profiles(record.metadata.get('offered_qos_profiles', '')),
                        record.metadata.get('topic_type_hash', ''),
                        serialization_format=record.message_encoding,
                        definition=schema.data.decode() if schema else '')
                    by_name[record.topic] = topic
                    result.topics[_channel_key(file, record.id)] = topic
                elif isinstance(record, Footer):
                    return
                yield record
        except DAMAGE + (BagError,) as err:
            offset = stream.tell()
            result.error = BagError(f'{file}: damaged or truncated near byte {offset} '
                                    f'({type(err).__name__}: {err}); the messages before it '
                                    f'were read')
        else:
            result.error = BagError(f'{file}: ends without an MCAP footer (truncated)')


def bag_topics(path: Path) -> dict[str, BagTopic]:
    """The topics of a bag: from metadata.yaml, or from a complete file's summary, or by a scan.

    Keyed by topic name.  Message counts are the recorded ones where the bag says them.
    """
    files, info = bag_files(path)
    topics: dict[str, BagTopic] = {}
    if info is not None:
        for entry in info.get('topics_with_message_count') or []:
            meta = entry['topic_metadata']
            qos = meta.get('offered_qos_profiles') or []
            profiles = (parse_qos_profiles(qos) if isinstance(qos, str)
                        else [Qos.from_yaml(q) for q in qos])
            topics[meta['name']] = BagTopic(meta['name'], meta['type'], profiles,
                                            meta.get('type_description_hash', ''),
                                            int(entry.get('message_count', 0)),
                                            meta.get('serialization_format', MESSAGE_ENCODING))
        return topics
    file = files[0]
    try:
        with open(file, 'rb') as stream:
            summary = make_reader(stream).get_summary()
    except DAMAGE:  # a damaged file has no usable summary: scan it
        summary = None
    if summary is not None:
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        for channel in summary.channels.values():
            schema = summary.schemas.get(channel.schema_id)
            topics[channel.topic] = BagTopic(
                channel.topic, schema.name if schema else '',
                parse_qos_profiles(channel.metadata.get('offered_qos_profiles', '')),
                channel.metadata.get('topic_type_hash', ''), counts.get(channel.id, 0),
                channel.message_encoding)
        return topics
    result = ReadResult()
    for _ in read_bag(file, result):
        pass
    return {t.name: t for t in result.topics.values()}


# -- recovery ---------------------------------------------------------------------------------

@dataclass
class Recovery:
    """What :func:`recover` wrote and what stopped it in each file."""

    output: Path
    messages: int
    files: int
    errors: list[str]


def recover(source: Path, output: Path | None = None) -> Recovery:
    """Rewrite what is readable of a bag into a new, closed bag with metadata.yaml.

    ``source`` is a bag directory (with or without metadata.yaml: the ``*_N.mcap`` files are
    taken in index order) or one .mcap file.  A file cut short by a crash loses only what had
    not been flushed, at most the open chunk.  ``output`` defaults to ``SOURCE_recovered`` and is
    never overwritten.
    """
    source = Path(source)
    if source.is_dir():
        files = sorted(source.glob('*.mcap'), key=_file_index)
        if not files:
            raise BagError(f'{source}: no .mcap files to recover')
    elif source.is_file():
        files = [source]
    else:
        raise BagError(f'{source}: no such bag')
    stem = source.name[:-5] if source.suffix == '.mcap' else source.name
    output = Path(output) if output is not None else source.with_name(f'{stem}_recovered')
    indexes: dict[str, int] = {}
    errors: list[str] = []
    count = 0
    with BagWriter(output, library='rbla_ros recover (python mcap)') as writer:
        for file in files:
            result = ReadResult()
            for message in read_bag(file, result):
                index = indexes.get(message.topic)
                if index is None:
                    topic = next(t for t in result.topics.values() if t.name == message.topic)
                    index = writer.add_topic(topic.name, topic.type, topic.definition,
                                             topic.qos, topic.type_hash)
                    indexes[message.topic] = index
                writer.write(index, message.data, message.log_time_ns, message.publish_time_ns)
                count += 1
            if result.error is not None:
                errors.append(str(result.error))
    return Recovery(output, count, len(files), errors)


def _file_index(path: Path) -> tuple[int, str]:
    match = re.search(r'_(\d+)\.mcap$', path.name)
    return (int(match.group(1)) if match else -1, path.name)


def embedded_metadata(file: Path) -> dict[str, Any] | None:
    """The ``rosbag2`` metadata record of a complete file, parsed (None if it has none)."""
    with open(file, 'rb') as stream:
        for record in StreamReader(stream).records:
            if isinstance(record, Metadata) and record.name == 'rosbag2':
                loaded = yaml.safe_load(record.metadata['serialized_metadata'])
                return dict(loaded) if isinstance(loaded, dict) else None
    return None


class SequenceGaps:
    """Messages lost on one topic, counted from the writers' publication sequence numbers.

    The middleware numbers each writer's messages 1, 2, 3 ... but does not say which writer a
    message came from, so each number continues the writer track whose last number is the
    closest below it (each writer's messages arrive in order); a number no track can continue
    starts a new track (a new writer, or a late joiner's first message) and counts nothing.
    A gap in a track is that many messages lost.
    """

    def __init__(self) -> None:
        self._tracks: list[int] = []
        self.lost = 0

    def add(self, sequence: int | None) -> None:
        """One received message's publication sequence number (None: the rmw gives none)."""
        if sequence is None:
            return
        best = -1
        for i, last in enumerate(self._tracks):
            if last < sequence and (best < 0 or last > self._tracks[best]):
                best = i
        if best < 0:
            self._tracks.append(sequence)
            return
        self.lost += sequence - self._tracks[best] - 1
        self._tracks[best] = sequence
