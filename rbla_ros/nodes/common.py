"""What every rbla_ros node shares: environment defaults, parameters from the spec table, QoS."""

from __future__ import annotations

import array
from collections.abc import Callable, Iterator
import dataclasses
from dataclasses import dataclass
import importlib
import os
import signal
import sys
import threading
import time
import traceback
from typing import Any, cast, TypeVar

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import ClockType, ROSClock
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import uninstall_signal_handlers
from sensor_msgs.msg import JointState

from rbla_ros import graph
from rbla_ros.control import realtime
from rbla_ros.errors import ConfigError
from rbla_ros.middleware import environment, transports
from rbla_ros.middleware.transports import Transports
from rbla_ros.params.settings import RealtimeSettings
from rbla_ros.params.specs import ParamSpec, ParamValue

#: High-rate plant state (joint_states, demand).  Reliable: the logger, the energy accounting and
#: bag regression need every sample; depth 100 absorbs a 100 ms subscriber stall at 1 kHz.
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

#: Latched state (derailleur/gear, derailleur/engaged, rbla/mode): late joiners get the last value.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: /diagnostics, as diagnostic_updater publishes it.
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)


def stamp_ns(header: Any) -> int:
    """A std_msgs/Header's stamp in nanoseconds."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def step_demand(stamp: int, value: float) -> Any:
    """The ``rbla/step_demand`` message of the step stamped ``stamp`` [ns].

    Each step's demand is stamped like its joint_states sample, so the controller pairs the two
    by stamp (sensor_msgs/JointState with one joint, the value in ``position``).
    """
    from sensor_msgs.msg import JointState

    msg = JointState(name=[graph.DEMAND_JOINT], position=[float(value)])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    return msg

def message_class(type_name: str) -> Any:
    """The Python class of ``pkg/msg/Type`` (its package must be installed)."""
    package, _, short = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), short)


NodeT = TypeVar('NodeT', bound=Node)


def prepare_environment() -> environment.DdsChoice:
    """Apply the project's environment defaults before rclpy starts.

    * DDS stays on loopback, over UDPv4 without shared memory, unless the user chose otherwise
      (:mod:`rbla_ros.middleware.environment`): ``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT``
      with the package's ``fastdds_loopback.xml``, or ``LOCALHOST`` if that cannot be found.  Set
      the range or a profile yourself for a multi-host rig (docs/running.md).  Returns that
      choice.
    * In a pip venv nothing sets ``AMENT_PREFIX_PATH``; the venv prefix, where the interface
      packages and this package's share directory live, is appended so ``ament_index_python``
      finds them.
    """
    index = os.path.join(sys.prefix, 'share', 'ament_index')
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if os.path.isdir(index) and sys.prefix not in prefixes:
        prefixes.append(sys.prefix)
        os.environ['AMENT_PREFIX_PATH'] = os.pathsep.join(prefixes)
    return environment.prepare()


def descriptor(spec: ParamSpec, *, managed: bool = False) -> ParameterDescriptor:
    """The rclpy descriptor of one spec: description with unit, range, read-only flag.

    A managed node's (``managed``) are not read-only to rclpy: the node itself refuses a set
    outside its unconfigured state (:meth:`~rbla_ros.nodes.managed.ManagedNode.lock_parameters`).
    """
    desc = ParameterDescriptor(description=f'{spec.description} [{spec.unit}]',
                               read_only=spec.read_only and not managed)
    if spec.low is not None and spec.high is not None:
        if isinstance(spec.default, bool):
            pass
        elif isinstance(spec.default, int):
            desc.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                               step=0)]
        elif isinstance(spec.default, float):
            desc.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                            to_value=float(spec.high), step=0.0)]
    return desc


def plain(value: object) -> ParamValue:
    """A parameter value as plain Python (rclpy returns arrays as ``array.array``)."""
    if isinstance(value, array.array):
        return list(value)
    if isinstance(value, (list, tuple)):
        return list(value)
    return value  # type: ignore[return-value]


def declare_all(node: Node, specs: tuple[ParamSpec, ...], *,
                managed: bool = False) -> dict[str, ParamValue]:
    """Declare every spec on ``node`` and return the values in force.

    ``managed``: a lifecycle node's parameters (see :func:`descriptor`).

    Raises:
        ConfigError: if an override is out of range or of the wrong type; the message names it.

    """
    values: dict[str, ParamValue] = {}
    for spec in specs:
        try:
            if spec.default == []:  # an empty list has no type of its own: say which
                param = node.declare_parameter(spec.name, Parameter.Type.STRING_ARRAY,
                                               descriptor(spec, managed=managed))
                if param.value is None:
                    values[spec.name] = []
                    continue
            else:
                param = node.declare_parameter(spec.name, spec.default,
                                               descriptor(spec, managed=managed))
        except ParameterException as err:
            raise ConfigError(spec.name, str(err)) from err
        except TypeError as err:  # an override of another type than the default
            raise ConfigError(spec.name, f'wrong type: {err}') from err
        values[spec.name] = plain(param.value)
    return values


def current_values(node: Node, specs: tuple[ParamSpec, ...]) -> dict[str, ParamValue]:
    """The values in force now of ``specs`` (declared by :func:`declare_all`).

    A managed node's configure reads them, so a set made while unconfigured takes effect.
    """
    values: dict[str, ParamValue] = {}
    for spec in specs:
        value = node.get_parameter(spec.name).value
        values[spec.name] = [] if value is None and spec.default == [] else plain(value)
    return values


def declare_model(node: Node) -> str:
    """Declare ``model`` first: which parameters follow depends on it.

    Raises:
        ConfigError: if it is not a known model.

    """
    from rbla_ros.params.specs import MODEL, MODELS

    value = str(declare_all(node, (MODEL,))['model'])
    if value not in MODELS:
        raise ConfigError('model', f'{value!r} is not one of {", ".join(MODELS)}')
    return value


def status_item(name: str, level: bytes, message: str,
                values: dict[str, object]) -> DiagnosticStatus:
    """One DiagnosticStatus of this project's, its values as strings."""
    item = DiagnosticStatus(level=level, name=name, message=message, hardware_id='rbla')
    item.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    return item


