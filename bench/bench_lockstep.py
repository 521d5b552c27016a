"""Lock-step full-UDDS run (1369 s of cycle): wall time and real-time factor; the core ceiling.

Run: .venv/bin/python bench/bench_lockstep.py

1. The core alone, in this process: VehicleModel + ModePolicy stepped at 1 kHz with a decision
   every control period, exactly as the two nodes do (the ceiling).
2. The ROS graph: plant_emulator (timing: lockstep) and mode_controller (use_sim_time) as two
   processes over DDS on config/sedan.yaml, for control periods of 0.1 s (the default), 0.05 s
   and 0.25 s.  Also the peak RSS (VmHWM) of each node.  Target: >= 250x at the default.
3. The baseline, in the same run: a bare rclpy ping-pong between two processes, one round trip
   per control period of 0.1 s (a JointState out, a Header back, nothing else): the pinging
   process on the EventsExecutor (as the lock-step plant), bench/echo_node.py answering on the
   EventsExecutor (as mode_controller) and, for comparison, on the default executor.  Target:
   the graph at >= 70% of the EventsExecutor pair.
"""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys
import tempfile
import threading
import time

from common import ROOT, rss_kib

from rbla_ros.control.policy import ModePolicy, PolicyInput
from rbla_ros.model.vehicle import VehicleModel
from rbla_ros.params.specs import (
    build_policy,
    build_vehicle,
    controller_specs,
    load_params_file,
    plant_specs,
)

SEDAN = str(ROOT / 'config' / 'sedan.yaml')


def core(control_period_s: float) -> tuple[float, int, float]:
    plant_values = load_params_file(SEDAN, 'plant_emulator', plant_specs('sedan'))
    ctl_values = load_params_file(SEDAN, 'mode_controller', controller_specs('sedan'))
    ctl_values['control_period_s'] = control_period_s
    model = VehicleModel(build_vehicle(plant_values))
    reach = build_vehicle(ctl_values, with_cycle=False)
    policy = ModePolicy(build_policy(ctl_values))
    trans = model.config.transmission
    per = int(round(control_period_s * 1000))
    t0 = time.perf_counter()
    steps = 0
    while not model.finished:
        stamp = model.steps * 1_000_000
        theta = model.spring_angle_rad
        decision = policy.decide(PolicyInput(
            now_ns=stamp, demand=model.demand, spring_angle_rad=theta,
            axle_speed_rad_s=model.axle_speed_rad_s, sample_time_ns=stamp,
            spring_brake_accel=reach.spring_acceleration(trans.brake_gear, theta),
            spring_launch_accel=reach.spring_acceleration(trans.launch_gear, theta)))
        model.request_gear(trans.gear_for(decision.mode))
        for _ in range(per):
            if model.finished:
                break
            model.step(1e-3)
            steps += 1
    wall = time.perf_counter() - t0
    return wall, steps, model.spring_delivered_j


def graph(control_period_s: float, out: Path) -> tuple[float, float, dict[str, int]]:
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor

    from rbla_ros.apps.monitor import RigMonitor
    from rbla_ros.apps.sedan_demo import run_sedan

    context = Context()
    rclpy.init(context=context)
    executor = EventsExecutor(context=context)
    monitor = RigMonitor('bench_monitor', context=context)
    executor.add_node(monitor)
    peaks: dict[str, int] = {}
    stop = threading.Event()

    def poll() -> None:  # VmHWM of both nodes while they run, from /proc
        while not stop.is_set():
            for line in Path('/proc').glob('[0-9]*/cmdline'):
                try:
                    cmd = line.read_bytes().replace(b'\0', b' ').decode()
                except OSError:
                    continue
                for name in ('plant_emulator', 'mode_controller'):
                    if f'rbla_ros.nodes.{name}' in cmd and str(out) in cmd:
                        peaks[name] = max(peaks.get(name, 0), rss_kib(int(line.parent.name))[1])
            time.sleep(0.5)

    poller = threading.Thread(target=poll, daemon=True)
    poller.start()
    try:
        run = run_sedan(params_file=SEDAN, out_dir=out, context=context, monitor=monitor,
                        executor=executor, overrides={'control_period_s': control_period_s})
    finally:
        stop.set()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
    return run.wall_s, run.energy['spring_delivered_j'], peaks


PING = """
import time, rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from rbla_ros.nodes.common import prepare_environment, STATE_QOS
prepare_environment()
rclpy.init()
node = Node('ping')
pub = node.create_publisher(JointState, 'joint_states', STATE_QOS)
msg = JointState(name=['axle', 'spring', 'handle'], position=[0.0] * 3, velocity=[0.0] * 3,
                 effort=[0.0] * 3)
left = [STEPS]
def on_ack(ack):
    left[0] -= 1
    if left[0] > 0:
        pub.publish(msg)
node.create_subscription(Header, 'rbla/step_ack', on_ack, STATE_QOS)
executor = EventsExecutor()
executor.add_node(node)
while pub.get_subscription_count() == 0 or node.count_publishers('rbla/step_ack') == 0:
    executor.spin_once(timeout_sec=0.05)
time.sleep(0.5)
t0 = time.perf_counter()
pub.publish(msg)
while left[0] > 0:
    executor.spin_once(timeout_sec=1.0)
print(time.perf_counter() - t0)
"""


def pingpong(events: bool, steps: int) -> float:
    """The bare round trip's wall time for ``steps`` round trips [s]."""
    echo = subprocess.Popen([sys.executable, str(ROOT / 'bench' / 'echo_node.py')]
                            + (['--events'] if events else []),
                            stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        done = subprocess.run([sys.executable, '-c', PING.replace('STEPS', str(steps))],
                              capture_output=True, text=True, timeout=600, check=True)
    finally:
        echo.terminate()
        echo.wait(30)
    return float(done.stdout.strip().splitlines()[-1])


def main() -> None:
    print('full UDDS, 1369 s of cycle at 1 kHz model steps:')
    for period in (0.1, 0.05, 0.25):
        wall, steps, returned = core(period)
        print(f'  core only, decision every {period:g} s: {wall:6.2f} s wall, '
              f'{steps / wall:10,.0f} steps/s, {1369 / wall:6.1f}x real time, '
              f'E_L {returned / 1e3:.2f} kJ')
    steps = int(1369 / 0.1)
    for events in (True, False):
        wall = pingpong(events, steps)
        print(f'  baseline, bare rclpy ping-pong ({steps} round trips, echo on the '
              f'{"EventsExecutor" if events else "default executor"}): {wall:6.2f} s wall, '
              f'{1369 / wall:6.1f}x real time at 0.1 s a step', flush=True)
    for period in (0.1, 0.05, 0.25):
        out = Path(tempfile.mkdtemp(prefix=f'lockstep_{period}_'))
        wall, returned, peaks = graph(period, out)
        rss = ', '.join(f'{k} {v / 1024:.0f} MiB' for k, v in sorted(peaks.items()))
        print(f'  ROS lockstep, control period {period:g} s: {wall:6.2f} s wall, '
              f'{1369 / wall:6.1f}x real time, E_L {returned / 1e3:.2f} kJ; peak RSS {rss}',
              flush=True)


if __name__ == '__main__':
    main()
