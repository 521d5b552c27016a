"""Each plant fault, injected into a real lock-step plant, as a plain rclpy subscriber sees it.

The subscriber knows nothing of rbla_ros: it records joint_states (what the sensors report)
and rbla/truth (the model) and compares them sample by sample, stamp by stamp.  The controller
runs with its supervision off, so that nothing it does hides a fault.  The run is made twice:
the same seed must give the same noise, draw for draw.

The rig (§6, default profile): the handle spins up to 4 pi rad/s by 0.31 s and the controller
brakes from 1 s; the faults follow one another (``FAULTS``).
"""

from __future__ import annotations

from pathlib import Path

from conftest import RIG_YAML, spin_until
import numpy as np
import pytest

from rbla_ros.apps.processes import node_command, NodeProcess

FAULTS = """seed: 31
faults:
  - {kind: freeze, target: axle_speed, start_s: 0.1, duration_s: 0.15}
  - {kind: sign_flip, target: axle_speed, start_s: 0.4, duration_s: 0.2}
  - {kind: dropout, target: spring_angle, start_s: 1.5, duration_s: 0.5}
  - {kind: freeze, target: spring_angle, start_s: 3.0, duration_s: 0.5}
  - {kind: noise, target: spring_angle, start_s: 4.0, duration_s: 1.0, sigma: 0.05}
  - {kind: bias, target: axle_speed, start_s: 5.0, duration_s: 0.5, offset: 1.0}
  - {kind: quantize, target: spring_angle, start_s: 5.5, duration_s: 0.5, step: 0.1}
  - {kind: drag_rise, start_s: 6.0, duration_s: 0.5, torque_nm: 2.0}
  - {kind: handle_stop, start_s: 6.5, duration_s: 0.5}
  - {kind: slip, start_s: 8.0, duration_s: 0.2}
  - {kind: strap_break, start_s: 9.0}
"""


def observe(tmp_path: Path, ros: tuple[object, object], tag: str) -> dict[str, np.ndarray]:
    """One run; returns, per quantity, the arrays of truth and sensor on common stamps."""
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    # Keep every sample: a lock-step plant is paced by its controller alone, so a reader that
    # falls behind (this process, under load) must not lose what its history could not hold.
    keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                          reliability=ReliabilityPolicy.RELIABLE)

    context, executor = ros
    faults = tmp_path / 'faults.yaml'
    faults.write_text(FAULTS, encoding='utf-8')
    node = Node(f'observer_{tag}', context=context)  # type: ignore[arg-type]
    executor.add_node(node)  # type: ignore[attr-defined]
    seen: dict[str, dict[int, JointState]] = {'joint_states': {}, 'rbla/truth': {}}
    for topic, store in seen.items():
        node.create_subscription(JointState, topic, lambda m, s=store: s.__setitem__(
            m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, m), keep_all)
    folder = tmp_path / tag
    plant = NodeProcess(node_command('plant_emulator', params_file=RIG_YAML, overrides={
        'timing': 'lockstep', 'fault_file': str(faults), 'run_for_s': 10.0,
        'exit_when_finished': True, 'start_subscribers': 2}, scratch_dir=folder / 'plant'),
        log_path=folder / 'plant.log')
    controller = NodeProcess(node_command('mode_controller', params_file=RIG_YAML, overrides={
        'lockstep': True, 'supervision': False}, scratch_dir=folder / 'controller'),
        log_path=folder / 'controller.log')
    try:
        assert spin_until(executor, lambda: not plant.alive(), 90), plant.log()
        spin_until(executor, lambda: False, 0.3)
    finally:
        controller.close()
        plant.close()
        executor.remove_node(node)  # type: ignore[attr-defined]
        node.destroy_node()
    assert plant.returncode == 0, plant.log()
    stamps = sorted(set(seen['joint_states']) & set(seen['rbla/truth']))
    assert len(stamps) >= 990, len(stamps)  # 100 samples a second for 10 s, and t = 0
    js = [seen['joint_states'][s] for s in stamps]
    tr = [seen['rbla/truth'][s] for s in stamps]
    return {'t': np.array(stamps) * 1e-9,
            'speed': np.array([m.velocity[0] for m in js]),
            'speed_true': np.array([m.velocity[0] for m in tr]),
            'angle': np.array([m.position[1] for m in js]),
            'angle_true': np.array([m.position[1] for m in tr]),
            'spring_torque_true': np.array([m.effort[1] for m in tr]),
            'handle_true': np.array([m.effort[2] for m in tr]),
            'engaged_true': np.array([m.position[3] for m in tr])}


