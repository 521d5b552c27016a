"""The nodes as real processes over DDS: the rig loop, bad input, staleness, clean shutdown."""

from __future__ import annotations

import math
from pathlib import Path
import signal
import subprocess
import sys
import time

from conftest import RIG_YAML, spin_until, status_messages
import numpy as np
import pytest

from rbla_ros.apps.processes import node_command, NodeProcess

K_SPRING = 0.72e3          # N/m
R_D, DRAG, INERTIA = 0.184, 0.73, 0.15
# Controller limits from config/rig.yaml: full at 4.8 - pi * (1/16) - 0.05 - 0.2 (the charge
# and slip margins); empty at pi / 16.
SPRING_MAX = 4.8
FULL = 4.8 - math.pi / 16 - 0.05 - 0.2
#: What a wall-clock check here allows on top of the controller's own latency: two DDS hops
#: (state out, gear back) and this test process's scheduling [s].
DELIVERY_S = 0.030
EMPTY = math.pi / 16


def test_cross_process_rig_loop(ros: tuple[object, object], tmp_path: Path) -> None:
    """Plant and controller as two processes: charge, idle at the limit, launch returns energy.

    Energy, from the joint_states end points of the launch (launch-gear samples: spring speed
    < 0): released 1/2 k r_d^2 (theta_a^2 - theta_b^2) equals the axle's 1/2 J (w_b^2 - w_a^2)
    plus drag 0.73 N·m x (axle_b - axle_a), within 1%.  The handle is let go (torque 0) for the
    whole launch, so no other work enters.

    The charge stops at the limit (FULL) and the launch empties the spring unless the
    controller idled on late data (by requirement, within 20 ms of the data going late): each
    such idle holds the derailleur for recovery_s (0.25 s) while the operator's brake phase
    runs on, and the brake demand may end first; an idle in mid-launch leaves the axle faster,
    and the policy's look-ahead may then call the spring empty early.  A short charge or an
    unfinished launch is therefore a failure unless the controller counted such idles (stale
    streams, own overruns, host stalls).  The energy balance of the launch holds either way.
    """
    from rbla_ros.apps.monitor import RigMonitor
    from rbla_ros.apps.rig_demo import node_figures, run_spring

    context, executor = ros
    monitor = RigMonitor(context=context)
    executor.add_node(monitor)  # type: ignore[attr-defined]
    run = run_spring(0.72, params_file=RIG_YAML, out_dir=tmp_path, context=context,
                     monitor=monitor, executor=executor)
    rec = run.recording
    peak = float(np.max(rec.spring_angle))
    assert peak <= SPRING_MAX, peak
    control = node_figures(run.processes)['mode_controller']
    late = {k: int(control[k]) for k in ('stale_streams', 'own_overruns', 'host_stalls')}
    on_time = sum(late.values()) == 0
    assert peak >= FULL or not on_time, (
        f'the charge stopped at {peak:.3f} rad, short of {FULL:.3f}, with no idle on late data '
        f'counted: {control}')
    # The gear went brake -> idle at the limit, then launch -> idle when empty.
    gears = [g for _, g in run.gear_events]
    assert gears[:1] == [1] and 0 in gears and 2 in gears
    assert gears[gears.index(0) + 1] == 1
    assert gears[-1] == 1
    launching = np.flatnonzero(rec.spring_speed < 0.0)
    a, b = launching[0] - 1, launching[-1]
    assert np.all(rec.handle_torque[a:b + 1] == 0.0)
    energy = lambda th: 0.5 * K_SPRING * (R_D * max(th, 0.0)) ** 2  # noqa: E731
    released = energy(rec.spring_angle[a]) - energy(rec.spring_angle[b])
    kinetic = 0.5 * INERTIA * (rec.axle_speed[b] ** 2 - rec.axle_speed[a] ** 2)
    drag = DRAG * (rec.axle_angle[b] - rec.axle_angle[a])
    assert kinetic + drag == pytest.approx(released, rel=0.01)
    if on_time:
        assert released == pytest.approx(energy(peak), rel=0.01)  # launch empties the spring
        assert rec.spring_angle[-1] <= EMPTY
    assert np.all(np.diff(rec.t_s) > 0)  # in order, no duplicates


