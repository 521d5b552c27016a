"""can_bridge throughput and latency against a bare python-can loop, in one run.

    python bench/bench_can.py [SECONDS_PER_RATE]

Run as root (or with CAP_SYS_ADMIN): the udp_multicast part re-runs this script inside a
network namespace of its own (ROS-ON-PIP.md), where it is the only traffic.

For each bus (``virtual``: python-can's in-process bus, the bridge node in this process;
``udp_multicast``: the bridge as its own process, as on a rig PC) and each direction:

* **frames -> topic** (``side: controller``): this process sends rig-state samples (four
  frames each, RigStateA..D) at a set frame rate; the bridge checks and decodes them and
  publishes joint_states; this process counts the samples that arrive.
* **topic -> frames** (``side: rig``): this process publishes joint_states at a set rate; the
  bridge encodes each into four frames; a plain python-can receiver counts them.

The baseline is a bare python-can loop over the same bus at the same rate: the same frames,
prepacked, sent and received, with no ROS and no cantools.  Reported per rate: sent, received,
loss, and CPU per frame (of the bridge process; for the in-process virtual bus, of this whole
process, baseline alongside).  Then latency at the rig's 1 kHz sample rate (4,000 frames/s):
topic -> last frame on the bus, and last frame sent -> topic, p50 / p99, with the bare loop's
send -> receive latency as the baseline.

Target: 7,407 frames/s (1 Mbit/s classical CAN, 8-byte frames, worst-case stuffing) with 0 loss
in each direction; latency p99 <= 500 us.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import threading
import time

from common import ROOT

RATES = (2000, 4000, 7407, 10000, 15000)  # frames/s
GROUP = '239.74.163.9'
FRAMES_PER_SAMPLE = 4


def cpu_s(pid: int) -> float:
    """utime + stime of ``pid`` [s]."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))] if ordered else float('nan')


def paced(rate_hz: float, seconds: float, action: object) -> int:
    """Call ``action(i)`` at ``rate_hz`` for ``seconds`` (catching up in bursts); the count."""
    start = time.perf_counter()
    total = int(rate_hz * seconds)
    i = 0
    while i < total:
        due = int((time.perf_counter() - start) * rate_hz) + 1
        while i < min(due, total):
            action(i)  # type: ignore[operator]
            i += 1
        time.sleep(0.0002)
    return i


def latency_figures(start: dict[int, float], end: dict[int, float]) -> dict[str, float]:
    """p50 / p99 of end - start [us] over the sample indices in both, and how many those are."""
    delays = [1e6 * (end[i] - start[i]) for i in end if i in start]
    return {'p50_us': percentile(delays, 0.5), 'p99_us': percentile(delays, 0.99),
            'matched': len(delays)}


def paced_window(rate_hz: float, seconds: float, action: object,
                 pid: int) -> tuple[int, float, float]:
    """``paced()``, then 0.5 s for the last to arrive: (count, CPU s of ``pid``, wall s)."""
    cpu0, t0 = cpu_s(pid), time.perf_counter()
    sent = paced(rate_hz, seconds, action)
    time.sleep(0.5)
    return sent, cpu_s(pid) - cpu0, time.perf_counter() - t0


