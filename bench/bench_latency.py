"""Closed-loop latency: a plant state out, the controller's gear back, at 1 kHz.

Run: .venv/bin/python bench/bench_latency.py [seconds]

This process plays the plant: it publishes the stamped demand and joint_states (sedan-like
values) at 1 kHz
and times each ``rbla/step_ack`` that comes back, which is the controller's gear for that state
(mode_controller with lockstep:=true answers every sample).  The baseline, run the same way in
the same invocation, is ``bench/echo_node.py``: a bare node that answers each joint_states with
its stamp.  Both peers are separate processes over Fast DDS on loopback, once on each DDS set-up
(rmw's shared memory under LOCALHOST, and the project's UDPv4 profile), so that UDP's cost is a
ratio of the same run.
"""

from __future__ import annotations

import array
import os
from pathlib import Path
import sys
import tempfile
import time

from common import dds_setup, DDS_SETUPS, hog, ROOT  # sets the environment too
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from rbla_ros.apps.processes import node_command, NodeProcess
from rbla_ros.graph import STEP_DEMAND
from rbla_ros.nodes.common import STATE_QOS, step_demand


def measure(peer: list[str], seconds: float, log: Path) -> tuple[np.ndarray, int]:
    context = Context()
    rclpy.init(context=context)
    node = Node('latency_driver', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    sent: dict[int, int] = {}
    rtt: list[int] = []

    def on_ack(msg: Header) -> None:
        stamp = msg.stamp.sec * 1_000_000_000 + msg.stamp.nanosec
        t = sent.pop(stamp, None)
        if t is not None:
            rtt.append(time.perf_counter_ns() - t)

    node.create_subscription(Header, 'rbla/step_ack', on_ack, STATE_QOS)
    js_pub = node.create_publisher(JointState, 'joint_states', STATE_QOS)
    demand_pub = node.create_publisher(JointState, STEP_DEMAND, STATE_QOS)
    js = JointState()
    js.name = ['axle', 'spring']
    js.position = array.array('d', [0.0, 5.0])
    js.velocity = array.array('d', [30.0, 0.0])
    js.effort = array.array('d', [0.0, 0.0])
    proc = NodeProcess(peer, log_path=log)
    try:
        deadline = time.monotonic() + 30
        while node.count_subscribers('joint_states') == 0 or \
                node.count_publishers('rbla/step_ack') == 0:
            executor.spin_once(timeout_sec=0.05)
            assert time.monotonic() < deadline, proc.log()
        time.sleep(1.0)
        n = int(seconds * 1000)
        period = 1_000_000
        next_ns = time.perf_counter_ns()
        for i in range(n):
            stamp = (i + 1) * period
            js.header.stamp.sec, js.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            demand_pub.publish(step_demand(stamp, -1.0))
            sent[stamp] = time.perf_counter_ns()
            js_pub.publish(js)
            next_ns += period
            while True:
                left = next_ns - time.perf_counter_ns()
                if left <= 0:
                    break
                executor.spin_once(timeout_sec=left * 1e-9)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        lost = len(sent)
    finally:
        proc.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return np.asarray(rtt, dtype=np.float64) * 1e-3, lost


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 20.0
    out = Path(tempfile.mkdtemp())
    controller = node_command('mode_controller', params_file=str(ROOT / 'config/sedan.yaml'),
                              overrides={'lockstep': True}, scratch_dir=out)
    echo = [sys.executable, str(ROOT / 'bench' / 'echo_node.py')]
    for load in ('idle', 'a busy loop on every CPU'):
        burners = [hog(cpu) for cpu in sorted(os.sched_getaffinity(0))] if load != 'idle' else []
        try:
            results = {}
            for setup in DDS_SETUPS:
                with dds_setup(setup):
                    for name, argv in (('echo baseline', echo), ('mode_controller', controller)):
                        log = out / f'{setup.split()[0]}_{name.replace(" ", "_")}.log'
                        rtt, lost = measure(argv, seconds, log)
                        results[setup, name] = rtt
                        p50, p99 = np.percentile(rtt, [50, 99])
                        print(f'[{load}, {setup}] {name:16s}: {rtt.size} answers, {lost} '
                              f'unanswered, round trip p50 {p50:7.1f} us, p99 {p99:7.1f} us, '
                              f'max {rtt.max():8.1f} us', flush=True)
                ratio = np.percentile(results[setup, 'mode_controller'], 99) / np.percentile(
                    results[setup, 'echo baseline'], 99)
                print(f'[{load}, {setup}] controller p99 / echo p99 = {ratio:.2f}  (target: p99 '
                      '<= 1000 us and <= 1.5x)', flush=True)
            for name in ('echo baseline', 'mode_controller'):
                udp, shm = (np.percentile(results[s, name], [50, 99]) for s in
                            ('UDPv4 profile', 'shared memory'))
                print(f'[{load}] {name}: UDPv4 profile / shared memory = {udp[0] / shm[0]:.2f} '
                      f'at p50, {udp[1] / shm[1]:.2f} at p99 (the cost of UDP)', flush=True)
        finally:
            for burner in burners:
                burner.kill()
                burner.wait()

if __name__ == '__main__':
    main()
