"""Start-up of one lock-step scenario, phase by phase, and of the lock-step library.

    python bench/bench_startup.py [RUNS=3] [SCENARIO=spring_angle_freeze_braking] [library]

Each run is ``rbla_hil run config/scenarios/SCENARIO.yaml`` as its own process, timed from
launch to exit (target: <= 2 s to the verdict).  The breakdown comes from the runner's own
phases (results.json) and the node logs' stamps:

* ``rbla_hil start``: the interpreter, its imports and the runner, until the nodes are spawned;
* ``nodes up``: until the last node's first log line (the interpreter and imports of each);
* ``hand-shake``: until the plant logs ``starting`` (discovery, the controller's ready);
* ``stepping``: until the plant logs ``run finished``;
* ``plant exit``, ``shutdown`` (the other nodes), ``read bag``, ``checks``, ``plot``;
* ``report``: the reports and the interpreter's exit.

Also the import time of each node's module (a fresh interpreter each, less a bare one).  With
``library``, the whole lock-step library one job at a time (target: <= 40 s).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import re
import subprocess
import sys
import tempfile
import time

from common import ROOT

STAMP = re.compile(r'^\[\w+\] \[(?P<t>\d+\.\d+)\] \[(?P<node>[\w/]+)\]: (?P<text>.*)$')
NODES = ('mode_controller', 'plant_emulator', 'mcap_logger', 'can_bridge')


def stamps(log: Path) -> list[tuple[float, str]]:
    """(wall time [s], text) of each ROS log line of a node's log."""
    found = []
    for line in log.read_text(encoding='utf-8', errors='replace').splitlines():
        m = STAMP.match(line)
        if m:
            found.append((float(m['t']), m['text']))
    return found


def one(scenario: Path, out: Path) -> dict[str, float]:
    """One run's phases [s]."""
    t0 = time.time()
    done = subprocess.run([sys.executable, '-m', 'rbla_ros.apps.hil', 'run', str(scenario),
                           '--out', str(out)], capture_output=True, text=True)
    total = time.time() - t0
    if done.returncode != 0:
        raise RuntimeError(f'rbla_hil failed:\n{done.stdout}\n{done.stderr}')
    doc = json.loads((out / 'results.json').read_text(encoding='utf-8'))
    if 'phases' not in doc['scenarios'][0]:  # a checkout from before the breakdown
        return {'total': total}
    phases: dict[str, float] = doc['scenarios'][0]['phases']
    folder = out / scenario.stem
    logs = {n: stamps(folder / f'{n}.log') for n in NODES if (folder / f'{n}.log').exists()}
    plant = logs['plant_emulator']
    start = next(t for t, text in plant if text.startswith('starting'))
    finish = next(t for t, text in plant if text.startswith('run finished'))
    up = max(lines[0][0] for lines in logs.values())
    spawned = float(doc['scenarios'][0]['spawned_at'])
    rows = {'rbla_hil start': spawned - t0, 'nodes up': up - spawned,
            'hand-shake': start - up, 'stepping': finish - start,
            'plant exit': phases['run'] - (finish - spawned)}
    for name in ('shutdown', 'read bag', 'checks', 'plot'):
        rows[name] = phases.get(name, 0.0)
    rows['report'] = total - sum(rows.values())
    rows['total'] = total
    return rows


def imports() -> dict[str, float]:
    """Each node module's import time in a fresh interpreter, less a bare interpreter [s]."""
    def timed(code: str) -> float:
        best = 1e9
        for _ in range(3):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, '-c', code], check=True)
            best = min(best, time.perf_counter() - t0)
        return best

    bare = timed('pass')
    return {name: timed(f'import rbla_ros.nodes.{name}') - bare for name in NODES}


def main() -> int:
    args = sys.argv[1:]
    library = 'library' in args
    args = [a for a in args if a != 'library']
    runs = int(args[0]) if args else 3
    name = args[1] if len(args) > 1 else 'spring_angle_freeze_braking'
    scenario = ROOT / 'config' / 'scenarios' / f'{name}.yaml'
    os.environ.setdefault('ROS_DOMAIN_ID', '42')
    print(f'one lock-step scenario ({name}), rbla_hil run, {runs} runs [s]:')
    table = [one(scenario, Path(tempfile.mkdtemp(prefix='startup_'))) for _ in range(runs)]
    for key in table[0]:
        print(f'  {key:<15}' + ''.join(f'{row.get(key, 0.0):8.3f}' for row in table))
    print('import of each node module (fresh interpreter, less a bare one) [s]:')
    for module, seconds in imports().items():
        print(f'  {module:<15}{seconds:8.3f}')
    if library:
        out = Path(tempfile.mkdtemp(prefix='library_'))
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, '-m', 'rbla_ros.apps.hil', 'run', '--timing',
                               'lockstep', '--out', str(out)], capture_output=True, text=True)
        wall = time.perf_counter() - t0
        last = done.stdout.strip().splitlines()[-3:]
        print(f'the lock-step library, one job at a time: {wall:.1f} s (exit '
              f'{done.returncode}); ' + ' / '.join(last))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
