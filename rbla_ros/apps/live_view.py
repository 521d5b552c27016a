"""live_view: the running graph, live in Foxglove, over the Foxglove WebSocket protocol.

A node with a ``foxglove-sdk`` server beside it (127.0.0.1:8765 by default).  Each topic of
``topics`` is advertised (the graph's own at once, any other once it has a publisher) with its
ROS type as the schema name, the ``ros2msg`` definition rosbag2 would store
(:func:`~rbla_ros.bag.format.message_definition`), and ``cdr`` messages.  A topic is
subscribed (raw: the CDR bytes as they came off the wire, not decoded or re-encoded) only
while a client shows it, with the QoS its publishers offer, and every message goes to the
server with its receive time as the log time.

The view never slows the graph: it is a process of its own, its readers keep the last
messages only (a slow view loses samples, the writers never wait for it), and each client has
a bounded outbox in the server that drops its oldest messages when the client falls behind.
Those drops are reported per client on /diagnostics (``outbox_dropped_at_least``: the
server says when a client's outbox overflows, not always by how much).

Open it in Foxglove (or Lichtblick): *Open connection* -> *Foxglove WebSocket* ->
``ws://127.0.0.1:8765``, then import ``config/foxglove/rig_layout.json`` (docs/live-view.md).
The server speaks the subprotocol ``foxglove.sdk.v1`` only (foxglove-sdk 0.30.3); a client
built on ``@foxglove/ws-protocol`` 0.8.0 must offer it beside its own.
"""

from __future__ import annotations

import logging
import time
from typing import Any, TYPE_CHECKING

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import foxglove
from foxglove.websocket import ChannelView, Client, ServerListener
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rbla_ros import graph
from rbla_ros.bag.format import message_definition
from rbla_ros.bag.selection import subscription_qos
from rbla_ros.errors import BagError, ConfigError
from rbla_ros.live.watchers import check_bind, OutboxDrops, Watchers
from rbla_ros.nodes.common import (
    declare_all,
    DIAGNOSTICS_QOS,
    LIVE_VIEW_NODE,
    message_class,
    run,
    status,
    take_queued,
)
from rbla_ros.nodes.mcap_logger import offered_qos, share_dir
from rbla_ros.params import settings
from rbla_ros.params.settings import LiveViewSettings
from rbla_ros.params.specs import LIVE_VIEW_PARAMS

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.parameter import Parameter

#: Queued messages a callback takes at once (see ``take_queued``).
DRAIN = 64
#: Depth of the view's readers: the last this many messages per topic.
DEPTH = 50


class _Listener(ServerListener):
    """The server's callbacks (its threads): watchers in, a wake-up of the executor out."""

    def __init__(self, view: LiveView) -> None:
        self.view = view

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        if self.view.watchers.watch(client.id, channel.topic):
            self.view.wake.trigger()

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        if self.view.watchers.unwatch(client.id, channel.topic):
            self.view.wake.trigger()


class _DropLog(logging.Handler):
    """Counts the server's reports of full outboxes (see :class:`OutboxDrops`)."""

    def __init__(self, drops: OutboxDrops) -> None:
        super().__init__(logging.INFO)
        self.drops = drops

    def emit(self, record: logging.LogRecord) -> None:
        self.drops.parse(record.getMessage())