class Bench:
    """One bus kind: builds the bridge (in this process or as a process) and the probes."""

    def __init__(self, kind: str) -> None:
        import rclpy
        from rclpy.context import Context

        from rbla_ros.can.codec import CanCodec
        from rbla_ros.nodes.common import prepare_environment

        prepare_environment()  # the venv's ament index, for the installed DBC
        self.kind = kind
        self.bus_args = ({'interface': 'virtual', 'channel': 'bench_can'} if kind == 'virtual'
                         else {'interface': 'udp_multicast', 'channel': GROUP})
        self.codec = CanCodec(ROOT / 'config' / 'rbla_rig.dbc')
        self.context = Context()
        rclpy.init(context=self.context)
        self.scratch = Path(tempfile.mkdtemp())

    def samples(self, n: int) -> list[list[tuple[int, bytes]]]:
        """``n`` valid rig-state samples, prepacked: counter i mod 16, sample time i ms, and
        the axle angle i mrad, by which the receiver tells which sample it got."""
        from rbla_ros.can.codec import encode_state, RigState

        out = []
        for i in range(n):
            state = RigState(1.0 + (i % 100) / 100, 1.0, 0.1, 0.001 * i, 3.0, 0.1, 0.0, 0.0,
                             (i * 1000) % (1 << 32))
            out.append([(f.frame_id, f.data) for f in encode_state(self.codec, state, i % 16)])
        return out

    # -- the bridge ---------------------------------------------------------------------------

    def start_bridge(self, side: str) -> tuple[object, int, object]:
        """(handle, pid for CPU, stop function)."""
        overrides = {'side': side, 'rx_timeout_s': 1.0, 'counter_tolerance': 1,
                     **self.bus_args}
        if self.kind == 'virtual':
            from rclpy.executors import SingleThreadedExecutor
            from rclpy.parameter import Parameter

            from rbla_ros.nodes.can_bridge import CanBridge

            node = CanBridge(context=self.context, name=f'bench_bridge_{side}',
                             parameter_overrides=[Parameter(k, value=v)
                                                  for k, v in overrides.items()])
            executor = SingleThreadedExecutor(context=self.context)
            executor.add_node(node)
            stop = threading.Event()

            def spin() -> None:
                while not stop.is_set():
                    executor.spin_once(timeout_sec=0.05)

            thread = threading.Thread(target=spin, daemon=True)
            thread.start()

            def close() -> None:
                stop.set()
                thread.join()
                executor.remove_node(node)
                node.destroy_node()

            return node, os.getpid(), close
        from rbla_ros.apps.processes import node_command, NodeProcess

        proc = NodeProcess(node_command('can_bridge', overrides=overrides,
                                        scratch_dir=self.scratch / side),
                           log_path=self.scratch / f'bridge_{side}.log')
        return proc, proc.process.pid, proc.close

    # -- frames -> topic ----------------------------------------------------------------------

    def frames_to_topic(self, fps: float, seconds: float, *, latency: bool = False,
                        bare: bool = False) -> dict[str, float]:
        import can
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from sensor_msgs.msg import JointState

        from rbla_ros.nodes.common import STATE_QOS

        rate = fps / FRAMES_PER_SAMPLE
        samples = self.samples(int(rate * seconds) + 1)
        tx = can.Bus(**self.bus_args)
        sent_at: dict[int, float] = {}
        got: dict[int, float] = {}  # sample index -> arrival
        if bare:
            rx = can.Bus(**self.bus_args)
            frames = 0

            def take() -> None:
                nonlocal frames
                while running:
                    m = rx.recv(timeout=0.05)
                    if m is not None:
                        frames += 1
                        if m.arbitration_id == samples[0][-1][0]:
                            got[len(got)] = time.perf_counter()  # no loss: in order
            pid, close = os.getpid(), rx.shutdown
        else:
            bridge, pid, close = self.start_bridge('controller')
            node = Node(f'bench_sink_{int(fps)}', context=self.context)
            executor = SingleThreadedExecutor(context=self.context)
            executor.add_node(node)
            node.create_subscription(JointState, 'joint_states', lambda m: got.__setitem__(
                round(m.position[0] * 1000), time.perf_counter()), STATE_QOS)
            deadline = time.monotonic() + 20
            while node.count_publishers('joint_states') == 0 and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)

            def take() -> None:
                while running:
                    executor.spin_once(timeout_sec=0.05)
        time.sleep(0.5)
        running = True
        taker = threading.Thread(target=take, daemon=True)
        taker.start()

        def send(i: int) -> None:
            for frame_id, data in samples[i]:
                tx.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
            sent_at[i] = time.perf_counter()

        sent, cpu, wall = paced_window(rate, seconds, send, pid)
        running = False
        taker.join()
        received = len(got)
        result = {'sent_frames': sent * FRAMES_PER_SAMPLE, 'sent_samples': sent,
                  'received_samples': received, 'lost_samples': sent - received,
                  'cpu_us_per_frame': 1e6 * cpu / max(1, sent * FRAMES_PER_SAMPLE),
                  'frames_per_s': sent * FRAMES_PER_SAMPLE / (wall - 0.5)}
        if latency:
            result |= latency_figures(sent_at, got)
        tx.shutdown()
        close()  # type: ignore[operator]
        if not bare:
            executor.remove_node(node)
            node.destroy_node()
        return result

    # -- topic -> frames ----------------------------------------------------------------------

    def topic_to_frames(self, fps: float, seconds: float, *, latency: bool = False,
                        bare: bool = False) -> dict[str, float]:
        import can
        from rclpy.node import Node
        from sensor_msgs.msg import JointState

        from rbla_ros.nodes.common import STATE_QOS

        rate = fps / FRAMES_PER_SAMPLE
        rx = can.Bus(**self.bus_args)
        last_id = self.codec.by_name['RigStateD'].frame_id
        arrived: dict[int, float] = {}  # sample index -> arrival of its last frame
        frames = 0
        running = True

        def take() -> None:
            nonlocal frames
            while running:
                m = rx.recv(timeout=0.05)
                if m is not None and m.arbitration_id < 0x700:
                    frames += 1
                    if m.arbitration_id == last_id:
                        now = time.perf_counter()
                        index = len(arrived) if bare else int(self.codec.decode(
                            last_id, bytes(m.data))[1]['SampleTimeUs']) // 1000
                        arrived[index] = now

        published_at: dict[int, float] = {}
        if bare:
            tx = can.Bus(**self.bus_args)
            packed = self.samples(16)
            pid, close = os.getpid(), tx.shutdown

            def send(i: int) -> None:
                published_at[i] = time.perf_counter()
                for frame_id, data in packed[i % 16]:
                    tx.send(can.Message(arbitration_id=frame_id, data=data,
                                        is_extended_id=False))
        else:
            bridge, pid, close = self.start_bridge('rig')
            node = Node(f'bench_source_{int(fps)}', context=self.context)
            pub = node.create_publisher(JointState, 'joint_states', STATE_QOS)
            deadline = time.monotonic() + 20
            while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
                time.sleep(0.05)
            msg = JointState(name=['axle', 'spring', 'handle'], position=[0.1, 0.2, 0.1],
                             velocity=[1.0, 0.1, 1.0], effort=[0.5, 3.0, 0.2])

            def send(i: int) -> None:
                stamp = i * 1_000_000
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
                published_at[i] = time.perf_counter()
                pub.publish(msg)
        time.sleep(0.5)
        taker = threading.Thread(target=take, daemon=True)
        taker.start()
        sent, cpu, wall = paced_window(rate, seconds, send, pid)
        running = False
        taker.join()
        expected = sent * FRAMES_PER_SAMPLE
        result = {'sent_samples': sent, 'expected_frames': expected, 'received_frames': frames,
                  'lost_frames': expected - frames,
                  'cpu_us_per_frame': 1e6 * cpu / max(1, expected),
                  'frames_per_s': expected / (wall - 0.5)}
        if latency:
            result |= latency_figures(published_at, arrived)
        rx.shutdown()
        close()  # type: ignore[operator]
        if not bare:
            node.destroy_node()
        return result


