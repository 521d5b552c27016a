"""mcap_logger against a null raw subscriber, and bag_replay's timing, in one run.

    python bench/bench_logger.py [SECONDS_PER_RATE]

1. Throughput: a publisher process (CPU 0) floods one topic of std_msgs/Float64, then of
   sensor_msgs/JointState, at rising rates; the receiver (CPU 1) is either the null raw
   subscriber (takes and drops, same QoS and executor) or mcap_logger.  Reported per rate:
   sent, received (the logger: what its closed bag holds), loss; then the highest rate with 0
   loss for each, in msg/s and MB/s of serialized payload, and their ratio.
2. CPU and peak RSS at 1 kHz x 5 JointState topics for 20 s: logger against null subscriber.
3. Replay timing: bag_replay's play loop (in this process) over bags/rig_k0p72, against a
   plain sleep-until-due loop over the same schedule: deviation of each publish from its due
   time, p50 / p99 / max.
"""

from __future__ import annotations

from pathlib import Path
import signal
import sys
import tempfile
import time

from common import pinned, ROOT, rss_kib

PY = sys.executable
RATES = (1000, 2000, 5000, 7000, 10000, 15000, 20000, 30000, 50000, 80000)
RECEIVERS = ('null', 'null+drain', 'logger')


def payload_bytes(kind: str) -> int:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    msg = Float64() if kind == 'float64' else JointState(
        name=['axle', 'spring', 'handle'], position=[0.0] * 3, velocity=[0.0] * 3,
        effort=[0.0] * 3)
    return len(serialize_message(msg))


def cpu_seconds(pid: int) -> float:
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return 0.0
    import os

    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def receiver(which: str, kind: str, topics: list[str], work: Path, tag: str,
             ) -> tuple[object, Path]:
    if which.startswith('null'):
        argv = ([PY, str(ROOT / 'bench' / 'null_subscriber.py')]
                + (['--drain'] if which == 'null+drain' else []) + [kind] + topics)
        bag = work / f'{tag}.none'
    else:
        bag = work / tag
        argv = [PY, '-m', 'rbla_ros.nodes.mcap_logger', '--ros-args', '-p', f'output:={bag}',
                '-p', 'topics:=[' + ','.join(topics) + ']']
    return pinned(argv, 1, work / f'{tag}.log'), bag


def received(which: str, proc: object, bag: Path, work: Path, tag: str,
             topics: list[str]) -> dict[str, int]:
    if which.startswith('null'):
        text = (work / f'{tag}.log').read_text()
        return {t: int(line.split()[-1]) for line in text.splitlines()
                for t in topics if line.startswith(f'{t} received')}
    from rbla_ros.bag.format import bag_topics

    found = bag_topics(bag)
    return {t: found[t].message_count if t in found else 0 for t in topics}


def run_once(which: str, kind: str, rate: int, seconds: float, work: Path, topics: list[str],
             sample_cpu: bool = False) -> dict[str, float]:
    tag = f'{which.replace("+", "_")}_{kind}_{rate}_{len(topics)}'
    proc, bag = receiver(which, kind, topics, work, tag)
    time.sleep(1.0)
    pub = pinned([PY, str(ROOT / 'bench' / 'flood_publisher.py'), kind, str(rate),
                  str(seconds)] + topics, 0, work / f'{tag}.pub.log')
    cpu0 = cpu_seconds(proc.pid)  # type: ignore[attr-defined]
    t0 = time.monotonic()
    hwm = 0
    while pub.poll() is None:
        hwm = max(hwm, rss_kib(proc.pid)[1])  # type: ignore[attr-defined]
        time.sleep(0.2)
    cpu = (cpu_seconds(proc.pid) - cpu0) / (time.monotonic() - t0)  # type: ignore[attr-defined]
    hwm = max(hwm, rss_kib(proc.pid)[1])  # type: ignore[attr-defined]
    proc.send_signal(signal.SIGINT)  # type: ignore[attr-defined]
    proc.wait(30)  # type: ignore[attr-defined]
    sent_lines = (work / f'{tag}.pub.log').read_text().splitlines()
    sent = sum(int(line.split()[2]) for line in sent_lines if ' sent ' in line)
    took = max((float(line.split()[4]) for line in sent_lines if ' sent ' in line), default=1.0)
    got = sum(received(which, proc, bag, work, tag, topics).values())
    return {'sent': sent, 'received': got, 'lost': sent - got,
            'achieved': sent / len(topics) / took, 'cpu': cpu, 'hwm_mib': hwm / 1024}


