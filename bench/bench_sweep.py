"""A design sweep on 1, 2 and all of a Dask cluster's workers, with the speed-up against one.

    python bench/bench_sweep.py [SWEEP.yaml] [--scheduler tcp://HOST:PORT]

Each run is a fresh LocalCluster of N worker processes on loopback (one thread each), except
the last, which is the cluster at --scheduler if given, else a LocalCluster with one worker
per CPU.  Every run must give the same rows (wall times aside).  Default sweep:
config/sweeps/vehicle_classes.yaml (24 optimizations).
"""

from __future__ import annotations

import os
import sys
import time

from common import ROOT

from rbla_ros.evaluation import cluster
from rbla_ros.evaluation.sweep import load_sweep


def main() -> int:
    args = [a for a in sys.argv[1:]]
    scheduler = None
    if '--scheduler' in args:
        scheduler = args[args.index('--scheduler') + 1]
        args = [a for a in args if a not in ('--scheduler', scheduler)]
    path = args[0] if args else str(ROOT / 'config' / 'sweeps' / 'vehicle_classes.yaml')
    points = load_sweep(path).points
    cpus = os.cpu_count() or 1
    runs: list[tuple[str, str | None, int | None]] = [('1 worker', None, 1),
                                                      ('2 workers', None, 2)]
    runs.append(('cluster', scheduler, None if scheduler else cpus))
    print(f'{path}: {len(points)} points; {cpus} CPUs here')
    results = []
    for label, address, workers in runs:
        with cluster.connect(address, workers) as client:
            n = cluster.worker_count(client)
            client.run(lambda: None)  # workers up before the clock starts
            start = time.perf_counter()
            rows = cluster.run_points(client, points)
            wall = time.perf_counter() - start
        rows = [{k: v for k, v in r.items() if k != 'wall_s'} for r in rows]
        results.append((label, n, wall, rows))
        print(f'  {label:10s} ({n} workers): {wall:7.1f} s', flush=True)
    base = results[0][2]
    for label, n, wall, rows in results:
        same = rows == results[0][3]
        print(f'  {label:10s} ({n} workers): speed-up {base / wall:4.2f}x against 1 worker; '
              f'rows equal to the 1-worker run: {same}')
        assert same, label
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