class LiveView(Node):
    """The Foxglove server and the raw subscriptions it needs; see the module docstring."""

    def __init__(self, *, context: Context | None = None,
                 parameter_overrides: list[Parameter] | None = None) -> None:
        super().__init__(LIVE_VIEW_NODE, context=context, parameter_overrides=parameter_overrides)
        s = settings.build(LiveViewSettings, declare_all(self, LIVE_VIEW_PARAMS))
        check_bind(s.host, s.allow_remote)
        self.watchers = Watchers()
        self.drops = OutboxDrops()
        self._topics = [self.resolve_topic_name(t) for t in s.topics]
        self._channels: dict[str, Any] = {}
        self._types: dict[str, str] = {}
        self._relays: dict[str, Any] = {}
        self._relayed: dict[str, int] = {}
        self._skipped: dict[str, str] = {}
        self.wake = self.create_guard_condition(self._sync)
        self._diag_pub = self.create_publisher(DiagnosticArray, graph.DIAGNOSTICS, DIAGNOSTICS_QOS)
        sdk_log = logging.getLogger('foxglove')
        sdk_log.addHandler(_DropLog(self.drops))
        foxglove.set_log_level('INFO')  # the outbox reports are INFO
        # The graph's own topics are advertised before the server starts.  foxglove-sdk 0.30.3
        # advertises a channel made while a client is connected before it will take a
        # subscription to it: a client that subscribes at once (as Foxglove's panels do) is
        # refused ("unknown channel") about one time in four on a busy machine, and never
        # gets the topic.  A topic of another type still comes by discovery.
        known = {self.resolve_topic_name(t): kind for t, kind in graph.TYPES.items()}
        for topic in self._topics:
            if topic in known:
                self._advertise(topic, known[topic])
        try:
            self.server = foxglove.start_server(
                name='rbla_ros live view', host=s.host, port=s.port,
                server_listener=_Listener(self), supported_encodings=['cdr'],
                message_backlog_size=s.client_queue)
        except Exception as err:  # noqa: BLE001 - the SDK raises RuntimeError or OSError
            raise ConfigError('port', f'cannot listen on {s.host}:{s.port}: {err}') from err
        self.url = f'ws://{s.host}:{self.server.port}'
        self.create_timer(s.discovery_period_s, self._discover)
        self.create_timer(s.diagnostics_period_s, self._publish_diagnostics)
        self._discover()
        self.get_logger().info(f'live view on {self.url} (Foxglove: Open connection -> '
                               f'Foxglove WebSocket); offering {", ".join(self._topics)}')

    # -- channels -----------------------------------------------------------------------------

    def _discover(self) -> None:
        """Advertise each other topic once it has a publisher; subscribe what waits for one."""
        for topic in self._topics:
            if topic in self._channels or topic in self._skipped:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if publishers:
                self._advertise(topic, publishers[0].topic_type)
        self._sync()

    def _advertise(self, topic: str, type_name: str) -> None:
        try:
            definition = message_definition(type_name, share_dir)
        except BagError as err:
            self._skipped[topic] = str(err)
            self.get_logger().warning(f'not offering {topic}: {err}')
            return
        self._channels[topic] = foxglove.Channel(
            topic, schema=foxglove.Schema(name=type_name, encoding='ros2msg',
                                          data=definition.encode()),
            message_encoding='cdr')
        self._types[topic] = type_name
        self._relayed[topic] = 0

    def _sync(self) -> None:
        """Subscribe what a client watches now; drop what no client watches any more."""
        wanted = self.watchers.topics()
        for topic in wanted - set(self._relays):
            if topic in self._channels:
                self._subscribe(topic)  # or, with no publisher yet, at a later discovery
        for topic in set(self._relays) - wanted:
            self.destroy_subscription(self._relays.pop(topic))
            self.get_logger().info(f'{topic}: no client watches it; unsubscribed')

    def _subscribe(self, topic: str) -> None:
        kind = self._types[topic]
        publishers = [p for p in self.get_publishers_info_by_topic(topic)
                      if p.topic_type == kind]
        if not publishers:  # its QoS is not known yet: the next discovery tries again
            return
        reliable, latched = subscription_qos([offered_qos(p.qos_profile) for p in publishers])
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1 if latched else DEPTH,
                         reliability=(ReliabilityPolicy.RELIABLE if reliable
                                      else ReliabilityPolicy.BEST_EFFORT),
                         durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                     else DurabilityPolicy.VOLATILE))
        cls = message_class(kind)
        channel = self._channels[topic]
        holder: list[Any] = []

        def relay(data: bytes) -> None:
            channel.log(data, log_time=time.time_ns())
            n = 1
            for queued, _ in take_queued(holder[0], DRAIN):
                channel.log(queued, log_time=time.time_ns())
                n += 1
            self._relayed[topic] += n

        holder.append(self.create_subscription(cls, topic, relay, qos, raw=True))
        self._relays[topic] = holder[0]
        self.get_logger().info(f'{topic}: a client watches it; subscribed')

    # -- diagnostics, the end -------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        dropped = self.drops.total
        level = DiagnosticStatus.WARN if dropped else DiagnosticStatus.OK
        message = (f'{self.watchers.clients} client(s), {len(self._relays)} topic(s) '
                   f'relayed' + (f'; at least {dropped} message(s) dropped for slow clients'
                                 if dropped else ''))
        values: dict[str, object] = {
            'url': self.url, 'clients': self.watchers.clients,
            'offered': ', '.join(sorted(self._channels)) or 'none',
            'subscribed': ', '.join(sorted(self._relays)) or 'none',
            'outbox_dropped_at_least': dropped,
            'outbox_dropped_by_client': self.drops.describe(),
            **{f'relayed {t}': n for t, n in sorted(self._relayed.items())},
            **{f'not offered {t}': why for t, why in sorted(self._skipped.items())}}
        self._diag_pub.publish(status(self, level, message, values))

    def destroy_node(self) -> None:
        """Stop the server (its clients are told), then the node."""
        self.server.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rbla_ros live_view``."""
    return run(LiveView, args)


if __name__ == '__main__':
    raise SystemExit(main())
