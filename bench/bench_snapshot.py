"""The snapshot logger's memory over a long run, beside a recording logger (the baseline).

    python bench/bench_snapshot.py [MINUTES]    # default 10

Two mcap_logger processes take the same 1 kHz joint_states stream (bench/flood_publisher.py):
one in snapshot_mode with a ring capped at 16 MiB and 60 s (the cap binds: 60 s of the stream
is about 19 MB with the ring's overhead), one recording to a bag as usual.  Every 30 s it
prints both resident sizes; at the end the growth of each from its first-minute size, and the
ratio of the two.  A bounded ring grows no more than the recording logger does.
"""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys
import tempfile
import time

from common import ROOT, rss_kib

from rbla_ros.apps.processes import node_command, NodeProcess

RATE_HZ = 1000.0


def main() -> int:
    minutes = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    scratch = Path(tempfile.mkdtemp(prefix='bench_snapshot_'))
    common = {'topics': ['/bench/js'], 'queue_depth': 1000}
    ring = NodeProcess(node_command('mcap_logger', overrides={
        **common, 'output': str(scratch / 'snaps'), 'snapshot_mode': True,
        'snapshot_before_s': 60.0, 'snapshot_max_bytes': 16 << 20},
        scratch_dir=scratch / 'ring'), log_path=scratch / 'ring.log')
    bag = NodeProcess(node_command('mcap_logger', overrides={
        **common, 'output': str(scratch / 'bag')}, scratch_dir=scratch / 'bag_cfg'),
        log_path=scratch / 'bag.log')
    seconds = minutes * 60.0
    flood = subprocess.Popen([sys.executable, str(ROOT / 'bench' / 'flood_publisher.py'),
                              'joint_state', str(RATE_HZ), str(seconds), '/bench/js'],
                             stdout=subprocess.PIPE, text=True)
    start = time.monotonic()
    first: tuple[int, int] | None = None
    print(f'{"t [s]":>6}  {"snapshot RSS [MiB]":>18}  {"recording RSS [MiB]":>19}', flush=True)
    try:
        while flood.poll() is None:
            time.sleep(30.0)
            now = (rss_kib(ring.process.pid)[0], rss_kib(bag.process.pid)[0])
            t = time.monotonic() - start
            if first is None and t >= 60.0:
                first = now
            print(f'{t:6.0f}  {now[0] / 1024:18.1f}  {now[1] / 1024:19.1f}', flush=True)
        out = flood.communicate()[0]
        print(out.strip())
    finally:
        ring.close()
        bag.close()
    last = now
    if first is None:
        print('run shorter than a minute: no growth figures')
        return 0
    growth = (last[0] - first[0]) / 1024, (last[1] - first[1]) / 1024
    print(f'growth after the first minute: snapshot {growth[0]:+.1f} MiB, recording '
          f'{growth[1]:+.1f} MiB')
    print(f'snapshot RSS / recording RSS at the end: {last[0] / last[1]:.2f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