@pytest.fixture()
def runs(tmp_path: Path, ros: tuple[object, object]) -> tuple[dict[str, np.ndarray], ...]:
    return observe(tmp_path, ros, 'a'), observe(tmp_path, ros, 'b')


def test_each_plant_fault_is_seen_as_injected(runs: tuple[dict[str, np.ndarray], ...]) -> None:
    r, again = runs
    t = r['t']

    def win(lo: float, hi: float) -> np.ndarray:
        return (t >= lo - 1e-9) & (t < hi - 1e-9)

    healthy = ~(win(0.1, 0.25) | win(0.4, 0.6) | win(5.0, 5.5))
    assert np.array_equal(r['speed'][healthy], r['speed_true'][healthy])
    # Axle speed frozen during spin-up (40 rad/s^2): one value while the truth climbs 6 rad/s.
    w = win(0.1, 0.25)
    assert np.ptp(r['speed'][w]) == 0.0 and np.ptp(r['speed_true'][w]) > 4.0
    w = win(0.4, 0.6)
    assert np.array_equal(r['speed'][w], -r['speed_true'][w])  # sign flip
    w = win(5.0, 5.5)
    assert np.allclose(r['speed'][w] - r['speed_true'][w], 1.0)  # bias
    w = win(1.5, 2.0)
    assert np.isnan(r['angle'][w]).all() and np.isfinite(r['angle_true'][w]).all()  # dropout
    w = win(3.0, 3.5)
    assert np.ptp(r['angle'][w]) == 0.0 and np.ptp(r['angle_true'][w]) > 0.1  # freeze
    w = win(4.0, 5.0)
    residual = r['angle'][w] - r['angle_true'][w]
    # 100 draws of N(0, 0.05): the sample sd within 0.05 (1 +- 4 / sqrt(198)).
    assert abs(residual.mean()) < 4 * 0.05 / 10 and 0.036 < residual.std(ddof=1) < 0.064
    w = win(5.5, 6.0)
    q = r['angle'][w] / 0.1
    assert np.allclose(q, np.round(q)) and np.all(np.abs(r['angle'][w] - r['angle_true'][w])
                                                  <= 0.05 + 1e-12)
    # A model fault acts from the step that starts at its time, so the sample stamped 6.0 s is
    # the last without it.  Drag: at constant speed the operator's torque jumps by the 2 N·m.
    i = int(np.searchsorted(t, 6.0 - 1e-9))
    assert t[i] == pytest.approx(6.0)
    assert r['handle_true'][i + 1] - r['handle_true'][i] == pytest.approx(2.0, abs=0.05)
    assert (r['speed_true'][win(6.51, 7.0)] == 0.0).all()  # the handle stopped dead
    i = int(np.searchsorted(t, 8.0 - 1e-9))
    assert r['engaged_true'][i + 1] != r['engaged_true'][i]  # the chain slipped at 8 s
    after = win(9.01, 11.0)
    assert (r['spring_torque_true'][after] == 0.0).all()  # the strap snapped at 9 s
    assert (r['angle_true'][after] > 0.5).all()
    # The same seed, the same fault sequence: the second run's sensors are the first's.
    assert np.array_equal(r['t'], again['t'])
    assert np.array_equal(np.nan_to_num(r['angle'], nan=-1.0),
                          np.nan_to_num(again['angle'], nan=-1.0))
