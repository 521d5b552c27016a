"""bag_replay: plays a rosbag2 MCAP bag, or checks a live mode_controller against one.

Exit status: 0 played (or no difference), 1 differences found, 2 invalid parameters or an
unreadable bag, 3 the bag is damaged (its valid prefix was played or checked first), 4 no
controller answered (regression).
"""

from __future__ import annotations

import csv
from functools import partial
from pathlib import Path
import sys
import threading
import time
from typing import Any

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header, UInt8

from rbla_ros import graph
from rbla_ros.bag.format import bag_topics, BagMessage, BagTopic, Qos, read_bag, ReadResult
from rbla_ros.bag.replay import (
    compare_answers,
    compare_changes,
    Difference,
    gear_changes,
    pair_by_log_time,
    pair_lockstep,
    Schedule,
    Step,
)
from rbla_ros.errors import BagError, ConfigError
from rbla_ros.nodes.common import (
    declare_all,
    LATCHED_QOS,
    message_class,
    prepare_environment,
    shutdown,
    stamp_ns,
    STATE_QOS,
    step_demand,
    stop_executor,
)
from rbla_ros.params import settings
from rbla_ros.params.settings import ReplaySettings
from rbla_ros.params.specs import REPLAY_PARAMS

#: The plant topics a regression replays; everything else in the bag is the old graph's output.
#: How long ``wait_for_subscribers`` waits at most before it plays anyway [s].
READER_WAIT_LIMIT_S = 60.0
PLANT_TOPICS = ('/' + graph.JOINT_STATES, '/' + graph.DEMAND)
SPIN_S = 200e-6  # the last 200 us before a message are spun, not slept: sleeps wake late