def status(node: Node, level: bytes, message: str,
           values: dict[str, object]) -> DiagnosticArray:
    """A one-status DiagnosticArray named after the node, stamped with the node clock.

    The values end with the transports the process's participant uses, read from the process
    (:mod:`rbla_ros.middleware.transports`): ``dds_transports``, ``dds_shm_segments``,
    ``dds_udp_sockets`` and ``dds_udp_non_loopback``; and with how the kernel's softirq
    threads are scheduled (``softirq_threads``: below real time, a busy CPU can hold received
    packets back by milliseconds).
    """
    msg = DiagnosticArray()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.status = [status_item(f'rbla_ros: {node.get_fully_qualified_name()}', level, message,
                              {**values, **dds_transports().values(),
                               'softirq_threads': softirq_threads()})]
    return msg


_SOFTIRQ: list[tuple[int, str]] = []
#: How often the softirq threads' scheduling is read again [ns].
SOFTIRQ_EVERY_NS = 10_000_000_000


def softirq_threads() -> str:
    """The kernel's softirq threads' scheduling (read at most every 10 s)."""
    now = time.monotonic_ns()
    if not _SOFTIRQ or now - _SOFTIRQ[0][0] > SOFTIRQ_EVERY_NS:
        _SOFTIRQ[:] = [(now, realtime.softirq_threads().describe())]
    return _SOFTIRQ[0][1]


def dds_transports() -> Transports:
    """What this process's DDS participant uses now (probed at most once a second)."""
    return transports.PROCESS.get(time.monotonic_ns())


def diagnostic_level(value: int | bytes) -> int:
    """A DiagnosticStatus level as a number (rclpy hands ``byte`` fields over as bytes)."""
    return value if isinstance(value, int) else int.from_bytes(value, 'little')


#: GIL switch interval for nodes with a second thread on the data path [s].  CPython's
#: default of 5 ms lets one thread hold the GIL for up to 5 ms while the other has work due.
SWITCH_INTERVAL_S = 1e-4


def joint_state(names: list[str]) -> JointState:
    """A JointState of ``names`` with its three arrays allocated once, filled in place."""
    msg = JointState()
    msg.name = list(names)
    msg.position = array.array('d', [0.0] * len(names))
    msg.velocity = array.array('d', [0.0] * len(names))
    msg.effort = array.array('d', [0.0] * len(names))
    return msg


def clock_ns(node: Node) -> int:
    """The node's clock now [ns], read as cheaply as it can be, and exactly.

    A ROS clock without active sim time reads the system clock, and a steady clock the
    monotonic one (rcutils), so those are read directly; only sim time goes through rclpy's
    ``Clock.now()``, which builds a Time object under the clock's lock on every call.
    """
    clock = node.get_clock()
    kind = clock.clock_type
    if kind == ClockType.STEADY_TIME:
        return time.monotonic_ns()
    if kind == ClockType.ROS_TIME and cast(ROSClock, clock).ros_time_is_active:
        return clock.now().nanoseconds
    return time.time_ns()


