"""The host's own wake-up latency: a bare 1 kHz sleep loop, CPUs halting against held at 0 us.

Run: .venv/bin/python bench/bench_wakeup.py [seconds=10] [rounds=2] [--hog]

No ROS and no project loop: one thread sleeps 1 ms at a time (``time.sleep``) and measures how
much later than asked it woke, first with the CPUs free to halt when idle, then with the PM QoS
request ``/dev/cpu_dma_latency`` held at 0 us (``realtime.hold_cpu_latency``, what the rig
process, the controller and the bridges do by default; root only).  Each round runs both, in
that order, in fresh processes, so a change of the host between them shows as a spread.  It
prints p50, p99 and max oversleep and the steal the machine counted meanwhile, and the ratio
held / halting of the p99 and of the steal.  What it shows is the machine, not the project:
on a VM whose idle vCPUs halt (haltpoll, ``guest_halt_poll_ns=0``) each wake-up waits for the
host (docs/running.md, "CPU wake-up latency").

With ``--hog`` a busy loop at nice 0 runs pinned to each CPU and the sleeping thread runs at
SCHED_FIFO 80 (root): in the guest it preempts the hog at once, so what it still oversleeps,
and the steal counted, is time the host did not run the vCPU.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import time

from common import hog, ROOT

sys.path.insert(0, str(ROOT))

from rbla_ros.control import realtime  # noqa: E402


def measure(seconds: float, hold: bool, fifo: bool) -> tuple[float, float, float, float]:
    """In this process: (p50, p99, max oversleep [us], steal counted [s])."""
    if fifo:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(80))
    if hold:
        why = realtime.hold_cpu_latency(0)
        if why is not None:
            raise SystemExit(f'cannot hold the CPU latency: {why}')
    steal0 = realtime.host_steal_ns()
    late = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        t = time.monotonic_ns()
        time.sleep(0.001)
        late.append(time.monotonic_ns() - t - 1_000_000)
    late.sort()
    steal = (realtime.host_steal_ns() - steal0) * 1e-9
    n = len(late)
    return late[n // 2] * 1e-3, late[int(n * 0.99)] * 1e-3, late[-1] * 1e-3, steal


def child(seconds: float, hold: bool, fifo: bool) -> tuple[float, float, float, float]:
    done = subprocess.run([sys.executable, __file__, '--child', str(seconds), str(int(hold)),
                           str(int(fifo))], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(done.stdout + done.stderr)
    p50, p99, worst, steal = map(float, done.stdout.split())
    return p50, p99, worst, steal


def main() -> int:
    if sys.argv[1:2] == ['--child']:
        print(*measure(float(sys.argv[2]), sys.argv[3] == '1', sys.argv[4] == '1'))
        return 0
    load = '--hog' in sys.argv
    args = [a for a in sys.argv[1:] if a != '--hog']
    seconds = float(args[0]) if args else 10.0
    rounds = int(args[1]) if len(args) > 1 else 2
    burners = [hog(cpu) for cpu in sorted(os.sched_getaffinity(0))] if load else []
    try:
        return _rounds(seconds, rounds, load)
    finally:
        for burner in burners:
            burner.kill()
            burner.wait()


def _rounds(seconds: float, rounds: int, load: bool) -> int:
    driver = Path('/sys/devices/system/cpu/cpuidle/current_driver')
    idle = driver.read_text(encoding='ascii').strip() if driver.exists() else '?'
    print(f'1 kHz sleep loop, {seconds:g} s per run, {rounds} rounds; cpuidle driver {idle}'
          + ('; a busy loop on every CPU, the loop at SCHED_FIFO 80' if load else ''))
    print(f'{"round":>5}  {"idle state":<12} {"p50 us":>8} {"p99 us":>8} {"max us":>9} '
          f'{"steal s":>8}')
    ratios = []
    for r in range(1, rounds + 1):
        rows = {}
        for hold in (False, True):
            rows[hold] = child(seconds, hold, load)
            p50, p99, worst, steal = rows[hold]
            print(f'{r:>5}  {"held at 0" if hold else "halting":<12} {p50:8.1f} {p99:8.1f} '
                  f'{worst:9.1f} {steal:8.2f}')
        ratios.append((rows[True][1] / max(rows[False][1], 1e-9),
                       rows[True][3] / rows[False][3] if rows[False][3] else float('nan')))
    for r, (p99, steal) in enumerate(ratios, 1):
        print(f'round {r}: held / halting: p99 x{p99:.2f}, steal '
              + (f'x{steal:.2f}' if steal == steal else 'n/a (none counted halting)'))
    return 0


if __name__ == '__main__':
    sys.exit(main())
