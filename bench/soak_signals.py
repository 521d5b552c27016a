"""Soak: a node stopped by SIGINT must not die of SIGSEGV on its way out.

    python bench/soak_signals.py [PROCESSES [STOPS]]     default 8 processes x 200 stops each

rclpy 7.1.6 wakes executors on a signal from a thread of its own, which walks the list of
registered guard conditions without a lock, while the main thread, interrupted by the same
signal, shuts the executor down and frees that list (see ``rbla_ros.nodes.common.stop_executor``).
Each child process here repeats a node's stop STOPS times: init, an executor, SIGINT to itself,
KeyboardInterrupt, the executor shut down at once.  The two ways of shutting it down run side by
side, interleaved: rclpy's plain ``executor.shutdown()`` (the baseline, what the nodes did) and
``stop_executor``.  It prints how many child processes of each died of a signal, and exits 1 if
any ``stop_executor`` child did.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from rbla_ros.middleware import environment  # noqa: E402 (needs ROOT on sys.path)

CHILD = r"""
import os, signal, sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rbla_ros.nodes.common import stop_executor
ours, stops = sys.argv[1] == 'stop_executor', int(sys.argv[2])
for _ in range(stops):
    rclpy.init()
    executor = SingleThreadedExecutor()
    try:
        signal.raise_signal(signal.SIGINT)  # to this thread; rclpy chains to KeyboardInterrupt
        time.monotonic()
    except KeyboardInterrupt:
        pass
    if ours:
        stop_executor(executor)
        # stop_executor leaves the signals ignored, as a stopping node wants; the next round
        # needs Python's KeyboardInterrupt back, or the race it soaks would not happen.
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    else:
        executor.shutdown()
        t = time.monotonic()
        while rclpy.ok() and time.monotonic() - t < 0.05:  # its thread shuts the context down
            time.sleep(0.0005)
    rclpy.try_shutdown()
"""


def main() -> int:
    processes = int(sys.argv[1]) if len(sys.argv) > 1 else 8
    stops = int(sys.argv[2]) if len(sys.argv) > 2 else 200
    env = dict(os.environ, ROS_DOMAIN_ID=str(1 + os.getpid() % 100))
    environment.prepare(env)
    died = {'executor.shutdown()': 0, 'stop_executor': 0}
    seconds = dict.fromkeys(died, 0.0)
    print(f'{processes} processes x {stops} SIGINT stops for each way', flush=True)
    for i in range(processes):
        for way in died:
            start = time.monotonic()
            done = subprocess.run([sys.executable, '-c', CHILD, way.split('(')[0], str(stops)],
                                  env=env, cwd=ROOT, timeout=600, capture_output=True, text=True)
            rc = done.returncode
            seconds[way] += time.monotonic() - start
            if rc != 0:
                name = signal.Signals(-rc).name if rc < 0 else f'exit {rc}'
                died[way] += 1
                print(f'  process {i + 1}, {way}: died ({name})', flush=True)
                if way == 'stop_executor':
                    print('    ' + '\n    '.join(done.stderr.strip().splitlines()[-6:]))
    for way, count in died.items():
        print(f'{way:>20}: {count} of {processes} processes died '
              f'(each asked for {stops} stops; {seconds[way]:.1f} s)')
    return 1 if died['stop_executor'] else 0


if __name__ == '__main__':
    raise SystemExit(main())