def take_queued(subscription: Any, limit: int) -> Iterator[Any]:
    """What is already queued on ``subscription``, up to ``limit`` messages, without a wake-up.

    The executor hands over one message per wake-up, and in Python its per-message overhead,
    not the callback's work, is what limits a busy subscriber.  So a callback can take the rest
    of the queue itself (``take_message``, as rclpy's own ``wait_for_message`` does).  Yields
    what ``take_message`` returns: ``(message, info)``, the message raw if the subscription is.
    """
    handle, msg_type, raw = subscription.handle, subscription.msg_type, subscription.raw
    for _ in range(limit):
        with handle:
            taken = handle.take_message(msg_type, raw)
        if taken is None:
            return
        yield taken


#: rclpy's error when a taken message cannot be converted to its Python type.
UNCONVERTIBLE = 'Unable to convert call argument'


class Unconvertible:
    """Counts the messages rclpy took but could not turn into Python objects.

    rclpy's ``take_message`` raises RuntimeError "Unable to convert call argument '0'" when the
    generated conversion to Python returns nothing, i.e. when Python code inside it raised
    (rclpy issue 848: a field setter's range assertion).  The cause here is not known; the
    fields these nodes take pass their setters' checks, and a SIGINT does not cause it (rclpy
    shuts the context down instead of raising KeyboardInterrupt).  Each one is dropped,
    counted (``unconvertible_messages`` on /diagnostics) and logged with the exception that
    caused it, so that a recurrence names its cause.
    """

    count = 0

    @classmethod
    def is_one(cls, err: RuntimeError) -> bool:
        """True if ``err`` is the conversion failure."""
        return UNCONVERTIBLE in str(err)

    @classmethod
    def drop(cls, node: Node, err: RuntimeError) -> None:
        """Count and log one dropped message (nothing while the context shuts down)."""
        if not node.context.ok():
            return
        cls.count += 1
        node.get_logger().error(f'dropped a received message rclpy could not convert '
                                f'({cls.count} so far): {err}; caused by {err.__context__!r}')


class _Executor(SingleThreadedExecutor):
    """rclpy's SingleThreadedExecutor, safe to lose half-built.

    A SIGINT or SIGTERM that shuts the context down while the constructor runs makes it fail
    before it sets ``_sigint_gc``, and the half-built object's ``__del__`` would then print a
    traceback on the way out; this default gives ``__del__`` something to read.
    """

    _sigint_gc: Any = None


def spin(node: Node) -> None:
    """Spin ``node`` until shutdown, on the executor the node asks for.

    A node with ``events_executor = True`` (mode_controller, and the plant in lock-step) runs on
    rclpy's EventsExecutor, because the default SingleThreadedExecutor rebuilds its wait set on
    every iteration (docs/timing.md).  This rclpy's EventsExecutor is experimental: it can fire
    timers late, under load lose subscription events, and it cannot pass a callback the message
    info.  The lock-step plant re-sends an unanswered state after ``lockstep_timeout_s``; the
    controller drains its queue itself and judges staleness by the samples' own stamps.  The
    plant in wall and follow timing and ``can_bridge`` keep the default executor: the gate on
    their gear commands needs the message info (:mod:`.commander`).  EventsExecutor's
    ``spin()`` does not return control here, so it is driven by ``spin_once``.

    A message that rclpy cannot convert is dropped and counted (:class:`Unconvertible`).
    """
    executor: Any
    if not node.context.ok():
        return  # SIGINT or SIGTERM came while the node was starting
    try:
        if getattr(node, 'events_executor', False):
            executor = EventsExecutor(context=node.context)
        else:
            executor = _Executor(context=node.context)
    except RCLError:
        if node.context.ok():
            raise
        return  # ... or while the executor was being built
    executor.add_node(node)
    try:
        while node.context.ok():
            try:
                executor.spin_once(timeout_sec=0.1)
            except RuntimeError as err:
                if not Unconvertible.is_one(err):
                    raise
                Unconvertible.drop(node, err)
    finally:
        stop_executor(executor)