def replay_qos(profiles: list[Qos]) -> QoSProfile:
    """A publisher QoS that every recorded subscriber could have matched.

    Reliable and transient-local only if every recorded publisher was; with no recorded
    profile at all (as in bags that other tools write), reliable and volatile, as rosbag2's
    player does.  DDS does not send the history, so bags hold ``unknown``/depth 0:
    keep-last 1000 (1 when latched) is used.
    """
    reliable = all(p.reliability == 1 for p in profiles)
    latched = bool(profiles) and all(p.durability == 1 for p in profiles)
    depth = max([p.depth for p in profiles] + [1 if latched else 1000])
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=(ReliabilityPolicy.RELIABLE if reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


class BagReplay(Node):
    """Publishes a bag's topics on their recorded schedule, or runs the regression check."""

    def __init__(self) -> None:
        super().__init__('bag_replay')
        s = settings.build(ReplaySettings, declare_all(self, REPLAY_PARAMS))
        if not s.bag:
            raise ConfigError('bag', 'is required: a rosbag2 directory or an .mcap file')
        self.path = Path(s.bag)
        self.mode = s.mode
        try:
            self.topics: dict[str, BagTopic] = bag_topics(self.path)
        except BagError as err:
            raise ConfigError('bag', str(err)) from err
        wanted = {t if t.startswith('/') else f'/{t}' for t in s.topics}
        unknown = wanted - set(self.topics)
        if unknown:
            raise ConfigError('topics', f'not in the bag: {", ".join(sorted(unknown))}')
        self.selected = wanted or set(self.topics)
        self.rate = s.rate
        self.offset_ns = int(s.start_offset_s * 1e9)
        self.loop = s.loop
        self.clock = s.clock or self.mode == 'regression'
        self.clock_period_s = 1.0 / s.clock_rate_hz
        self.start_delay_s = s.start_delay_s
        self.wait_for_subscribers = s.wait_for_subscribers
        self.tolerance_ns = int(s.regression_tolerance_s * 1e9)
        self.answer_timeout_s = s.answer_timeout_s
        self.report_file = s.report_file
        self.decisions: list[tuple[str, int, int]] = []
        self.bag_error: BagError | None = None
        self._clock_pub = self.create_publisher(Clock, graph.CLOCK, QoSProfile(depth=10))
        self._clock_msg = Clock()
        self._pubs: dict[str, Any] = {}
        self.published = 0
        if self.mode == 'regression':
            if '/' + graph.JOINT_STATES not in self.topics:
                raise ConfigError('bag', f'{self.path} has no /joint_states to replay')
            acks = self.topics.get('/' + graph.STEP_ACK, BagTopic('', ''))
            self.lockstep = acks.message_count > 0
        for name in sorted(self.selected):
            if self.mode == 'regression' and name not in PLANT_TOPICS:
                continue
            topic = self.topics[name]
            try:
                cls = message_class(topic.type)
            except (ImportError, AttributeError, ValueError) as err:
                self.get_logger().warning(f'not playing {name}: type {topic.type} is not '
                                          f'installed ({err})')
                continue
            # Regression feeds the controller exactly as the plant does.
            qos = STATE_QOS if self.mode == 'regression' else replay_qos(topic.qos)
            self._pubs[name] = self.create_publisher(cls, name, qos)

    # -- shared ---------------------------------------------------------------------------

    def _publish_clock(self, t_ns: int) -> None:
        self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
        self._clock_pub.publish(self._clock_msg)

    def _wait_until(self, deadline: float, clock_from_ns: int | None = None,
                    clock_to_ns: int | None = None) -> bool:
        """Sleep (and tick /clock) until the monotonic ``deadline``; False if shut down."""
        next_tick = time.monotonic() + self.clock_period_s
        while True:
            if not self.context.ok():
                return False
            now = time.monotonic()
            if now >= deadline:
                return True
            if (self.clock and clock_from_ns is not None and clock_to_ns is not None
                    and now >= next_tick):
                # /clock between two messages: the bag time now, which never passes the next
                # message (due at the deadline) nor goes back before the last one.
                bag_now = clock_to_ns - int((deadline - now) * self.rate * 1e9)
                self._publish_clock(max(bag_now, clock_from_ns))
                next_tick = now + self.clock_period_s
            remaining = deadline - now
            if remaining > SPIN_S:
                time.sleep(min(remaining - SPIN_S, self.clock_period_s))

    def _messages(self) -> tuple[list[BagMessage], ReadResult]:
        result = ReadResult()
        messages = [m for m in read_bag(self.path, result)
                    if m.topic in self.selected]
        # In log-time order, as rosbag2 plays: a file holds its messages in the order they were
        # written, and a logger that drains topic by topic writes each topic's batch in turn.
        # Played in file order, /clock stepped back and forth by a batch's length, and the
        # controller judged data stale that never was.
        messages.sort(key=lambda m: m.log_time_ns)
        if result.error is not None:
            self.bag_error = result.error
            self.get_logger().error(f'{result.error}; playing the {len(messages)} messages '
                                    f'before it')
        return messages, result

    def _wait_for_discovery(self) -> None:
        deadline = time.monotonic() + self.start_delay_s
        self._wait_until(deadline)

    def _wait_for_readers(self, topics: set[str]) -> None:
        """Wait until each of ``topics`` has ``wait_for_subscribers`` matched readers."""
        wanted = self.wait_for_subscribers
        deadline = time.monotonic() + READER_WAIT_LIMIT_S
        while any(self._pubs[t].get_subscription_count() < wanted for t in topics):
            if time.monotonic() > deadline:
                self.get_logger().warning(f'playing although not every topic has {wanted} '
                                          f'readers after {READER_WAIT_LIMIT_S:g} s')
                return
            if not self._wait_until(time.monotonic() + 0.01):
                return

    # -- play -----------------------------------------------------------------------------

    def play(self) -> int:
        """Publish every selected message on its recorded schedule; return the exit status."""
        messages, _ = self._messages()
        messages = [m for m in messages if m.topic in self._pubs]
        if not messages:
            self.get_logger().warning('nothing to play')
            return 3 if self.bag_error else 0
        first = min(m.log_time_ns for m in messages)
        schedule = Schedule(first, self.offset_ns, self.rate)
        self.deviations_s: list[float] = []
        # Readers first, then the start delay: a writer counts a reader as matched before the
        # reader has matched the writer, and what is published in between is lost to it.
        self._wait_for_readers({m.topic for m in messages})
        self._wait_for_discovery()
        while self.context.ok():
            start = time.monotonic()
            previous = first + self.offset_ns
            for message in messages:
                if schedule.skip(message.log_time_ns):
                    continue
                due = start + schedule.wall_offset_s(message.log_time_ns)
                if not self._wait_until(due, previous, message.log_time_ns):
                    return 0
                if self.clock:
                    self._publish_clock(message.log_time_ns)
                self._pubs[message.topic].publish(message.data)
                self.deviations_s.append(time.monotonic() - due)
                self.published += 1
                previous = message.log_time_ns
            if not self.loop:
                break
        self.get_logger().info(f'played {self.published} messages')
        return 3 if self.bag_error else 0

    # -- regression -----------------------------------------------------------------------

    def regress(self) -> int:
        """Feed the bag's plant topics to the live controller; report every difference."""
        kind = self._controller_kind()
        if kind is None:
            print('bag_replay: no mode_controller subscribes to joint_states and to one of '
                  f'{graph.DEMAND} (wall time) or {graph.STEP_DEMAND} (lockstep) within '
                  f'{self.answer_timeout_s + self.start_delay_s:g} s', file=sys.stderr)
            return 4
        if self.lockstep and kind == 'wall':
            print(f'bag_replay: {self.path} is a lock-step bag, whose answers are compared '
                  'sample by sample: start mode_controller with lockstep:=true (this one runs '
                  'on wall time)', file=sys.stderr)
            return 4
        differences = self._regress_wall() if kind == 'wall' else self._regress_lockstep()
        if differences is None:
            return 4
        what = 'lock-step answers' if self.lockstep else 'gear changes'
        if differences:
            print(f'bag_replay: {len(differences)} difference(s) in the {what} of {self.path}:')
            for diff in differences:
                print(f'  {diff}')
        else:
            stepped = ', stepped in lock-step' if kind == 'lockstep' and not self.lockstep else ''
            print(f'bag_replay: {self.compared} {what} of {self.path} compared{stepped}, '
                  'no difference')
        sys.stdout.flush()
        if self.report_file:
            self._write_report()
        if self.bag_error is not None:
            return 3
        return 1 if differences else 0

    def _controller_kind(self) -> str | None:
        """``'lockstep'`` or ``'wall'``: how the controller that reads joint_states runs.

        A lock-step controller takes its demand on rbla/step_demand, a wall-time one on
        /demand.  A node reading both (a logger that records everything) is not a controller.
        None if no controller showed up within the start-up allowance.
        """
        def nodes(topic: str) -> set[tuple[str, str]]:
            return {(i.node_namespace, i.node_name)
                    for i in self.get_subscriptions_info_by_topic(topic)}

        deadline = time.monotonic() + self.answer_timeout_s + self.start_delay_s
        while True:
            readers = nodes('/' + graph.JOINT_STATES)
            stepped = nodes('/' + graph.STEP_DEMAND)
            timed = nodes('/' + graph.DEMAND)
            if readers & (stepped - timed):
                return 'lockstep'
            if readers & (timed - stepped):
                return 'wall'
            if time.monotonic() > deadline or not self._wait_until(time.monotonic() + 0.01):
                return None

    def _write_report(self) -> None:
        """The decisions compared, recorded and replayed, as CSV rows ``source,t_s,gear``."""
        try:
            with open(self.report_file, 'w', newline='', encoding='utf-8') as handle:
                out = csv.writer(handle)
                out.writerow(['source', 't_s', 'gear'])
                out.writerows((s, f'{t * 1e-9:.6f}', g) for s, t, g in self.decisions)
        except OSError as err:
            print(f'bag_replay: cannot write report_file {self.report_file}: {err.strerror}',
                  file=sys.stderr)

    def _regress_lockstep(self) -> list[Difference] | None:
        """Step the bag's samples to a lock-step controller and compare its answers."""
        self.selected |= {'/' + graph.STEP_ACK, '/' + graph.GEAR}
        messages, _ = self._messages()
        recorded: dict[int, int] = {}
        log_of: dict[int, int] = {}
        if self.lockstep:
            samples = [(stamp_ns(deserialize_message(m.data, JointState).header), m.data)
                       for m in messages if m.topic == '/' + graph.JOINT_STATES]
            demands = [m.data for m in messages if m.topic == '/' + graph.DEMAND]
            for m in messages:
                if m.topic == '/' + graph.STEP_ACK:
                    ack = deserialize_message(m.data, Header)
                    gear = graph.decode_ack(ack.frame_id)
                    if gear is not None:
                        recorded.setdefault(stamp_ns(ack), gear)
            steps = pair_lockstep(samples, demands)
        else:
            steps, log_of = pair_by_log_time(
                ((m.log_time_ns, stamp_ns(deserialize_message(m.data, JointState).header),
                  m.data) for m in messages if m.topic == '/' + graph.JOINT_STATES),
                ((m.log_time_ns, m.data) for m in messages if m.topic == '/' + graph.DEMAND),
                serialize_message(Float64(data=0.0)))
        answers = self._step(steps)
        if answers is None:
            return None
        if not self.lockstep:
            return self._compare_stepped_wall_bag(messages, steps, log_of, answers)
        self.compared = sum(1 for s in steps if s.stamp_ns in recorded)
        start = steps[0].stamp_ns if steps else 0
        for source, gears in (('recorded', recorded), ('replayed', answers)):
            self.decisions += [(source, s.stamp_ns - start, gears[s.stamp_ns])
                               for s in steps if s.stamp_ns in gears]
        return compare_answers(recorded, answers, start, (s.stamp_ns for s in steps))

    def _compare_stepped_wall_bag(self, messages: list[BagMessage], steps: list[Step],
                                  log_of: dict[int, int],
                                  answers: dict[int, int]) -> list[Difference]:
        """A wall-time bag's gear changes against the lock-step answers.

        Each answer's change is placed at the log time of the sample it answered.
        """
        first = min((m.log_time_ns for m in messages), default=0)
        recorded = gear_changes((m.log_time_ns, deserialize_message(m.data, UInt8).data)
                                for m in messages if m.topic == '/' + graph.GEAR)
        changes = gear_changes((log_of[s.stamp_ns], answers[s.stamp_ns]) for s in steps)
        self.compared = max(len(recorded), len(changes))
        for source, events in (('recorded', recorded), ('replayed', changes)):
            self.decisions += [(source, t - first, gear) for t, gear in events]
        return compare_changes(recorded, changes, first, self.tolerance_ns)

    def _step(self, steps: list[Step]) -> dict[int, int] | None:
        """Each step to the controller in turn, waiting for its answer: stamp -> gear."""
        answers: dict[int, int] = {}
        ready = threading.Event()
        got = threading.Condition()

        def on_ack(msg: Header) -> None:
            gear = graph.decode_ack(msg.frame_id)
            if gear is None:
                ready.set()
                return
            with got:
                answers.setdefault(stamp_ns(msg), gear)
                got.notify_all()

        self.create_subscription(Header, graph.STEP_ACK, on_ack, STATE_QOS)
        # The controller pairs each sample with the demand stamped like it: the recording's
        # order pairs them (pair_lockstep), and each step's demand goes out stamped.  The
        # controller announces itself only once this writer exists.
        stamped_pub = self.create_publisher(JointState, graph.STEP_DEMAND, STATE_QOS)
        if not ready.wait(self.answer_timeout_s + self.start_delay_s):
            print('bag_replay: no lock-step mode_controller announced itself on rbla/step_ack '
                  f'within {self.answer_timeout_s + self.start_delay_s:g} s', file=sys.stderr)
            return None
        js_pub = self._pubs['/' + graph.JOINT_STATES]
        demand_pub = self._pubs.get('/' + graph.DEMAND) or self.create_publisher(
            Float64, graph.DEMAND, STATE_QOS)
        while (js_pub.get_subscription_count() == 0
               or stamped_pub.get_subscription_count() == 0):
            if not self._wait_until(time.monotonic() + 0.01):
                return None
        for step in steps:
            if not self.context.ok():
                return None
            self._publish_clock(step.stamp_ns)
            demand_pub.publish(step.demand)
            stamped_pub.publish(step_demand(step.stamp_ns,
                                            deserialize_message(step.demand, Float64).data))
            js_pub.publish(step.state)
            with got:
                if not got.wait_for(partial(answers.__contains__, step.stamp_ns),
                                    self.answer_timeout_s):
                    print(f'bag_replay: no answer for the state at {step.stamp_ns * 1e-9:.4f} s '
                          f'within {self.answer_timeout_s:g} s', file=sys.stderr)
                    return None
            self.published += 1
        return answers

    def _regress_wall(self) -> list[Difference] | None:
        self.selected |= {'/' + graph.GEAR}
        messages, _ = self._messages()
        first = min((m.log_time_ns for m in messages), default=0)
        recorded = gear_changes((m.log_time_ns, deserialize_message(m.data, UInt8).data)
                                for m in messages if m.topic == '/' + graph.GEAR)
        replayed: list[tuple[int, int]] = []
        lock = threading.Lock()

        def on_gear(msg: UInt8) -> None:
            with lock:
                replayed.append((self._clock_now_ns, int(msg.data)))

        self._clock_now_ns = first
        self.create_subscription(UInt8, graph.GEAR, on_gear, LATCHED_QOS)
        self._publish_clock(first)
        js_pub = self._pubs['/' + graph.JOINT_STATES]
        deadline = time.monotonic() + self.answer_timeout_s + self.start_delay_s
        while js_pub.get_subscription_count() == 0:
            if time.monotonic() > deadline or not self._wait_until(time.monotonic() + 0.01):
                print('bag_replay: no mode_controller subscribes to joint_states',
                      file=sys.stderr)
                return None
        self._wait_for_discovery()
        plant = [m for m in messages if m.topic in self._pubs]
        schedule = Schedule(first, 0, self.rate)
        start = time.monotonic()
        for message in plant:
            due = start + schedule.wall_offset_s(message.log_time_ns)
            if not self._wait_until(due):
                return None
            self._clock_now_ns = message.log_time_ns
            self._publish_clock(message.log_time_ns)
            self._pubs[message.topic].publish(message.data)
            self.published += 1
        self._wait_until(time.monotonic() + 0.5)  # the last decisions still on their way
        with lock:
            changes = gear_changes(replayed)
        self.compared = max(len(recorded), len(changes))
        for source, events in (('recorded', recorded), ('replayed', changes)):
            self.decisions += [(source, t - first, gear) for t, gear in events]
        return compare_changes(recorded, changes, first, self.tolerance_ns)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``bag_replay``."""
    prepare_environment()
    rclpy.init(args=args)
    node: BagReplay | None = None
    executor = SingleThreadedExecutor()
    spinner = None
    try:
        node = BagReplay()
        executor.add_node(node)
        spinner = threading.Thread(target=_spin, args=(executor,), daemon=True)
        spinner.start()
        return node.regress() if node.mode == 'regression' else node.play()
    except ConfigError as err:
        print(f'[rbla_ros] invalid parameter {err}', file=sys.stderr, flush=True)
        return 2
    except KeyboardInterrupt:
        return 0
    except RCLError:
        # SIGINT/SIGTERM shut the context down between a wait and a publish: a clean stop.
        # With the context still up the error is real.
        if rclpy.ok():
            raise
        return 0
    finally:
        # The spinning thread must be joined before the interpreter exits, or the C++ side
        # aborts.
        shutdown()
        stop_executor(executor, timeout_sec=2.0)
        if spinner is not None:
            spinner.join(timeout=2.0)
        if node is not None:
            node.destroy_node()


def _spin(executor: SingleThreadedExecutor) -> None:
    try:
        executor.spin()
    except (ExternalShutdownException, RCLError):
        pass  # the main thread shut the context down: that ends the spin


if __name__ == '__main__':
    raise SystemExit(main())
