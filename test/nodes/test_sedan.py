"""The sedan on the UDDS as two processes in lockstep: determinism, energy, faults, refusals."""

from __future__ import annotations

import csv
from pathlib import Path
import pickle
import signal
import subprocess
import time

from conftest import Background, ROOT, spin_until, status_messages
import numpy as np
import pytest
from sedan_runs import prefix_cycle, PREFIX_S  # test/nodes is on sys.path, as conftest's dir

from rbla_ros.apps.processes import node_command, NodeProcess

SEDAN_YAML = str(ROOT / 'config' / 'sedan.yaml')
UDDS = ROOT / 'rbla_ros' / 'data' / 'udds.csv'
THETA_MAX = 18.8


def udds_mps() -> list[float]:
    rows = [r for r in UDDS.read_text().splitlines() if r and not r.startswith('#')]
    return [float(r['speed_mph']) * 0.44704 for r in csv.DictReader(rows)]


SEDAN_RUNS = ROOT / 'test' / 'nodes' / 'sedan_runs.py'
# A lock-step run: it starts with the session, beside the core tests (conftest).
Background.add('sedan', 'two_runs', [str(SEDAN_RUNS), '{out}'], 70)


@pytest.fixture(scope='module')
def two_runs(tmp_path_factory: pytest.TempPathFactory) -> list[object]:
    """sedan_runs.py's two runs: the whole cycle, then its first PREFIX_S."""
    code, output, out = Background.result('sedan', tmp_path_factory.mktemp('sedan'))
    assert code == 0, output[-4000:]
    runs: list[object] = pickle.loads(out.read_bytes())
    return runs


def test_two_lockstep_runs_are_identical(two_runs: list[object]) -> None:
    """The whole cycle and a run of its first 400 s: the same mode and the bit-identical
    spring angle at every stamp both hold.

    The spring angle integrates every 1 ms step, so any difference in when a gear was engaged
    would change it from then on: that is the strict check.  The monitor is a bystander outside
    the loop (the plant waits for the controller, not for it), and under a loaded test run it
    was seen to miss up to a fifth of the states when it fell more than a queue behind.  So the
    runs are compared on the stamps both recordings hold, at least half of the prefix's 4,001
    states (one per 0.1 s, and t = 0).
    """
    a, b = two_runs
    ra, rb = a.recording, b.recording
    assert 0.9 * PREFIX_S < float(rb.t_s[-1]) <= PREFIX_S  # the second run was the prefix
    common, ia, ib = np.intersect1d(ra.t_s, rb.t_s, return_indices=True)
    assert common.size >= 0.5 * (10 * PREFIX_S + 1)
    assert np.array_equal(ra.modes()[ia], rb.modes()[ib])
    assert np.array_equal(ra.spring_angle[ia], rb.spring_angle[ib])
    changes = int(np.count_nonzero(np.diff(ra.modes())))
    assert changes > 50  # the spring really worked over the cycle


def test_cycle_energy_is_eq19(two_runs: list[object]) -> None:
    """E = 1/2 m sum over rising seconds of (v_i^2 - v_i-1^2), from the CSV, m = 1150 kg.

    The plant's 1 ms steps fall on the cycle's 1 s samples, and within a second the speed is
    linear, so the steps' 1/2 m (v1^2 - v0^2) telescope to the same sum: equal up to rounding
    (1e-9 relative).
    """
    v = udds_mps()
    e19 = 0.5 * 1150.0 * sum(v[i] ** 2 - v[i - 1] ** 2 for i in range(1, len(v))
                             if v[i] > v[i - 1])
    assert two_runs[0].energy['cycle_positive_ke_j'] == pytest.approx(e19, rel=1e-9)


def test_spring_energy_is_conserved(two_runs: list[object]) -> None:
    """Absorbed = delivered + stored; stored = 1/2 k theta^2, k from Eq. (16).

    Each step's work on the spring is 1/2 k (theta1^2 - theta0^2), so absorbed - delivered
    telescopes to 1/2 k theta^2 from 0: equal up to rounding (1e-9 relative).

    k = d^4 E / (64 D N) = 0.0174^4 * 196.5e9 / (64 * 0.202 * 53) = 26.288 N·m/rad.
    """
    e = two_runs[0].energy
    assert e['spring_absorbed_j'] > 50e3 and e['spring_delivered_j'] > 50e3
    assert e['spring_absorbed_j'] == pytest.approx(
        e['spring_delivered_j'] + e['spring_stored_j'], rel=1e-9)
    k = 0.0174 ** 4 * 196.5e9 / (64 * 0.202 * 53)
    theta = two_runs[0].recording.spring_angle[-1]
    assert e['spring_stored_j'] == pytest.approx(0.5 * k * theta ** 2, rel=1e-6)