def throughput(seconds: float, work: Path) -> None:
    for kind in ('float64', 'joint_state'):
        size = payload_bytes(kind)
        print(f'\n-- throughput, {kind} ({size} B serialized), {seconds:g} s per rate')
        print(f'{"target/s":>9} | ' + ' | '.join(
            f'{w + " sent/s":>17} {"received":>8} {"lost":>6}' for w in RECEIVERS))
        best = dict.fromkeys(RECEIVERS, 0.0)
        failing = dict.fromkeys(RECEIVERS, 0)
        for rate in RATES:
            row = {}
            for which in RECEIVERS:
                row[which] = run_once(which, kind, rate, seconds, work, ['/flood'])
                if row[which]['lost'] == 0:
                    best[which] = max(best[which], row[which]['achieved'])
                else:
                    failing[which] += 1
            print(f'{rate:9d} | ' + ' | '.join(
                f'{row[w]["achieved"]:17.0f} {row[w]["received"]:8.0f} {row[w]["lost"]:6.0f}'
                for w in RECEIVERS), flush=True)
            if min(failing.values()) >= 2:
                break
        for which in RECEIVERS:
            print(f'highest 0-loss rate, {which:10}: {best[which]:8.0f} msg/s = '
                  f'{best[which] * size / 1e6:6.3f} MB/s')
        for base in ('null', 'null+drain'):
            ratio = best['logger'] / best[base] if best[base] else float('nan')
            print(f'logger / {base}: {ratio:.2f}')
        print('(target: >= 50,000 msg/s with 0 loss, or >= 0.90 of null, whichever is lower)')


def cpu_and_rss(work: Path) -> None:
    topics = [f'/load{i}' for i in range(5)]
    print('\n-- 1 kHz x 5 JointState topics, 20 s')
    for which in RECEIVERS:
        r = run_once(which, 'joint_state', 1000, 20.0, work, topics, sample_cpu=True)
        print(f'{which:10}: CPU {100 * r["cpu"]:5.1f} % of a core, peak RSS {r["hwm_mib"]:6.1f} '
              f'MiB, lost {r["lost"]:.0f} of {r["sent"]:.0f}')


def replay_timing() -> None:
    import numpy as np
    import rclpy

    from rbla_ros.bag.format import read_bag
    from rbla_ros.bag.replay import Schedule
    from rbla_ros.nodes.bag_replay import BagReplay
    from rbla_ros.nodes.common import prepare_environment

    bag = ROOT / 'bags' / 'rig_k0p72'
    prepare_environment()
    rclpy.init(args=['bench', '--ros-args', '-p', f'bag:={bag}', '-p', 'start_delay_s:=0.2'])
    node = BagReplay()
    node.play()
    replay = np.array(node.deviations_s) * 1e6
    node.destroy_node()
    rclpy.try_shutdown()

    messages = list(read_bag(bag))
    schedule = Schedule(messages[0].log_time_ns)
    start = time.monotonic()
    naive = []
    for m in messages:
        due = start + schedule.wall_offset_s(m.log_time_ns)
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        naive.append(time.monotonic() - due)
    plain = np.array(naive) * 1e6
    print(f'\n-- replay timing, {len(messages)} messages of {bag.name} at rate 1')
    for name, d in (('bag_replay', replay), ('sleep-until-due baseline', plain)):
        print(f'{name:26}: p50 {np.percentile(d, 50):7.1f} us, p99 {np.percentile(d, 99):7.1f} '
              f'us, max {d.max():8.1f} us')


def main() -> int:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 3.0
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        throughput(seconds, work)
        cpu_and_rss(work)
    replay_timing()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
