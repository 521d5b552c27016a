"""A thread that must wake on time, beside a spinning thread of its own priority: the two layouts.

Run (root): .venv/bin/python bench/bench_rr_slice.py [seconds=3] [rounds=2]

No ROS.  Two processes pinned to CPU 0, as a busy second CPU leaves a node's threads one CPU:
- a *spinner* that spins 300 ms of every 500 ms, as a DDS thread that waits on another by
  spinning does, put under SCHED_RR the way ``realtime.request`` moves a whole node process;
- a *waker* that sleeps 1 ms at a time and measures how late it woke, as the CAN bridge's
  receive thread does between frames.
Layout "one priority": both under SCHED_RR 70 (the bridge until 2026-12-23: its whole process,
DDS's threads included, at 70).  Layout "thread above": the waker alone at SCHED_FIFO 70
(``realtime.request(70, whole_process=False)``), the spinner at SCHED_RR 69 (what the bridge
does now).  Under one priority the waker waits for the spinner's round-robin slice
(``/proc/sys/kernel/sched_rr_timeslice_ms``); above it, it preempts the spinner at once.  It
prints p50, p99 and max lateness per layout and round, and the ratio of the maxima.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rbla_ros.control import realtime  # noqa: E402

PRIORITY = 70
LAYOUTS = {'one priority': (PRIORITY, True), 'thread above': (PRIORITY - 1, False)}


def spin() -> None:
    """The spinner: 300 ms of every 500 ms busy, until killed."""
    while True:
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            pass
        time.sleep(0.2)


def wake(seconds: float) -> None:
    """The waker: prints p50 p99 max lateness of its 1 ms sleeps, in microseconds."""
    late: list[float] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        t0 = time.monotonic()
        time.sleep(0.001)
        late.append((time.monotonic() - t0 - 0.001) * 1e6)
    late.sort()
    print(late[len(late) // 2], late[int(len(late) * 0.99)], late[-1])


def child(role: str, seconds: float, layout: str) -> None:
    os.sched_setaffinity(0, {0})
    spinner_priority, waker_whole = LAYOUTS[layout]
    if role == 'spin':
        grant = realtime.request(spinner_priority, lock_memory=False, whole_process=True)
    else:
        grant = realtime.request(PRIORITY, lock_memory=False, whole_process=waker_whole)
    if grant.refused:
        sys.exit(f'{role}: {grant.describe()}')
    spin() if role == 'spin' else wake(seconds)


def run(layout: str, seconds: float) -> tuple[float, float, float]:
    me = [sys.executable, __file__, '--child']
    spinner = subprocess.Popen(me + ['spin', str(seconds), layout])
    try:
        time.sleep(0.2)
        out = subprocess.run(me + ['wake', str(seconds), layout], capture_output=True,
                             text=True, check=True).stdout.split()
    finally:
        spinner.kill()
        spinner.wait()
    p50, p99, worst = map(float, out)
    return p50, p99, worst


def main() -> int:
    if sys.argv[1:2] == ['--child']:
        child(sys.argv[2], float(sys.argv[3]), sys.argv[4])
        return 0
    if os.geteuid() != 0:
        print('needs root (SCHED_FIFO / SCHED_RR)', file=sys.stderr)
        return 2
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 3.0
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    slice_ms = Path('/proc/sys/kernel/sched_rr_timeslice_ms').read_text().strip()
    print(f'waker lateness on CPU 0 beside a spinner (300 of every 500 ms), {seconds:g} s each, '
          f'sched_rr_timeslice_ms {slice_ms}')
    print(f'{"round":>5} {"layout":<14} {"p50 us":>9} {"p99 us":>9} {"max us":>10}')
    for i in range(rounds):
        worst = {}
        for layout in LAYOUTS:
            p50, p99, worst[layout] = run(layout, seconds)
            print(f'{i + 1:>5} {layout:<14} {p50:9.1f} {p99:9.1f} {worst[layout]:10.1f}')
        print(f'{"":>5} max one priority / thread above: '
              f'{worst["one priority"] / max(worst["thread above"], 1e-3):.0f}x')
    return 0


if __name__ == '__main__':
    sys.exit(main())