def run_kind(kind: str, seconds: float) -> dict[str, object]:
    bench = Bench(kind)
    out: dict[str, object] = {}
    for direction in ('frames_to_topic', 'topic_to_frames'):
        measure = getattr(bench, direction)
        rows = []
        for fps in RATES:
            for bare in (True, False):
                r = measure(fps, seconds, bare=bare)
                rows.append({'fps': fps, 'who': 'bare python-can' if bare else 'can_bridge',
                             **r})
                print(f'  [{kind}] {direction:15s} {rows[-1]["who"]:15s} {fps:6d} frames/s: '
                      + ', '.join(f'{k} {v:.1f}' if isinstance(v, float) else f'{k} {v}'
                                  for k, v in r.items()), flush=True)
        out[direction] = rows
        lat = []
        for bare in (True, False):
            r = measure(4000, seconds, bare=bare, latency=True)
            lat.append({'who': 'bare python-can' if bare else 'can_bridge', **r})
            print(f'  [{kind}] {direction:15s} latency {lat[-1]["who"]:15s}: '
                  f'p50 {r.get("p50_us", float("nan")):.1f} us, '
                  f'p99 {r.get("p99_us", float("nan")):.1f} us', flush=True)
        out[direction + '_latency'] = lat
    return out


def summary(results: dict[str, dict[str, object]]) -> None:
    print('\nsummary (highest rate with 0 loss; target 7407 frames/s, latency p99 <= 500 us):')
    for kind, out in results.items():
        for direction in ('frames_to_topic', 'topic_to_frames'):
            rows = out[direction]
            assert isinstance(rows, list)
            lost = 'lost_samples' if direction == 'frames_to_topic' else 'lost_frames'
            for who in ('bare python-can', 'can_bridge'):
                ok = [r for r in rows if r['who'] == who and r[lost] == 0]
                best = max(ok, key=lambda r: r['fps']) if ok else None
                at_target = next(r for r in rows if r['who'] == who and r['fps'] == 7407)
                top = best['fps'] if best else 'none'
                print(f'  {kind:13s} {direction:15s} {who:15s}: 0 loss up to {top} frames/s; '
                      f'at 7407: lost {at_target[lost]}, '
                      f'CPU {at_target["cpu_us_per_frame"]:.1f} us/frame')
            lat = out[direction + '_latency']
            assert isinstance(lat, list)
            for r in lat:
                print(f'  {kind:13s} {direction:15s} latency {r["who"]:15s}: '
                      f'p50 {r.get("p50_us", float("nan")):.1f} us, '
                      f'p99 {r.get("p99_us", float("nan")):.1f} us')


def main() -> int:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0
    if len(sys.argv) > 2:  # inside the namespace: one kind, results as JSON
        result = run_kind(sys.argv[2], seconds)
        Path(sys.argv[3]).write_text(json.dumps(result), encoding='utf-8')
        return 0
    from rbla_ros.apps.processes import netns_command, NETNS_MARK, netns_unavailable

    print(f'can_bridge vs bare python-can, {seconds:g} s per rate', flush=True)
    results: dict[str, dict[str, object]] = {}
    for kind in ('virtual', 'udp_multicast'):
        out = Path(tempfile.mkdtemp()) / f'{kind}.json'
        argv = [sys.executable, __file__, str(seconds), kind, str(out)]
        if kind == 'udp_multicast':
            reason = netns_unavailable()
            if reason:
                print(f'  [udp_multicast] skipped: {reason}')
                continue
            argv = netns_command(argv)
        subprocess.run(argv, check=True, env=dict(os.environ, **{NETNS_MARK: '1'}))
        results[kind] = json.loads(out.read_text(encoding='utf-8'))
    summary(results)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
