"""mcap_logger: records topics, serialized, into a rosbag2 (Jazzy) MCAP bag."""

from __future__ import annotations

from collections.abc import Callable
import datetime
import itertools
from pathlib import Path
import sys
from typing import Any, cast

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.callback_groups import CallbackGroup, ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType, ROSClock
from rclpy.event_handler import QoSMessageLostInfo, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from std_srvs.srv import Trigger

from rbla_ros import graph
from rbla_ros.bag.format import BagWriter, message_definition, Qos, SequenceGaps
from rbla_ros.bag.selection import subscription_qos, TopicSelection
from rbla_ros.bag.snapshot import SnapshotRecorder
from rbla_ros.errors import BagError, ConfigError
from rbla_ros.nodes.common import (
    dds_transports,
    declare_all,
    diagnostic_level,
    DIAGNOSTICS_QOS,
    message_class,
    request_realtime,
    run,
    take_queued,
)
from rbla_ros.params import settings
from rbla_ros.params.settings import LoggerSettings, RealtimeSettings
from rbla_ros.params.specs import LOGGER_PARAMS

#: A snapshot stays open this long past its end, plus one drain period, for the messages logged
#: before its end that are still on their way [s].
SNAPSHOT_GRACE_S = 0.1
#: At most this many queued messages are taken per callback (see ``_writer_for``).
DRAIN = 256


class PolledGroup(ReentrantCallbackGroup):
    """A callback group whose entities the executor never waits on.

    rclpy's executor puts an entity in its wait set only if its group ``can_execute`` it, and
    every wake-up costs hundreds of microseconds of Python; the logger takes its messages on a
    timer instead (``drain_period_s``).
    """

    def can_execute(self, entity: Any) -> bool:
        """Never: the drain timer takes the messages."""
        return False


def share_dir(package: str) -> Path:
    """An interface package's share directory, from the ament index."""
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, OSError) as err:
        raise BagError(f'{package}: interface package not found in the ament index '
                       f'(AMENT_PREFIX_PATH)') from err


