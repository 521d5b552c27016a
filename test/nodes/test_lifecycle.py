"""The managed plant and CAN bridge, driven through lifecycle_msgs from a plain rclpy client.

Every transition goes through the node's own ``~/change_state`` and is read back with
``~/get_state``; what each state does is seen where a user sees it: on joint_states,
derailleur/engaged and /diagnostics, and on the CAN bus through an independent python-can
receiver.  docs/lifecycle.md has the table these tests check.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
import math
from pathlib import Path
import threading
import time
from typing import Any

from conftest import RIG_YAML, spin_until
import pytest

from rbla_ros.apps.processes import node_command, NodeProcess

#: The rig's strap spring about the spool, k r_d^2 [N·m/rad] (§6: 184 mm spool), for the
#: 0.36 N/mm spring of config/rig.yaml and the 1.44 N/mm one a reconfigure sets.
R_D = 0.184
K_NM_PER_RAD = {0.36: 0.36e3 * R_D ** 2, 1.44: 1.44e3 * R_D ** 2}
BRAKE, IDLE, LAUNCH = 0, 1, 2
#: Margin for a sample already on its way when a transition returns (one DDS hop) [s].
IN_FLIGHT_S = 0.05
#: The tests' gear commands go on topics of their own (the bridge test's nodes are in this
#: namespace, the plant test's remaps its gear topic): a latched gear that one test left
#: behind cannot reach a later test's plant.
NS = '/lifecycle_test'
GEAR = f'{NS}/derailleur/gear'



class Lifecycle:
    """``~/change_state`` and ``~/get_state`` of node ``name`` (its full name), from ``node``."""

    def __init__(self, node: Any, executor: Any, name: str) -> None:
        from lifecycle_msgs.srv import ChangeState, GetState

        self.executor = executor
        self.change = node.create_client(ChangeState, f'{name}/change_state')
        self.get = node.create_client(GetState, f'{name}/get_state')
        assert spin_until(executor, lambda: self.change.service_is_ready()
                          and self.get.service_is_ready(), 30.0), f'{name}: no lifecycle services'

    def _call(self, client: Any, request: Any) -> Any:
        future = client.call_async(request)
        assert spin_until(self.executor, future.done, 20.0), 'no answer'
        return future.result()

    def state(self) -> str:
        from lifecycle_msgs.srv import GetState

        return str(self._call(self.get, GetState.Request()).current_state.label)

    def do(self, label: str) -> bool:
        """Trigger the transition ``label`` (configure, activate, ...); whether it succeeded."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        request = ChangeState.Request(transition=Transition(label=label))
        return bool(self._call(self.change, request).success)


def spin_for(executor: Any, seconds: float) -> None:
    spin_until(executor, lambda: False, seconds)


class Seen:
    """What the test's node received: joint_states (receive time, message), engaged, and the
    /diagnostics statuses of one node (receive time, message, values)."""

    def __init__(self, node: Any, fragment: str) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import UInt8

        self.states: list[tuple[float, Any]] = []
        self.engaged: list[tuple[float, int]] = []
        self.diagnostics: list[tuple[float, str, dict[str, str]]] = []
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(JointState, 'joint_states',
                                 lambda m: self.states.append((time.monotonic(), m)), 100)
        node.create_subscription(UInt8, 'derailleur/engaged',
                                 lambda m: self.engaged.append((time.monotonic(), m.data)),
                                 latched)

        def diag(m: Any) -> None:
            for s in m.status:
                if fragment in s.name:
                    self.diagnostics.append((time.monotonic(), s.message,
                                             {v.key: v.value for v in s.values}))
        node.create_subscription(DiagnosticArray, '/diagnostics', diag, 50)

    def states_after(self, t: float) -> list[Any]:
        return [m for at, m in self.states if at > t]

    def diagnostic(self, predicate: Callable[[str, dict[str, str]], bool]) -> bool:
        return any(predicate(m, v) for _, m, v in self.diagnostics)