def test_the_ros_run_and_the_cycle_evaluation_agree(two_runs: list[object]) -> None:
    """``rbla_design cycle`` (§5's finite steps, the paper's rule) at the ROS run's control step,
    0.1 s (the trace resampled linearly, as the plant follows it), against the lock-step run of
    the two nodes (1 kHz plant, demand matching, the controller's margins): E within 1% and the
    spring energy returned within 1%.

    They differ in what they model, which is the residual: the ROS plant integrates Eq. (7) at
    1 kHz and its controller stops short of theta_smax by its look-ahead and margin, while §5
    jumps to the end of each step.
    """
    from rbla_ros.evaluation.epa import evaluate, TABLE1
    from rbla_ros.model.cycle import DriveCycle, load_cycle

    trace = load_cycle()
    t = np.arange(trace.t_s[0], trace.t_s[-1] + 1e-9, 0.1)
    offline = evaluate(TABLE1, DriveCycle(t, np.interp(t, trace.t_s, trace.v_m_s)))
    e = two_runs[0].energy
    assert offline.e_j == pytest.approx(e['cycle_positive_ke_j'], rel=0.01)
    assert offline.spring_released_j == pytest.approx(e['spring_delivered_j'], rel=0.01)


def test_spring_never_passes_theta_max(two_runs: list[object]) -> None:
    assert float(np.max(two_runs[0].recording.spring_angle)) <= THETA_MAX


def test_controller_restart_mid_cycle_is_safe(ros: tuple[object, object],
                                             tmp_path: Path) -> None:
    """Kill the controller mid-cycle, start a new one: the plant waits and re-sends, the new
    controller resumes from the spring's state, and the spring never passes theta_smax."""
    from rbla_ros.apps.monitor import RigMonitor

    context, executor = ros
    monitor = RigMonitor('restart_monitor', context=context)
    executor.add_node(monitor)  # type: ignore[attr-defined]
    cycle = prefix_cycle(tmp_path / 'udds_300.csv', 300)
    overrides = {'cycle_file': str(cycle), 'start_subscribers': 2}
    ctl_args = dict(params_file=SEDAN_YAML, overrides={'use_sim_time': True},
                    scratch_dir=tmp_path / 'c')
    plant = NodeProcess(node_command('plant_emulator', params_file=SEDAN_YAML,
                                     overrides=overrides, scratch_dir=tmp_path / 'p'),
                        log_path=tmp_path / 'plant.log')
    first = NodeProcess(node_command('mode_controller', **ctl_args),  # type: ignore[arg-type]
                        log_path=tmp_path / 'controller1.log')
    try:
        assert spin_until(executor, lambda: (monitor.last_stamp_s or 0) > 100.0, 60), plant.log()
        first.close(signal.SIGKILL)
        killed_at = monitor.last_stamp_s
        time.sleep(2.5)
        executor.spin_once(timeout_sec=0.1)  # type: ignore[attr-defined]
        assert monitor.last_stamp_s is not None and monitor.last_stamp_s - killed_at < 0.5
        with NodeProcess(node_command('mode_controller', **ctl_args),  # type: ignore[arg-type]
                         log_path=tmp_path / 'controller2.log'):
            assert spin_until(executor, lambda: (monitor.last_stamp_s or 0) >= 300.0, 60), \
                plant.log()
        assert plant.alive()
    finally:
        plant.close()
        first.close()
    assert 'sending it again' in plant.log()
    rec = monitor.recording()
    assert float(np.max(rec.spring_angle)) <= THETA_MAX
    after = rec.t_s > killed_at + 0.2
    assert np.any(rec.modes()[after] != 0)  # the new controller really drove the RBLA