def test_a_run_without_a_launch_says_what_its_nodes_saw() -> None:
    """A controller that idled on every stall may never launch: the demo's error names the
    missing phase and gives the nodes' timing figures, which it keeps for a caller."""
    from rbla_ros.apps.rig_demo import IncompleteRunError

    plant = {'missed_deadlines': '14', 'host_missed_deadlines': '14',
             'period_error_max_us': '19207.1'}
    control = {'stale_streams': '1', 'own_overruns': '0', 'host_stalls': '9'}
    processes = [('plant_emulator', 1.0, 12.0, {'plant_emulator': plant}),
                 ('mode_controller', 1.0, 12.0, {'mode_controller': control})]
    err = IncompleteRunError(0.72, 'the recording has no launch-gear sample', processes)
    text = str(err)
    assert text.startswith('spring k = 0.72 N/mm: the recording has no launch-gear sample')
    assert "14 missed deadlines (14 the host's)" in text and '(max 19207.1)' in text
    assert '1 stale stream' in text and '9 host stall' in text
    assert err.processes is processes and isinstance(err, RuntimeError)


def _refusal(executable: str, overrides: dict[str, object], scratch: Path) -> str:
    # rcl keeps the first params file's type when a later file retypes a parameter, so a
    # wrong-type override is given on its own, over the declared defaults.
    wrong_type = any(isinstance(v, str) for v in overrides.values())
    argv = node_command(executable, params_file=None if wrong_type else RIG_YAML,
                        overrides=overrides, scratch_dir=scratch)
    done = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    return done.stdout + done.stderr


@pytest.mark.parametrize(('executable', 'overrides', 'name'), [
    ('plant_emulator', {'spring_stiffness_n_per_mm': -0.36}, 'spring_stiffness_n_per_mm'),
    ('plant_emulator', {'sprocket_ratios': [0.875, 1.125]}, 'sprocket_ratios'),
    ('plant_emulator', {'brake_gear': 2, 'launch_gear': 0}, 'brake_gear'),
    ('plant_emulator', {'publish_rate_hz': 300.0}, 'publish_rate_hz'),
    ('plant_emulator', {'profile.drive': ['speed', 'speed']}, 'profile.drive'),
    ('plant_emulator', {'inertia_kg_m2': 'heavy'}, 'inertia_kg_m2'),
    ('mode_controller', {'spring_angle_max_rad': 6.0}, 'spring_angle_max_rad'),
    ('mode_controller', {'demand_exit': 0.9}, 'demand_exit'),
    ('mode_controller', {'stale_timeout_s': 0.0}, 'stale_timeout_s'),
])
def test_invalid_parameters_refuse_start(executable: str, overrides: dict[str, object],
                                         name: str, tmp_path: Path) -> None:
    out = _refusal(executable, overrides, tmp_path)
    assert f'invalid parameter {name}' in out, out


def test_runtime_parameter_sets_are_checked(ros: tuple[object, object], tmp_path: Path) -> None:
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    context, executor = ros
    node = Node('param_probe', context=context)
    executor.add_node(node)  # type: ignore[attr-defined]
    with NodeProcess(node_command('mode_controller', params_file=RIG_YAML),
                     log_path=tmp_path / 'controller.log') as proc, \
            NodeProcess(node_command('plant_emulator', params_file=RIG_YAML),
                        log_path=tmp_path / 'plant.log') as plant:
        client = AsyncParameterClient(node, 'mode_controller')
        plant_client = AsyncParameterClient(node, 'plant_emulator')
        assert spin_until(executor, lambda: client.services_are_ready()
                          and plant_client.services_are_ready(), 30.0), proc.log()

        def set_one(c: AsyncParameterClient, name: str, value: object) -> tuple[bool, str]:
            future = c.set_parameters([Parameter(name, value=value)])
            assert spin_until(executor, future.done, 10.0)
            result = future.result().results[0]
            return result.successful, result.reason

        ok, reason = set_one(client, 'spring_angle_max_rad', 6.0)
        assert not ok and 'spring_angle_max_rad' in reason and 'strap limit' in reason
        ok, reason = set_one(client, 'spring_angle_max_rad', -1.0)
        assert not ok
        ok, _ = set_one(client, 'spring_angle_max_rad', 4.5)
        assert ok
        ok, reason = set_one(plant_client, 'spring_stiffness_n_per_mm', 1.44)
        assert not ok and 'read-only' in reason
        assert plant.alive()