def spring_rate(states: list[Any]) -> float:
    """Spring torque over spring angle of the taut samples (the strap's k r_d^2)."""
    rates = [m.effort[1] / m.position[1] for m in states if m.position[1] > 0.3]
    assert rates, 'the spring never wound past 0.3 rad'
    return sum(rates) / len(rates)


def test_plant_transitions(ros: tuple[Any, Any], tmp_path: Path) -> None:
    """The plant from unconfigured through every transition, the error state included.

    unconfigured and inactive publish nothing; active streams joint_states; deactivate
    silences it within one sample and idles the derailleur (the rig steps on: the operator's
    handle keeps turning, so the shift completes); the next activate resumes in idle;
    cleanup, a set of spring_stiffness_n_per_mm, configure and activate give a spring whose
    torque over angle is the new k r_d^2; a configure with a bad value fails into the error
    state, which /diagnostics reports by name, and leaves the node unconfigured.
    """
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import UInt8

    context, executor = ros
    node = Node('lifecycle_probe', context=context)
    executor.add_node(node)
    seen = Seen(node, 'plant_emulator')
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    gear = node.create_publisher(UInt8, GEAR, latched)
    params = AsyncParameterClient(node, 'plant_emulator')
    command = node_command('plant_emulator', params_file=RIG_YAML, scratch_dir=tmp_path,
                           overrides={'autostart': False, 'diagnostics_period_s': 0.2,
                                      'commander': '/lifecycle_probe'})  # this test commands
    command += ['-r', f'derailleur/gear:={GEAR}']
    with NodeProcess(command, log_path=tmp_path / 'plant.log') as plant:
        lc = Lifecycle(node, executor, '/plant_emulator')

        def set_param(name: str, value: object) -> tuple[bool, str]:
            future = params.set_parameters([Parameter(name, value=value)])
            assert spin_until(executor, future.done, 10.0)
            result = future.result().results[0]
            return bool(result.successful), str(result.reason)

        assert lc.state() == 'unconfigured'
        spin_for(executor, 0.5)
        assert not seen.states, 'joint_states while unconfigured'
        assert spin_until(executor, lambda: seen.diagnostic(
            lambda m, v: v.get('lifecycle_state') == 'unconfigured'), 5.0), seen.diagnostics

        assert lc.do('configure') and lc.state() == 'inactive'
        spin_for(executor, 0.5)
        assert not seen.states, 'joint_states while inactive (configured)'

        assert lc.do('activate') and lc.state() == 'active'
        gear.publish(UInt8(data=BRAKE))
        assert spin_until(executor, lambda: len(seen.states) > 300, 10.0), plant.log()
        assert set_param('spring_stiffness_n_per_mm', 1.44)[1].startswith('read-only while '
                                                                          'active')
        assert spring_rate([m for _, m in seen.states]) == pytest.approx(K_NM_PER_RAD[0.36],
                                                                         rel=0.01)
        assert seen.states[-1][1].position[3] == BRAKE

        assert lc.do('deactivate')
        off = time.monotonic()
        assert lc.state() == 'inactive'
        spin_for(executor, 1.0)  # 1 s at 4 pi rad/s: the shift's pi rad of travel is done
        assert not seen.states_after(off + IN_FLIGHT_S), 'joint_states after deactivate'
        assert seen.diagnostic(lambda m, v: m.startswith('inactive (lifecycle)')
                               and v['lifecycle_state'] == 'inactive')

        assert lc.do('activate')
        on = time.monotonic()
        assert spin_until(executor, lambda: len(seen.states_after(on)) > 20, 5.0)
        first = seen.states_after(on)[0]
        assert first.position[3] == IDLE, 'the rig did not idle while inactive'
        assert seen.engaged[-1][1] == IDLE
        # The latched brake command is not heard again: the rig stays idle (the spring holds).
        held = [m.position[1] for m in seen.states_after(on)]
        assert max(held) - min(held) < 1e-9

        assert lc.do('deactivate') and lc.do('cleanup') and lc.state() == 'unconfigured'
        assert set_param('spring_stiffness_n_per_mm', 1.44) == (True, '')
        assert lc.do('configure') and lc.do('activate')
        again = time.monotonic()
        gear.publish(UInt8(data=BRAKE))
        assert spin_until(executor, lambda: len(seen.states_after(again)) > 300, 10.0)
        assert spring_rate(seen.states_after(again)) == pytest.approx(K_NM_PER_RAD[1.44],
                                                                      rel=0.01)

        # A bad value: publish_rate_hz must divide rate_hz (1000 Hz) -> configure fails.
        assert lc.do('deactivate') and lc.do('cleanup')
        assert set_param('publish_rate_hz', 300.0)[0]
        failed = time.monotonic()
        assert not lc.do('configure')
        assert lc.state() == 'unconfigured'
        assert spin_until(executor, lambda: any(
            at > failed and 'configure failed' in m and 'publish_rate_hz' in m
            and v.get('lifecycle_error', '').startswith('configure failed')
            for at, m, v in seen.diagnostics), 5.0), seen.diagnostics[-3:]
        assert set_param('publish_rate_hz', 200.0)[0]
        assert lc.do('configure') and lc.do('activate')
        last = time.monotonic()
        assert spin_until(executor, lambda: len(seen.states_after(last)) > 20, 10.0)

        assert lc.do('shutdown') and lc.state() == 'finalized'
        done = time.monotonic()
        spin_for(executor, 0.5)
        assert not seen.states_after(done + IN_FLIGHT_S), 'joint_states after shutdown'
        assert plant.alive(), plant.log()