def offered_qos(profile: QoSProfile) -> Qos:
    """A publisher's QoS as rosbag2 stores it."""
    return Qos(history=int(profile.history), depth=int(profile.depth),
               reliability=int(profile.reliability), durability=int(profile.durability),
               deadline_ns=profile.deadline.nanoseconds, lifespan_ns=profile.lifespan.nanoseconds,
               liveliness=int(profile.liveliness),
               liveliness_lease_duration_ns=profile.liveliness_lease_duration.nanoseconds,
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def default_bag_name(now: datetime.datetime | None = None) -> str:
    """rosbag2's default bag name pattern, with this project's prefix."""
    return (now or datetime.datetime.now()).strftime('rbla_%Y_%m_%d-%H_%M_%S')


class McapLogger(Node):
    """Subscribes raw to the selected topics as they appear and writes every message.

    * **Selection:** ``topics`` (exact names), ``regex`` (added), ``exclude_regex`` (removed);
      with neither of the first two, every topic.  Hidden topics only on request.  A topic is
      taken once it has a publisher: its type is fixed then, and its publishers' QoS profiles
      are what the bag stores as ``offered_qos_profiles``.
    * **Subscription QoS**, as rosbag2 adapts it: reliable only if every publisher is, transient
      local only if every publisher is, keep-last ``queue_depth``.
    * **Times:** log time = receive time on the node clock (sim time with ``use_sim_time``),
      publish time = the publisher's source timestamp.
    * **Losses:** DDS-reported lost messages are counted per topic on /diagnostics.
    * **Stopping:** SIGINT and SIGTERM close the bag completely (summary and metadata.yaml).
      A write error (full disk) stops the recording with an error that names the file; what
      was flushed stays readable.
    * **Snapshots** (``snapshot_mode``): every message goes into a bounded ring
      (:class:`~rbla_ros.bag.snapshot.SnapshotRecorder`) instead of the bag; ``~/snapshot``
      (std_srvs/Trigger) writes the last ``snapshot_before_s`` and the next
      ``snapshot_after_s`` to ``output/snapshot_NNN``, and so does, with ``snapshot_on_error``,
      any /diagnostics status of another node that turns ERROR.
    * **Pause and resume:** ``~/pause`` and ``~/resume`` (std_srvs/Trigger) stop and restart
      taking messages, in either mode; what arrives while paused is dropped and counted.
    """

    def __init__(self) -> None:
        super().__init__('mcap_logger')
        values = declare_all(self, LOGGER_PARAMS)
        s = settings.build(LoggerSettings, values)
        self._selection = TopicSelection.build((self._absolute(t) for t in s.topics), s.regex,
                                               s.exclude_regex, s.include_hidden_topics)
        self._depth = s.queue_depth
        #: Topics whose publishers must be heard before any other is subscribed to (see
        #: ``start_publishers``); emptied once they are.
        self._gate = {self._absolute(t): n for t, n in s.start_counts().items()}
        unwanted = [t for t in self._gate if not self._selection.wanted(t)]
        if unwanted:
            raise ConfigError('start_publishers', f'{", ".join(unwanted)}: not recorded by '
                              'this logger (topics, regex, exclude_regex), so never counted')
        output = s.output or default_bag_name()
        self._snapshots: SnapshotRecorder | None = None
        try:
            if s.snapshot_mode:
                if Path(output).exists():
                    raise BagError(f'{output}: exists (bags are never overwritten)')
                Path(output).mkdir(parents=True)
                self._snapshots = SnapshotRecorder(
                    Path(output), before_ns=int(s.snapshot_before_s * 1e9),
                    after_ns=int(s.snapshot_after_s * 1e9), max_bytes=s.snapshot_max_bytes,
                    chunk_size=s.chunk_size_bytes,
                    grace_ns=int((s.drain_period_s + SNAPSHOT_GRACE_S) * 1e9))
            self._bag: BagWriter | SnapshotRecorder | None = self._snapshots or BagWriter(
                Path(output), chunk_size=s.chunk_size_bytes, max_file_bytes=s.max_bag_size_bytes,
                max_file_duration_ns=int(s.max_bag_duration_s * 1e9))
        except (BagError, OSError) as err:
            raise ConfigError('output', str(err)) from err
        self._paused = False
        self._paused_drops = 0
        self._levels: dict[str, int] = {}
        self.create_service(Trigger, '~/pause', self._on_pause)
        self.create_service(Trigger, '~/resume', self._on_resume)
        self.create_service(Trigger, '~/snapshot', self._on_snapshot)
        self.bag_path = Path(output)
        self._indexes: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._lost: dict[str, int] = {}
        self._skipped: dict[str, str] = {}
        self._recorders: dict[str, Any] = {}  # topic -> its raw subscription
        self.error: BagError | None = None
        self._diag_pub = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS, DIAGNOSTICS_QOS)
        self._grant = request_realtime(self, settings.build(RealtimeSettings, values))
        drain = s.drain_period_s
        self._polled: CallbackGroup | None = PolledGroup() if drain > 0 else None
        # Wall-clock timers: under use_sim_time nothing may publish /clock until the logger
        # has found the topics (a lock-step plant waits for its subscribers).
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(s.discovery_period_s, self._discover, clock=steady)
        self.create_timer(s.flush_period_s, self._flush, clock=steady)
        self.create_timer(s.diagnostics_period_s, self._publish_diagnostics, clock=steady)
        if drain > 0:
            self.create_timer(drain, self._drain_all, clock=steady)
        if self._snapshots is not None:
            self.create_timer(0.05, self._poll_snapshot, clock=steady)
            if s.snapshot_on_error:
                self.create_subscription(DiagnosticArray, graph.DIAGNOSTICS, self._on_diagnostics,
                                         DIAGNOSTICS_QOS)
        self.get_logger().info(f'recording to {self.bag_path}/ '
                               f'({self._selection.describe()})')
        self._discover()

    # -- selection ---------------------------------------------------------------------------

    def _absolute(self, topic: str) -> str:
        return topic if topic.startswith('/') else self.resolve_topic_name(topic)

    def _discover(self) -> None:
        if self._bag is None:
            return
        gate = self._gate
        for topic, types in self.get_topic_names_and_types():
            known = topic in self._indexes or topic in self._skipped
            if known or not self._selection.wanted(topic) or (gate and topic not in gate):
                continue
            if len(types) != 1:
                self._skip(topic, f'more than one type ({", ".join(types)})')
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # taken once someone publishes it: then its QoS is known
            self._start(topic, types[0], publishers)
        if gate and self._heard(gate):
            self._gate = {}
            self.get_logger().info('heard ' + ', '.join(f'{t} ({n})' for t, n in gate.items())
                                   + '; recording every topic')
            self._discover()

    def _heard(self, gate: dict[str, int]) -> bool:
        """Each gate topic's recording is matched to its publishers besides the logger's.

        DDS's matching on this reader's side, not the graph's: a writer the graph lists is not
        yet one whose messages this reader takes.
        """
        own = self._absolute(graph.DIAGNOSTICS)
        subs = self._recorders
        return all(topic in subs and subs[topic].get_publisher_count() - (topic == own) >= wanted
                   for topic, wanted in gate.items())

    def _skip(self, topic: str, why: str) -> None:
        self._skipped[topic] = why
        self.get_logger().warning(f'not recording {topic}: {why}')

    def _start(self, topic: str, type_name: str, publishers: list[Any]) -> None:
        assert self._bag is not None
        try:
            cls = message_class(type_name)
            definition = message_definition(type_name, share_dir)
        except (BagError, ImportError, AttributeError, ValueError) as err:
            self._skip(topic, f'type {type_name} unavailable ({err})')
            return
        offered = [offered_qos(p.qos_profile) for p in publishers]
        type_hash = str(publishers[0].topic_type_hash)
        if not type_hash.startswith('RIHS01_'):
            type_hash = ''
        try:
            index = self._bag.add_topic(topic, type_name, definition, offered, type_hash)
        except BagError as err:
            self._fail(err)
            return
        reliable, latched = subscription_qos(offered)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self._depth,
                         reliability=(ReliabilityPolicy.RELIABLE if reliable
                                      else ReliabilityPolicy.BEST_EFFORT),
                         durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                     else DurabilityPolicy.VOLATILE))
        self._indexes[topic] = index
        self._counts[topic] = 0
        self._lost[topic] = 0
        # Polled, the subscription's QoS events cannot be waited on (their condition is set
        # while data waits unread, and the executor would spin); losses are then counted from
        # the writers' sequence numbers instead.
        events = (SubscriptionEventCallbacks(message_lost=self._lost_counter(topic))
                  if self._polled is None else
                  SubscriptionEventCallbacks(use_default_callbacks=False))
        holder: list[Any] = []
        sub = self.create_subscription(
            cls, topic, cast(Any, self._writer_for(topic, index, holder)), qos,  # raw: bytes
            raw=True, event_callbacks=events, callback_group=self._polled)
        holder.append(sub)
        self._recorders[topic] = sub
        self.get_logger().info(f'recording {topic} [{type_name}]')

    def _lost_counter(self, topic: str) -> Callable[[QoSMessageLostInfo], None]:
        def on_lost(info: QoSMessageLostInfo) -> None:
            self._lost[topic] = int(info.total_count)
        return on_lost

    def _writer_for(self, topic: str, index: int,
                    holder: list[Any]) -> Callable[[bytes, dict[str, int]], None]:
        """The raw callback of one topic.

        The executor hands over one message per wake-up, and its per-message overhead, not the
        writing, is what limits a Python recorder.  So the callback also takes whatever else
        is already queued on its subscription (``take_message``, as rclpy's own
        ``wait_for_message`` does), up to ``DRAIN`` messages.

        The log time is the receive time on the node clock: on sim time, the ROS clock when the
        message is taken; otherwise the middleware's own reception stamp (``received_timestamp``
        on the system clock, which is what the node clock reads then), which is both cheaper
        and closer to the real arrival than the callback's time.
        """
        clock = self.get_clock()
        counts = self._counts
        gaps = SequenceGaps() if self._polled is not None else None
        lost = self._lost

        def on_message(data: bytes, info: dict[str, int]) -> None:
            bag = self._bag
            if bag is None or not holder:
                return
            if self._paused:
                self._paused_drops += 1 + sum(1 for _ in take_queued(holder[0], DRAIN - 1))
                return
            write = bag.write
            sim = isinstance(clock, ROSClock) and clock.ros_time_is_active
            n = 0
            for payload, meta in itertools.chain(((data, info),),
                                                 take_queued(holder[0], DRAIN - 1)):
                received = 0 if sim else meta.get('received_timestamp', 0)
                try:
                    write(index, payload, received or clock.now().nanoseconds,
                          meta.get('source_timestamp', 0))
                except BagError as err:
                    self._fail(err)
                    return
                if gaps is not None:
                    gaps.add(meta.get('publication_sequence_number'))
                n += 1
            counts[topic] += n
            if gaps is not None:
                lost[topic] = gaps.lost
        return on_message

    def _drain_all(self) -> None:
        """Polled recording: write what every subscription has queued, oldest first."""
        for sub in list(self._recorders.values()):
            for taken in take_queued(sub, 1 << 62):
                if self._bag is None:
                    return
                sub.callback(*taken)  # which takes up to DRAIN - 1 more itself

    # -- services and snapshots ---------------------------------------------------------------

    def _on_pause(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        del request
        response.success, self._paused = not self._paused, True
        response.message = 'paused' if response.success else 'already paused'
        return response

    def _on_resume(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        del request
        response.success, self._paused = self._paused, False
        response.message = 'recording' if response.success else 'was not paused'
        return response

    def _snapshot(self, why: str) -> tuple[bool, str]:
        if self._snapshots is None:
            return False, 'not in snapshot_mode'
        now_ns = self.get_clock().now().nanoseconds
        try:
            path = self._snapshots.trigger(now_ns)
        except BagError as err:
            self._fail(err)
            return False, str(err)
        if path is None:
            return False, 'a snapshot is being written; its seconds cover this one'
        self.get_logger().info(f'snapshot to {path}/ at {now_ns * 1e-9:.4f} s ({why})')
        return True, str(path)

    def _on_snapshot(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        del request
        response.success, response.message = self._snapshot('~/snapshot')
        return response

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        own = f'rbla_ros: {self.get_fully_qualified_name()}'
        for st in msg.status:
            level = diagnostic_level(st.level)
            was = self._levels.get(st.name, 0)
            self._levels[st.name] = level
            if st.name != own and level == 2 and was != 2:
                self._snapshot(f'{st.name}: ERROR {st.message}')

    def _poll_snapshot(self) -> None:
        if self._snapshots is not None:
            try:
                self._snapshots.poll(self.get_clock().now().nanoseconds)
            except BagError as err:
                self._fail(err)

    # -- output -------------------------------------------------------------------------------

    def _flush(self) -> None:
        if self._bag is not None:
            try:
                self._bag.flush()
            except BagError as err:
                self._fail(err)

    def _fail(self, err: BagError) -> None:
        """A write failed: stop recording, keep what was flushed, say what happened."""
        if self.error is None:
            self.error = err
            self.get_logger().error(f'recording stopped: {err}')
        if self._bag is not None:
            self._bag.abandon()
            self._bag = None
        for sub in self._recorders.values():
            self.destroy_subscription(sub)
        self._recorders.clear()
        self._publish_diagnostics()
        self.context.try_shutdown()  # run() then returns exit_status()

    def exit_status(self) -> int:
        """1 if the recording stopped on an error."""
        return 1 if self.error else 0

    def _publish_diagnostics(self) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        level = DiagnosticStatus.ERROR if self.error else (
            DiagnosticStatus.WARN if any(self._lost.values()) else DiagnosticStatus.OK)
        text = (str(self.error) if self.error else
                f'{sum(self._counts.values())} messages on {len(self._counts)} topics'
                + (f', {sum(self._lost.values())} lost' if any(self._lost.values()) else ''))
        item = DiagnosticStatus(level=level, name=f'rbla_ros: {self.get_fully_qualified_name()}',
                                message=text, hardware_id='rbla')
        item.values = [KeyValue(key='bag', value=str(self.bag_path)),
                       KeyValue(key='paused', value=str(self._paused)),
                       KeyValue(key='paused_drops', value=str(self._paused_drops))]
        if self._gate:
            item.values.append(KeyValue(key='waiting_for_publishers', value=', '.join(
                f'{t}={n}' for t, n in self._gate.items())))
        snaps = self._snapshots
        if snaps is not None:
            item.values += [KeyValue(key='ring_bytes', value=str(snaps.bytes))] + [
                KeyValue(key=k, value=str(v)) for k, v in snaps.counts.items()]
        for topic in sorted(self._counts):
            item.values.append(KeyValue(key=f'{topic} messages', value=str(self._counts[topic])))
            item.values.append(KeyValue(key=f'{topic} lost', value=str(self._lost[topic])))
        for topic, why in sorted(self._skipped.items()):
            item.values.append(KeyValue(key=f'{topic} skipped', value=why))
        item.values += [KeyValue(key=k, value=str(v))
                        for k, v in dds_transports().values().items()]
        msg.status = [item]
        self._diag_pub.publish(msg)

    def close(self) -> None:
        """Finish the bag: last chunk, summary, metadata record and metadata.yaml.

        What the middleware has already received but the executor has not handed over yet is
        taken and written first, so a SIGINT right after a burst loses nothing of it.
        """
        for sub in self._recorders.values():
            for taken in take_queued(sub, 1 << 62):
                if self._bag is None:
                    break
                sub.callback(*taken)
        for sub in self._recorders.values():
            self.destroy_subscription(sub)
        self._recorders.clear()
        if self._bag is None:
            return
        bag, self._bag = self._bag, None
        try:
            metadata = bag.close()
        except BagError as err:
            self.error = self.error or err
            self._say(f'closing the bag failed: {err}', error=True)
            return
        if self._snapshots is not None:
            self._say(f'snapshots: {", ".join(map(str, self._snapshots.snapshots)) or "none"}')
            return
        self._say(f'bag closed: {self.bag_path}/, {metadata["message_count"]} messages on '
                  f'{len(metadata["topics_with_message_count"])} topics')

    def _say(self, text: str, *, error: bool = False) -> None:
        """Log, or print once a signal has already shut the context (and /rosout) down."""
        if self.context.ok():
            (self.get_logger().error if error else self.get_logger().info)(text)
        else:
            print(f'[{"ERROR" if error else "INFO"}] [mcap_logger]: {text}', file=sys.stderr,
                  flush=True)

    def destroy_node(self) -> None:
        """Close the bag first, whatever stops the node."""
        self.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``mcap_logger``."""
    return run(McapLogger, args)


if __name__ == '__main__':
    raise SystemExit(main())