#: The rig's 0.36 N/mm spring on the 184 mm spool, about the spool: k r_d^2 [N·m/rad].
SPRING_NM_PER_RAD = 0.36e3 * 0.184 ** 2


class StimulusPlant:
    """A test publisher standing in for the plant: real rclpy, real DDS, scripted values."""

    def __init__(self, context: object, executor: object, *, sim_time: bool = False) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64, UInt8

        from rbla_ros.nodes.common import DIAGNOSTICS_QOS, LATCHED_QOS, STATE_QOS

        self.node = Node('stimulus', context=context,  # type: ignore[arg-type]
                         parameter_overrides=[Parameter('use_sim_time', value=False)])
        executor.add_node(self.node)  # type: ignore[attr-defined]
        self.executor = executor
        self.js = self.node.create_publisher(JointState, 'joint_states', STATE_QOS)
        self.demand = self.node.create_publisher(Float64, 'demand', STATE_QOS)
        self.clock = self.node.create_publisher(Clock, '/clock', 10) if sim_time else None
        self.gears: list[tuple[float, int]] = []
        self.diags: list[tuple[float, dict[str, str]]] = []
        self.node.create_subscription(UInt8, 'derailleur/gear', lambda m: self.gears.append(
            (time.monotonic(), int(m.data))), LATCHED_QOS)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag,
                                      DIAGNOSTICS_QOS)
        self.sim_ns = 1_000_000_000
        self._msg = JointState()
        self._msg.name = ['axle', 'spring']
        self._float64 = Float64

    def _on_diag(self, msg: object) -> None:
        for st in msg.status:  # type: ignore[attr-defined]
            if 'mode_controller' in st.name:
                self.diags.append((time.monotonic(), {kv.key: kv.value for kv in st.values}))

    def tick_clock(self, ns: int) -> None:
        from rosgraph_msgs.msg import Clock

        self.sim_ns += ns
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(self.sim_ns, 1_000_000_000)
        assert self.clock is not None
        self.clock.publish(msg)

    def sample(self, spring: float = 2.0, speed: float = 10.0) -> None:
        self._msg.position = [0.0, spring]
        self._msg.velocity = [speed, 0.0]
        # A consistent sample: the strap's torque for this angle, k r_d^2 theta (the controller
        # checks the torque against the angle).
        self._msg.effort = [0.0, SPRING_NM_PER_RAD * max(spring, 0.0)]
        self.js.publish(self._msg)
        self.demand.publish(self._float64(data=-2.0))

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.0005)  # type: ignore[attr-defined]


def _feed_until_brake(stim: StimulusPlant, sim: bool = False) -> None:
    deadline = time.monotonic() + 30.0
    while not (stim.gears and stim.gears[-1][1] == 0):
        assert time.monotonic() < deadline, 'controller never braked'
        if sim:
            stim.tick_clock(1_000_000)
        stim.sample()
        stim.spin(0.001)


def test_stale_stream_idles_within_20ms_wall(ros: tuple[object, object], tmp_path: Path) -> None:
    """Stop joint_states: the controller idles 15 ms (stale_timeout_s) after the last sample.

    Its own measure (sample_age_ms on /diagnostics, published the moment it went stale) must be
    within 20 ms.  The gear message must arrive back here within 20 ms plus DELIVERY_S (two DDS
    hops and this process's own scheduling), 50 ms in all.
    """
    context, executor = ros
    stim = StimulusPlant(context, executor)
    with NodeProcess(node_command('mode_controller', params_file=RIG_YAML),
                     log_path=tmp_path / 'controller.log') as proc:
        _feed_until_brake(stim)
        for _ in range(200):
            stim.sample()
            stim.spin(0.001)
        last = time.monotonic()
        stim.diags.clear()
        assert spin_until(executor, lambda: stim.gears[-1][1] == 1, 5.0), proc.log()
        idle_at = stim.gears[-1][0]
        assert spin_until(executor, lambda: any(d['reason'] == 'sensor data stale'
                                                for _, d in stim.diags), 5.0)
        stale = next(d for _, d in stim.diags if d['reason'] == 'sensor data stale')
        assert float(stale['sample_age_ms']) <= 20.0, stale
        assert int(stale['stale_events']) >= 1
        assert idle_at - last <= 0.020 + DELIVERY_S, idle_at - last


