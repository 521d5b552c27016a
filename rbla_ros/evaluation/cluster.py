"""Where design work runs: local worker processes or a Dask cluster, through distributed's Client.

Pure core plus dask ``distributed``.  :func:`connect` gives a Client: on a ``LocalCluster`` of
worker processes on loopback (the default), or on the scheduler at ``tcp://HOST:PORT``; the
code that uses it is the same for one laptop and many machines.  Two uses:

* :func:`run_points`: the points of a sweep, one task each, with progress as they complete;
* :func:`mapper`: scipy's ``workers=`` map for one differential evolution, so each
  generation's population is evaluated on the same workers (in one chunk per worker: one
  evaluation takes about 0.1 ms, far less than a task's round trip).

Each task computes from its inputs alone, so the results equal a run in this process exactly.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
import os
from typing import Any

from rbla_ros.errors import ConfigError
from rbla_ros.evaluation.optimize import Mapper
from rbla_ros.evaluation.sweep import Point, run_point


@contextmanager
def connect(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """A distributed Client, on ``scheduler`` or on a new LocalCluster.

    The LocalCluster has ``workers`` processes (default: one per CPU), one thread each, on
    127.0.0.1, without a dashboard.

    Raises:
        ConfigError: naming ``scheduler`` if distributed is missing or the scheduler does not
            answer, or ``workers`` if it is below 1.

    """
    try:
        from distributed import Client, LocalCluster
    except ImportError as err:
        raise ConfigError('scheduler', 'needs dask distributed (pip install distributed)'
                          ) from err
    if scheduler:
        try:
            client = Client(scheduler, timeout='10s')
        except (OSError, TimeoutError) as err:
            raise ConfigError('scheduler', f'cannot reach {scheduler}: {err}') from err
        try:
            yield client
        finally:
            client.close()
        return
    count = workers if workers is not None else (os.cpu_count() or 1)
    if count < 1:
        raise ConfigError('workers', f'{count} must be >= 1')
    with (LocalCluster(n_workers=count, threads_per_worker=1,
                       processes=True, host='127.0.0.1', dashboard_address=None) as cluster,
          Client(cluster) as client):
        yield client


def worker_count(client: Any) -> int:
    """The workers the scheduler has now."""
    return len(client.scheduler_info()['workers'])


def run_points(client: Any, points: list[Point],
               progress: Callable[[int, Point, dict[str, Any]], None] | None = None
               ) -> list[dict[str, Any]]:
    """Run each point as one task; rows in grid order.  ``progress(done, point, row)``."""
    from distributed import as_completed

    point_of = {client.submit(run_point, point, pure=False): point for point in points}
    rows = []
    for done, future in enumerate(as_completed(point_of), start=1):
        row = future.result()
        rows.append(row)
        if progress is not None:
            progress(done, point_of[future], row)
    return sorted(rows, key=lambda r: r['index'])


def _evaluate_chunk(func: Callable[[Any], float], xs: list[Any]) -> list[float]:
    return [func(x) for x in xs]


def mapper(client: Any) -> Mapper:
    """Scipy's ``workers=`` map on the client's workers.

    The objective is sent once, and each generation goes out in one chunk per worker.
    """
    # The objective last sent and its future.  It is held, and compared by identity: an id()
    # alone can be reused by the next optimization's objective once this one is collected,
    # which then ran on the previous problem (a sweep's seventh point did, in CI).
    sent: list[Any] = [None, None]

    def mapped(func: Callable[[Any], float], points: Iterable[Any]) -> list[float]:
        xs = list(points)
        if sent[0] is not func:
            sent[0], sent[1] = func, client.scatter(func, broadcast=True)
        n = max(1, min(worker_count(client), len(xs)))
        chunks = [xs[i::n] for i in range(n)]
        parts = client.gather(client.map(_evaluate_chunk, [sent[1]] * n, chunks,
                                         pure=False))
        out: list[float] = [0.0] * len(xs)
        for i, part in enumerate(parts):
            out[i::n] = part
        return out

    return mapped