def stop_executor(executor: Any, timeout_sec: float | None = None) -> None:
    """Shut ``executor`` down once rclpy's signal thread can no longer touch it.

    rclpy 7.1.6 wakes executors on SIGINT/SIGTERM from a thread of its own, which walks the list
    of registered guard conditions without a lock.  The same signal interrupts the main thread
    (KeyboardInterrupt), and ``executor.shutdown()`` there unregisters and destroys the
    executor's guard condition and frees that list.  When the walk loses the race it reads the
    freed list and the node dies of SIGSEGV in ``rcl_trigger_guard_condition`` on its way out
    (about one stop in a thousand; ``bench/soak_signals.py`` shows it).  Uninstalling rclpy's
    handlers joins that thread first (and gives Python's back, which a handler set over rclpy's
    would stop: rclpy then leaves itself marked installed).  From then on SIGINT and SIGTERM are
    ignored, as rclpy's own handler would have them: the node is already stopping, and a
    repeated signal must not cut short what it still has to write (a bag's summary).  SIGKILL
    still ends it.
    """
    try:
        uninstall_signal_handlers()
    finally:
        try:  # a KeyboardInterrupt still on its way must not skip the shutdown
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
        finally:
            executor.shutdown(timeout_sec=timeout_sec)


@dataclass(frozen=True)
class ThreadFailure:
    """A node's thread that died, and what killed it."""

    thread: str
    error: BaseException

    def __str__(self) -> str:
        return f'thread {self.thread} died: {type(self.error).__name__}: {self.error}'


#: How long a node whose thread died waits for a /diagnostics reader to hear its ERROR [s].
LAST_WILL_S = 3.0


class ThreadGuard:
    """A node that runs guarded threads: a thread's death is kept and reported.

    It goes on /diagnostics at once (the node's ``_publish_diagnostics``) and becomes the
    process's exit status.
    """

    _failure: ThreadFailure | None = None
    _diag_pub: Any

    def _publish_diagnostics(self) -> None:
        raise NotImplementedError

    def _on_failure(self, failure: ThreadFailure) -> None:
        """Publish the ERROR; before the process ends, make sure someone could receive it.

        /diagnostics is volatile: what is published before a reader has matched is lost to
        it.  So the ERROR is published again every 0.1 s until the publisher has a matched
        reader (and once more then), or LAST_WILL_S has passed, and then waits for the readers'
        acknowledgements (reliable QoS).
        """
        self._failure = failure
        deadline = time.monotonic() + LAST_WILL_S
        while True:
            matched = self._diag_pub.get_subscription_count() > 0
            self._publish_diagnostics()
            if matched or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        # Matched on this side need not mean delivered: a reader that has not matched us yet
        # drops the sample, and the process must outlive the reliable resend that repairs it.
        self._diag_pub.wait_for_all_acked(Duration(seconds=max(deadline - time.monotonic(), 0.5)))

    def exit_status(self) -> int:
        """Non-zero if a thread of this node died."""
        return 1 if self._failure is not None else 0


#: ``AT_S:DURATION_S``: the plant node's relay blocks DURATION_S in one publish, AT_S after the
#: rig left t = 0 (a test of the rig process's independence from the node).
STALL_ENV = 'RBLA_STALL_PUBLISH'


def injected_stall() -> tuple[float, float] | None:
    """When and for how long the plant node's relay must block once, or None."""
    at, _, duration = os.environ.get(STALL_ENV, '').partition(':')
    return (float(at), float(duration)) if at and duration else None


def guarded_thread(node: Node, target: Callable[[], None], name: str,
                   on_failure: Callable[[ThreadFailure], None]) -> threading.Thread:
    """Run ``target`` in a daemon thread that cannot die silently.

    If it raises, the traceback is logged, ``on_failure`` is called (the node reports ERROR on
    /diagnostics) and the node's context is shut down, so its spin returns and ``run`` ends the
    process with the node's non-zero ``exit_status()``.  An exception while the context is
    already shutting down is the shutdown itself.
    """
    def body() -> None:
        try:
            target()
        except Exception as err:  # noqa: BLE001 - whatever kills the thread must be reported
            if not node.context.ok():
                return
            failure = ThreadFailure(name, err)
            node.get_logger().error(f'{failure}\n{traceback.format_exc()}')
            try:
                on_failure(failure)
            finally:
                node.context.try_shutdown()

    # Start-up's garbage is collected now, while nothing runs against the clock yet: a
    # collection holds the GIL, and the new thread would wait it out.
    realtime.GC.freeze()
    thread = threading.Thread(target=body, name=name, daemon=True)
    thread.start()
    return thread


#: The live view's node name (rbla_ros.apps.live_view).
LIVE_VIEW_NODE = 'live_view'