def test_stale_stream_idles_within_20ms_sim_time(ros: tuple[object, object],
                                                 tmp_path: Path) -> None:
    """With use_sim_time the same interlock runs on /clock: idle by 20 ms of sim time.

    The clock advances 1 ms per step with a 5 ms wall pause, so the controller has time to
    answer each step; the first step at which the idle gear has arrived bounds the latency.
    From 14 ms on, each step waits up to 200 ms of wall time for the gear: a 5 ms pause can be
    shorter than two DDS hops on a loaded machine, and what is tested is the sim-time bound,
    not this machine's wall-clock latency.
    """
    context, executor = ros
    stim = StimulusPlant(context, executor, sim_time=True)
    argv = node_command('mode_controller', params_file=RIG_YAML,
                        overrides={'use_sim_time': True}, scratch_dir=tmp_path)
    with NodeProcess(argv, log_path=tmp_path / 'controller.log') as proc:
        for _ in range(50):
            stim.tick_clock(1_000_000)
            stim.spin(0.01)
        _feed_until_brake(stim, sim=True)
        last_sample_ns = stim.sim_ns
        idle_ns = None
        for _ in range(100):
            stim.tick_clock(1_000_000)
            if stim.sim_ns - last_sample_ns < 14_000_000:
                stim.spin(0.005)
            else:
                spin_until(executor, lambda: stim.gears[-1][1] == 1, 0.2)
            if stim.gears[-1][1] == 1:
                idle_ns = stim.sim_ns
                break
        assert idle_ns is not None, proc.log()
        assert idle_ns - last_sample_ns <= 20_000_000, idle_ns - last_sample_ns
        assert idle_ns - last_sample_ns >= 15_000_000  # not before the timeout


def test_non_finite_sample_idles_and_is_counted(ros: tuple[object, object],
                                               tmp_path: Path) -> None:
    """A NaN sample sends the derailleur to idle on receipt (0 ms in the controller).

    The controller reports 'non-finite input' on /diagnostics at the moment it decides, with
    the count; the idle gear must be back here within 20 ms plus DELIVERY_S, 50 ms in all.
    """
    context, executor = ros
    stim = StimulusPlant(context, executor)
    with NodeProcess(node_command('mode_controller', params_file=RIG_YAML),
                     log_path=tmp_path / 'controller.log') as proc:
        _feed_until_brake(stim)
        stim.diags.clear()
        sent = time.monotonic()
        stim.sample(spring=math.nan)
        assert spin_until(executor, lambda: stim.gears[-1][1] == 1, 5.0), proc.log()
        assert stim.gears[-1][0] - sent <= 0.020 + DELIVERY_S
        assert spin_until(executor, lambda: any(d['reason'] == 'non-finite input'
                                                for _, d in stim.diags), 5.0)
        diag = next(d for _, d in stim.diags if d['reason'] == 'non-finite input')
        assert int(diag['non_finite']) == 1
        # Valid samples afterwards are used again; the bad one did not kill the node.
        _feed_until_brake(stim)
        assert proc.alive()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_clean_shutdown(sig: signal.Signals, tmp_path: Path) -> None:
    """A running node stops cleanly on SIGINT and SIGTERM: exit 0, no traceback.

    Running means its node has logged (rclpy's signal handlers are in place from rclpy.init,
    before the node exists), not a fixed time after the start: with a busy loop on each CPU
    the imports alone took over 1.5 s, and a SIGTERM then met Python's default action.
    """
    for exe in ('plant_emulator', 'mode_controller'):
        proc = NodeProcess(node_command(exe, params_file=RIG_YAML),
                           log_path=tmp_path / f'{exe}.log')
        end = time.monotonic() + 30.0
        while time.monotonic() < end and f'[{exe}]' not in proc.log() and proc.alive():
            time.sleep(0.05)
        time.sleep(0.5)
        assert proc.alive() and f'[{exe}]' in proc.log(), proc.log()
        assert proc.close(sig) == 0, proc.log()
        assert 'Traceback' not in proc.log()