class BusListener:
    """An independent python-can receiver on a virtual channel: (send time, id, data).

    The times are the frames' own timestamps, which python-can's virtual bus sets on send
    (wall clock): a frame received late still counts where it was sent.
    """

    def __init__(self, channel: str) -> None:
        import can

        self.bus = can.Bus(interface='virtual', channel=channel)
        self.frames: list[tuple[float, int, bytes]] = []
        self._running = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while self._running:
            message = self.bus.recv(0.05)
            if message is not None:
                self.frames.append((message.timestamp, message.arbitration_id,
                                    bytes(message.data)))

    def between(self, start: float, end: float = math.inf) -> list[tuple[float, int, bytes]]:
        return [f for f in self.frames if start < f[0] <= end]

    def close(self) -> None:
        self._running = False
        self._thread.join()
        self.bus.shutdown()


@contextmanager
def spinning(node: Any, context: Any, listener: BusListener) -> Iterator[None]:
    """``node`` spun by an executor of its own in a thread; at the end it and the listener go."""
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        yield
    finally:
        executor.shutdown()
        thread.join(timeout=5.0)
        node.destroy_node()
        listener.close()


def test_bridge_transitions(ros: tuple[Any, Any]) -> None:
    """The controller-side bridge on a python-can virtual bus, heard by a plain receiver.

    No frame while unconfigured or inactive; active, the cyclic GearCommand carries the
    controller's gear every tx_period_s; deactivate sends one GearCommand with the idle gear
    and then nothing; the next activate sends the controller's latest gear again (one that came
    while inactive); a reconfigure with tx_period_s 0.05 sends 20 commands a second instead of
    100; a DBC that does not exist fails configure into the error state, named on /diagnostics.
    """
    import cantools
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import UInt8

    from rbla_ros.nodes.can_bridge import CanBridge
    from rbla_ros.params.paths import config_file

    context, executor = ros
    dbc = cantools.database.load_file(str(config_file('rbla_rig.dbc')))
    command_id = dbc.get_message_by_name('GearCommand').frame_id

    def commands(frames: list[tuple[float, int, bytes]]) -> list[int]:
        return [int(dbc.decode_message(i, d)['GearIndex']) for _, i, d in frames
                if i == command_id]

    channel = f'rbla_lifecycle_{time.monotonic_ns()}'
    listener = BusListener(channel)
    bridge = CanBridge(context=context, namespace=NS, parameter_overrides=[
        Parameter('autostart', value=False), Parameter('interface', value='virtual'),
        Parameter('channel', value=channel), Parameter('diagnostics_period_s', value=0.2),
        Parameter('realtime_priority', value=0), Parameter('lock_memory', value=False),
        Parameter('commander', value='lifecycle_probe')])  # relative: in the bridge's namespace
    node = Node('lifecycle_probe', namespace=NS, context=context)
    executor.add_node(node)
    seen = Seen(node, 'can_bridge')
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    gear = node.create_publisher(UInt8, 'derailleur/gear', latched)
    with spinning(bridge, context, listener):
        lc = Lifecycle(node, executor, f'{NS}/can_bridge')
        assert lc.state() == 'unconfigured'
        gear.publish(UInt8(data=BRAKE))
        t = time.time()
        spin_for(executor, 0.5)
        assert not listener.between(t), 'frames while unconfigured'

        assert lc.do('configure') and lc.state() == 'inactive'
        t = time.time()
        spin_for(executor, 0.5)
        assert not listener.between(t), 'frames while inactive'

        assert lc.do('activate') and lc.state() == 'active'
        t = time.time()
        spin_for(executor, 1.0)
        sent = commands(listener.between(t))
        assert sent and set(sent) == {BRAKE}
        assert 80 <= len(sent) <= 110, len(sent)  # 100 a second at tx_period_s 0.01
        saw = [f'activate: {len(sent)} GearCommand {set(sent)} in 1 s']

        assert lc.do('deactivate')
        off = time.time()
        gear.publish(UInt8(data=LAUNCH))  # the controller's wish while the bridge is inactive
        spin_for(executor, 0.5)
        assert commands(listener.frames)[-1] == IDLE, 'deactivate sent no idle command'
        assert not listener.between(off), 'frames after deactivate'
        saw.append(f'deactivate: last GearCommand {commands(listener.frames)[-1]}, then '
                    f'{len(listener.between(off))} frames in 0.5 s')

        assert lc.do('activate')
        on = time.time()
        spin_for(executor, 0.3)
        assert set(commands(listener.between(on))) == {LAUNCH}
        saw.append(f'activate: GearCommand {set(commands(listener.between(on)))} (the gear '
                    'that came while inactive)')

        assert lc.do('deactivate') and lc.do('cleanup') and lc.state() == 'unconfigured'
        bridge_params = [Parameter('tx_period_s', value=0.05)]
        assert all(r.successful for r in bridge.set_parameters(bridge_params))
        assert lc.do('configure') and lc.do('activate')
        t = time.time()
        spin_for(executor, 1.0)
        assert 15 <= len(commands(listener.between(t))) <= 22  # 20 a second now
        saw.append(f'cleanup, tx_period_s 0.05, configure, activate: '
                    f'{len(commands(listener.between(t)))} GearCommand in 1 s')

        assert lc.do('deactivate') and lc.do('cleanup')
        assert all(r.successful for r in bridge.set_parameters(
            [Parameter('dbc_file', value='/nonexistent/rig.dbc')]))
        failed = time.monotonic()  # as Seen stamps what it receives
        assert not lc.do('configure') and lc.state() == 'unconfigured'
        assert spin_until(executor, lambda: any(
            at > failed and m.startswith('configure failed') and 'dbc_file' in m
            for at, m, _ in seen.diagnostics), 5.0), seen.diagnostics[-3:]
        assert lc.do('shutdown') and lc.state() == 'finalized'
        print('\nbridge on the bus: ' + '; '.join(saw))