def live_view_readers(node: Node, topic: str) -> int:
    """Readers of ``topic`` that a live view made for a watching client (graph count).

    They come and go with the clients, so a start gate that counts matched readers
    (``start_subscribers``) waits for them on top of the ones it asks for: a client watching
    joint_states must not let the rig start before the logger listens.
    """
    return sum(1 for info in node.get_subscriptions_info_by_topic(node.resolve_topic_name(topic))
               if info.node_name == LIVE_VIEW_NODE)


def request_realtime(node: Node, wanted: RealtimeSettings, *,
                     whole_process: bool | None = None) -> realtime.RealtimeGrant:
    """Apply the node's scheduling settings (RealtimeSettings); log the grant.

    By default the whole process is moved when the node runs on the default context (its own
    process); a node that shares a process (``can_hop``) moves only the calling thread.
    """
    if whole_process is None:
        whole_process = node.context is rclpy.utilities.get_default_context()
    grant = realtime.request(wanted.realtime_priority, cpus=wanted.cpus(),
                             lock_memory=wanted.lock_memory, whole_process=whole_process,
                             cpu_latency_us=wanted.cpu_latency_us)
    log = node.get_logger().warning if grant.refused else node.get_logger().info
    log(f'scheduling: {grant.describe()}')
    return grant


def one_below(wanted: RealtimeSettings) -> RealtimeSettings:
    """``wanted`` for a whole process whose one time-critical thread takes wanted's priority.

    The rest of the process, DDS's threads among them, then runs one below under SCHED_RR
    (:class:`ThreadScheduling` lifts the thread): at one priority, a thread of the process
    that spins holds an equal off its CPU for a whole round-robin slice, 100 ms here
    (bench/bench_rr_slice.py).
    """
    return dataclasses.replace(wanted, realtime_priority=max(wanted.realtime_priority - 1, 0))


#: What ThreadScheduling says of a thread that was not lifted (it shares its process's).
AS_THE_PROCESS = 'as the process'


class ThreadScheduling:
    """The calling thread at SCHED_FIFO ``priority``, above its process (see one_below)."""

    def __init__(self, node: Node, priority: int, process: realtime.RealtimeGrant,
                 what: str) -> None:
        self.grant: realtime.RealtimeGrant | None = None
        # Only where the process got its one-below (priority 1: normal scheduling): where
        # real-time scheduling was refused, the thread would be refused too.
        if priority and process.priority == priority - 1:
            # Threads it starts later (none of ours; DDS's, if any) get normal scheduling.
            self.grant = realtime.request(priority, whole_process=False, lock_memory=False,
                                          reset_on_fork=True)
            log = node.get_logger().warning if self.grant.refused else node.get_logger().info
            log(f'{what}: {self.grant.describe()}')

    def describe(self) -> str:
        """``SCHED_FIFO 70``, or what was refused; AS_THE_PROCESS when not asked."""
        if self.grant is None:
            return AS_THE_PROCESS
        if self.grant.refused:
            return self.grant.describe()
        return f'{self.grant.policy} {self.grant.priority}'


#: Start of the one line each node logs when it stops (read back by processes.summary_of).
SUMMARY_MARK = 'rbla summary:'


def log_summary(node: Node, values: dict[str, object]) -> None:
    """Log the node's final figures as one ``key=value; ...`` line (the demo prints them)."""
    text = '; '.join(f'{k}={v}' for k, v in values.items())
    node.get_logger().info(f'{SUMMARY_MARK} {text}')


def shutdown() -> None:
    """Shut the default context down once, whoever comes first.

    A SIGINT has rclpy's own handler shut the context down, and that can race the caller's
    ``try_shutdown``, which then raises RCLError: the same end, not an error.
    """
    try:
        rclpy.try_shutdown()
    except RCLError:
        pass


def run(factory: Callable[[], NodeT], args: list[str] | None = None) -> int:
    """The Jazzy main() idiom, plus a clear refusal for invalid parameters.

    Returns:
        0 after a clean shutdown (SIGINT or SIGTERM), 2 if the parameters were refused, or the
        node's own ``exit_status()`` if it has one (a node that stops itself on an error shuts
        its context down and reports non-zero there).

    """
    prepare_environment()
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        realtime.GC.freeze()
        spin(node)
    except ConfigError as err:
        print(f'[rbla_ros] invalid parameter {err}', file=sys.stderr, flush=True)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # A signal can shut the context down while spin() builds its wait set; rclpy then
        # raises RCLError instead of ExternalShutdownException.  Anything else is a real error.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        shutdown()
    exit_status = getattr(node, 'exit_status', None)
    return int(exit_status()) if callable(exit_status) else 0
