"""Starts of the wall-time rig graph on Fast DDS's shared memory and on the UDPv4 profile.

    python bench/bench_dds_stalls.py [STARTS=100] [SECONDS=6]

Each start runs ``mode_controller``, ``mcap_logger`` (recording every topic) and a wall-time
``plant_emulator`` on config/rig.yaml as processes, for SECONDS after the plant starts (it
waits for the controller and two readers of joint_states, so the run starts on a matched
graph); the controller is stopped first, so that it does not see the plant stop.  The two DDS
set-ups alternate start by start, and which goes first alternates too, so that the host's load
falls on both alike:

* ``shared memory``: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, where rmw_fastrtps adds its
  shared-memory transport (the 333 ms port health-check sleep under the send lock);
* ``UDPv4 profile``: the project's default, ``SYSTEM_DEFAULT`` with config/fastdds_loopback.xml.

Read from the nodes' own summaries at exit: the plant's publishes that blocked over 5 ms
(``middleware_slow_publishes``), the stalls they caused (``middleware_stalls``), its longest
publish, skipped steps and missed deadlines; the controller's stale trips by cause.  A start
is *stalled* if any publish blocked over 5 ms or any step was skipped.  Target: 0 stalled
starts in 100 on the profile.
"""

from __future__ import annotations

import os
from pathlib import Path
import sys
import tempfile
import time

from common import DDS, dds_setup, DDS_SETUPS, ROOT

SETUPS = list(DDS_SETUPS)


def start(out: Path, seconds: float) -> dict[str, float]:
    """One start of the graph; the figures of its summaries."""
    from rbla_ros.apps.processes import node_command, NodeProcess, summaries

    rig_yaml = str(ROOT / 'config' / 'rig.yaml')
    procs = [
        NodeProcess(node_command('mode_controller', params_file=rig_yaml, scratch_dir=out),
                    log_path=out / 'controller.log'),
        NodeProcess(node_command('mcap_logger', overrides={'output': str(out / 'bag')},
                                 scratch_dir=out), log_path=out / 'logger.log'),
        NodeProcess(node_command('plant_emulator', params_file=rig_yaml, overrides={
            'wait_for_controller': True, 'start_subscribers': 2}, scratch_dir=out),
            log_path=out / 'plant.log'),
    ]
    plant = procs[2]
    deadline = time.monotonic() + 60
    while 'starting:' not in plant.log() and plant.alive() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(seconds)
    for p in procs:  # the controller first: it must not see the plant stop
        p.close()
    found: dict[str, dict[str, str]] = {}
    for p in procs:
        found.update(summaries(p.log()))
    pl, ctl = found.get('plant_emulator', {}), found.get('mode_controller', {})
    if not pl or not ctl:
        raise RuntimeError(f'a node logged no summary; see {out}')
    return {'slow': int(pl['middleware_slow_publishes']), 'stalls': int(pl['middleware_stalls']),
            'longest_ms': float(pl['middleware_blocked_max_ms']),
            'skipped': int(pl['skipped_steps']), 'missed': int(pl['missed_deadlines']),
            'stale': int(ctl['stale_streams']), 'own': int(ctl['own_overruns']),
            'host': int(ctl['host_stalls']), 'code': plant.returncode or 0}


def main() -> int:
    starts = int(sys.argv[1]) if len(sys.argv) > 1 else 100
    seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 6.0
    out = Path(tempfile.mkdtemp(prefix='rbla_dds_stalls_'))
    print(f'{starts} starts x {len(SETUPS)} DDS set-ups, {seconds:g} s of the wall-time rig graph '
          f'each (ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}; default here: {DDS.describe()}); '
          f'logs in {out}', flush=True)
    rows: dict[str, list[dict[str, float]]] = {name: [] for name in SETUPS}
    began = time.monotonic()
    for i in range(starts):
        order = SETUPS if i % 2 == 0 else SETUPS[::-1]
        for name in order:
            with dds_setup(name):
                r = start(out / f'{i:03d}_{name.split()[0]}', seconds)
            rows[name].append(r)
            mark = ' STALLED' if r['slow'] or r['skipped'] else ''
            print(f'[{i + 1:3d}/{starts}] {name:13s}: longest publish {r["longest_ms"]:6.1f} ms, '
                  f'{r["slow"]:.0f} over 5 ms, {r["skipped"]:.0f} skipped steps, stale '
                  f'{r["stale"]:.0f}/{r["own"]:.0f}/{r["host"]:.0f}{mark}', flush=True)
    print(f'\n{time.monotonic() - began:.0f} s in all.  Stale trips: stream / own overrun / '
          "host stall (the controller's summary).")
    print(f'{"DDS set-up":14s} {"starts":>6s} {"stalled":>8s} {"publishes >5 ms":>16s} '
          f'{"longest publish":>16s} {"skipped steps":>14s} {"missed deadlines":>17s} '
          f'{"stale trips":>12s}')
    for name, runs in rows.items():
        stalled = sum(1 for r in runs if r['slow'] or r['skipped'])
        stale = '/'.join(str(int(sum(r[k] for r in runs))) for k in ('stale', 'own', 'host'))
        total = {k: sum(r[k] for r in runs) for k in ('slow', 'skipped', 'missed')}
        longest = max(r['longest_ms'] for r in runs)
        print(f'{name:14s} {len(runs):6d} {stalled:8d} {total["slow"]:16.0f} {longest:13.1f} ms '
              f'{total["skipped"]:14.0f} {total["missed"]:17.0f} {stale:>12s}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