def test_lockstep_handshake_and_lost_answers(ros: tuple[object, object],
                                            tmp_path: Path) -> None:
    """The test process plays the plant against a real lockstep controller.

    The controller must announce itself before anything is sent, and answer a re-sent state
    again with the same gear (an answer sent while DDS is still matching the controller's
    writer can be lost, and a controller that dropped re-sends would deadlock the run).  Each
    state is paired with the demand stamped like it (rbla/step_demand), so a lost half costs
    its own step only: the demand of the step at 50 ms arrives without its state, that step is
    never answered, and the next state is decided on its own demand: with a spring at 0 rad, a
    vehicle at 10 m/s and a braking demand of -1 m/s^2 the policy charges, whatever the state
    before.
    """
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header

    from rbla_ros.graph import READY, STEP_DEMAND
    from rbla_ros.nodes.common import STATE_QOS, step_demand

    context, executor = ros
    node = Node('fake_plant', context=context)
    executor.add_node(node)  # type: ignore[attr-defined]
    acks: list[tuple[int, str]] = []
    node.create_subscription(Header, 'rbla/step_ack', lambda m: acks.append(
        (m.stamp.sec * 1_000_000_000 + m.stamp.nanosec, m.frame_id)), STATE_QOS)
    js_pub = node.create_publisher(JointState, 'joint_states', STATE_QOS)
    demand_pub = node.create_publisher(JointState, STEP_DEMAND, STATE_QOS)
    wheel_radius = 0.31

    def send(stamp_ns: int, speed_mps: float, demand: float) -> None:
        demand_pub.publish(step_demand(stamp_ns, demand))
        msg = JointState(name=['axle', 'spring'], position=[0.0, 0.0],
                         velocity=[speed_mps / wheel_radius, 0.0], effort=[0.0, 0.0])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        js_pub.publish(msg)

    with NodeProcess(node_command('mode_controller', params_file=SEDAN_YAML,
                                  scratch_dir=tmp_path),
                     log_path=tmp_path / 'controller.log') as controller:
        assert spin_until(executor, lambda: any(f == READY for _, f in acks), 20), \
            controller.log()
        assert spin_until(executor, lambda: js_pub.get_subscription_count() > 0
                          and demand_pub.get_subscription_count() > 0, 5)
        acks.clear()

        def answers(stamp: int) -> list[tuple[int, str]]:
            # The controller re-announces READY (stamped with its last answer, 0 here) in every
            # period without a sample, so a READY can arrive between the answers: not one.
            return [a for a in acks if a[0] == stamp and a[1] != READY]

        send(0, 0.0, 0.0)
        assert spin_until(executor, lambda: bool(answers(0)), 5), controller.log()
        first = answers(0)
        send(0, 0.0, 0.0)  # as if that answer had been lost: same stamp again
        assert spin_until(executor, lambda: len(answers(0)) >= 2, 5)
        assert answers(0)[1] == first[0]
        demand_pub.publish(step_demand(50_000_000, 1.0))  # its state is lost
        send(100_000_000, 10.0, -1.0)
        assert spin_until(executor, lambda: any(s == 100_000_000 for s, _ in acks), 5)
    assert not [s for s, _ in acks if s == 50_000_000]
    brake_gear = '2'  # sedan.yaml sprocket_ratios: [launch, idle, brake] = indices 0, 1, 2
    assert [f for s, f in acks if s == 100_000_000] == [brake_gear], controller.log()


def test_plant_keeps_running_without_controller(ros: tuple[object, object],
                                              tmp_path: Path) -> None:
    """Rig in wall time: the controller leaves; joint_states go on and /diagnostics says so."""
    from rbla_ros.apps.monitor import RigMonitor

    context, executor = ros
    monitor = RigMonitor('leave_monitor', context=context)
    executor.add_node(monitor)  # type: ignore[attr-defined]
    messages = status_messages(monitor)
    rig = str(ROOT / 'config' / 'rig.yaml')
    with NodeProcess(node_command('plant_emulator', params_file=rig),
                     log_path=tmp_path / 'plant.log') as plant:
        controller = NodeProcess(node_command('mode_controller', params_file=rig),
                                 log_path=tmp_path / 'controller.log')
        assert spin_until(executor, lambda: len(monitor.rows) > 500, 30), plant.log()
        controller.close(signal.SIGTERM)
        before = len(monitor.rows)
        assert spin_until(executor, lambda: any('no controller' in m for m in messages), 10)
        assert spin_until(executor, lambda: len(monitor.rows) > before + 1000, 10)
        assert plant.alive()


@pytest.mark.parametrize(('executable', 'overrides', 'name'), [
    ('plant_emulator', {'sprocket_ratios': [2.3, 2.23, 3.35]}, 'launch_gear'),
    ('plant_emulator', {'spring_coil_diameter_m': 0.25}, 'spring_coil_diameter_m'),
    ('plant_emulator', {'spring_coil_diameter_m': 0.06}, 'spring_coil_diameter_m'),
    ('plant_emulator', {'spring_angle_limit_rad': 30.0}, 'spring_angle_limit_rad'),
    ('plant_emulator', {'control_period_s': 0.0105}, 'control_period_s'),
    ('plant_emulator', {'cycle_file': '/nonexistent.csv'}, 'cycle_file'),
    ('mode_controller', {'spring_angle_max_rad': 20.0}, 'spring_angle_max_rad'),
])
def test_bad_sedan_parameters_are_refused(executable: str, overrides: dict[str, object],
                                          name: str, tmp_path: Path) -> None:
    argv = node_command(executable, params_file=SEDAN_YAML, overrides=overrides,
                        scratch_dir=tmp_path)
    done = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    assert f'invalid parameter {name}' in done.stdout + done.stderr


@pytest.mark.parametrize(('name', 'value'), [('model', 'truck'), ('timing', 'fast')])
def test_unknown_choices_are_refused(name: str, value: str, tmp_path: Path) -> None:
    argv = node_command('plant_emulator', overrides={name: value}, scratch_dir=tmp_path)
    done = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and f'invalid parameter {name}' in done.stderr, done.stderr