def test_demo_cli_refuses_bad_arguments() -> None:
    done = subprocess.run([sys.executable, '-m', 'rbla_ros.apps.rig_demo', '--springs', 'x'],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and 'rig_demo' in done.stderr


def test_follow_timing_steps_on_an_external_clock(ros: tuple[object, object],
                                                  tmp_path: Path) -> None:
    """timing: follow with use_sim_time: the plant steps only as /clock advances.

    The test publishes /clock from t = 1 s in 10 ms increments up to t = 2 s; joint_states
    stamps must then lie on the 1 ms grid (the plant's step times) and stop within a step of
    the last clock value, however long the wall time was.
    """
    from rbla_ros.apps.monitor import RigMonitor

    context, executor = ros
    stim = StimulusPlant(context, executor, sim_time=True)
    monitor = RigMonitor('follow_monitor', context=context)
    executor.add_node(monitor)  # type: ignore[attr-defined]
    argv = node_command('plant_emulator', params_file=RIG_YAML, scratch_dir=tmp_path,
                        overrides={'timing': 'follow', 'use_sim_time': True})
    with NodeProcess(argv, log_path=tmp_path / 'plant.log') as plant:
        deadline = time.monotonic() + 30
        stim.sim_ns = 1_000_000_000 - 10_000_000
        while not monitor.rows:
            assert time.monotonic() < deadline, plant.log()
            stim.tick_clock(10_000_000)
            stim.spin(0.05)
        monitor.reset()
        for _ in range(100):
            stim.tick_clock(10_000_000)
            stim.spin(0.02)
        stim.spin(0.5)
        last_clock = stim.sim_ns * 1e-9
    stamps = np.array([r[0] for r in monitor.rows])
    assert stamps.size > 50
    assert np.all(np.diff(stamps) > 0)
    assert stamps[-1] <= last_clock + 1e-9
    assert stamps[-1] >= last_clock - 0.011


def test_wall_plant_waits_for_start_subscribers(ros: tuple[object, object],
                                                tmp_path: Path) -> None:
    """wait_for_controller with start_subscribers 2: a controller alone does not start the
    plant; it says why on /diagnostics, and starts once a second joint_states reader is there,
    whose first sample is then the plant's first step."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from rbla_ros.nodes.common import STATE_QOS

    context, executor = ros
    node = Node('hold_watch', context=context)
    executor.add_node(node)  # type: ignore[attr-defined]
    messages = status_messages(node)
    overrides = {'wait_for_controller': True, 'start_subscribers': 2,
                 'diagnostics_period_s': 0.2}
    # A topic of its own: readers that earlier tests left in the graph must not count.
    ns = ['-r', 'joint_states:=/hold_test/joint_states']
    with NodeProcess(node_command('mode_controller', params_file=RIG_YAML) + ns,
                     log_path=tmp_path / 'controller.log'), \
            NodeProcess(node_command('plant_emulator', params_file=RIG_YAML,
                                     overrides=overrides, scratch_dir=tmp_path) + ns,
                        log_path=tmp_path / 'plant.log') as plant:
        assert spin_until(executor, lambda: any(
            'waiting for 2 joint_states readers (1 matched)' in m for m in messages), 20), \
            plant.log()
        stamps: list[int] = []
        node.create_subscription(JointState, '/hold_test/joint_states', lambda m: stamps.append(
            m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec), STATE_QOS)
        assert spin_until(executor, lambda: len(stamps) > 100, 20), plant.log()
    assert 'starting: 2 joint_states readers matched' in plant.log()
    # Every sensor period from the first: rig.yaml's publish_rate_hz is 200 Hz, 5 ms apart.
    assert np.all(np.diff(stamps[:100]) == 5_000_000)