def test_controller_across_a_plant_deactivate(ros: tuple[Any, Any], tmp_path: Path) -> None:
    """The mode controller and the plant as processes: while the plant is inactive the
    controller calls its data stale (and commands idle); after the next activate it recovers
    and decides on fresh samples again, with no restart of either process."""
    from rclpy.node import Node

    context, executor = ros
    node = Node('lifecycle_probe', context=context)
    executor.add_node(node)
    plant_seen = Seen(node, 'plant_emulator')
    controller = Seen(node, 'mode_controller')
    with NodeProcess(node_command('mode_controller', params_file=RIG_YAML),
                     log_path=tmp_path / 'controller.log') as ctl, \
            NodeProcess(node_command('plant_emulator', params_file=RIG_YAML),
                        log_path=tmp_path / 'plant.log') as plant:
        lc = Lifecycle(node, executor, '/plant_emulator')
        assert spin_until(executor, lambda: len(plant_seen.states) > 200, 20.0), plant.log()
        assert lc.state() == 'active'  # autostart
        assert lc.do('deactivate')
        off = time.monotonic()
        assert spin_until(executor, lambda: any(
            at > off and m == 'sensor data stale' for at, m, _ in controller.diagnostics),
            5.0), ctl.log()
        assert lc.do('activate')
        on = time.monotonic()
        # Recovered: statuses after the activate that are neither stale nor recovering.
        assert spin_until(executor, lambda: any(
            at > on + 0.1 and m not in ('sensor data stale', 'recovering from an interlock')
            for at, m, _ in controller.diagnostics), 10.0), controller.diagnostics[-5:]
        assert len(plant_seen.states_after(on)) > 0
        assert ctl.alive() and plant.alive()


def rig_parameters(**overrides: object) -> list[Any]:
    """config/rig.yaml's plant parameters (its ``/**`` and ``plant_emulator`` sections) as
    rclpy Parameters, with ``overrides``: for a plant made in this process."""
    from rclpy.parameter import Parameter
    import yaml

    doc = yaml.safe_load(Path(RIG_YAML).read_text(encoding='utf-8'))
    values = {**doc['/**']['ros__parameters'], **doc['plant_emulator']['ros__parameters'],
              **overrides}
    return [Parameter(k, value=v) for k, v in values.items()]


def test_plant_on_the_bus(ros: tuple[Any, Any]) -> None:
    """The plant's own CAN port (python-can virtual bus, the rig in a thread of the node):
    no frame while unconfigured or inactive, the rig's frames while active, none from the
    moment deactivate returns, again after activate, and none after cleanup (the port closed)."""
    import cantools

    from rbla_ros.nodes.plant_emulator import PlantEmulator
    from rbla_ros.params.paths import config_file

    context, _ = ros
    dbc = cantools.database.load_file(str(config_file('rbla_rig.dbc')))
    state_a = dbc.get_message_by_name('RigStateA').frame_id
    channel = f'rbla_lifecycle_plant_{time.monotonic_ns()}'
    listener = BusListener(channel)
    plant = PlantEmulator(context=context, parameter_overrides=rig_parameters(
        autostart=False, can_interface='virtual', can_channel=channel, realtime_priority=0,
        lock_memory=False, diagnostics_period_s=0.2))

    def states(start: float, end: float = math.inf) -> int:
        return sum(1 for _, i, _ in listener.between(start, end) if i == state_a)

    def transition(trigger: Callable[[], Any]) -> float:
        from rclpy.lifecycle import TransitionCallbackReturn

        assert trigger() == TransitionCallbackReturn.SUCCESS, plant.lifecycle_error
        return time.time()

    seen: list[str] = []

    def after(what: str, since: float, seconds: float) -> int:
        time.sleep(seconds)
        n = states(since, since + seconds)
        seen.append(f'{what}: {n} RigStateA frames in the next {seconds:g} s')
        return n

    with spinning(plant, context, listener):
        assert after('unconfigured', time.time(), 0.3) == 0, 'frames while unconfigured'
        assert after('configure', transition(plant.trigger_configure), 0.3) == 0, \
            'frames while inactive (configured)'
        # 200 a second while active (the DBC's RigStateA cycle): at least 50 in 0.5 s.
        assert after('activate', transition(plant.trigger_activate), 0.5) >= 50
        assert after('deactivate', transition(plant.trigger_deactivate), 0.5) == 0, \
            'frames after deactivate'
        assert after('activate again', transition(plant.trigger_activate), 0.5) >= 50
        transition(plant.trigger_deactivate)
        assert after('deactivate, cleanup', transition(plant.trigger_cleanup), 0.3) == 0
        assert plant.state_label == 'unconfigured'
        transition(plant.trigger_shutdown)
        assert plant.state_label == 'finalized'
        print('\nplant on the bus: ' + '; '.join(seen))
