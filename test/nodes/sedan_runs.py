"""The two lock-step sedan runs that test_sedan reads, as a script of their own.

    python test/nodes/sedan_runs.py OUT.pickle

The whole UDDS, then its first PREFIX_S seconds again, each as plant and controller processes
with a monitor in this process; the two SedanRun results are pickled to OUT.  conftest's
Background starts it with the session (a lock-step run does not depend on the clock, so the
core tests beside it cannot change its outcome); test_sedan runs it in place otherwise.
"""

from __future__ import annotations

from pathlib import Path
import pickle
import sys
import tempfile

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

SEDAN_YAML = str(ROOT / 'config' / 'sedan.yaml')
UDDS = ROOT / 'rbla_ros' / 'data' / 'udds.csv'
#: The second of the two lock-step runs drives only this much of the cycle [s].
PREFIX_S = 400


def prefix_cycle(path: Path, seconds: int) -> Path:
    """The UDDS's first ``seconds`` (and t = 0) as a cycle file at ``path``."""
    rows = [r for r in UDDS.read_text().splitlines() if r and not r.startswith('#')]
    path.write_text('\n'.join(rows[:seconds + 2]) + '\n')
    return path


def two_runs(scratch: Path) -> list[object]:
    """The whole cycle, then its prefix: lock-step runs on the same inputs are the same up to
    where the shorter one ends."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from rbla_ros.apps.monitor import RigMonitor
    from rbla_ros.apps.sedan_demo import run_sedan
    from rbla_ros.middleware import environment

    environment.prepare()
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    monitor = RigMonitor('sedan_test_monitor', context=context)
    executor.add_node(monitor)
    prefix = prefix_cycle(scratch / 'udds_prefix.csv', PREFIX_S)
    try:
        return [run_sedan(params_file=SEDAN_YAML, out_dir=scratch / f'run{i}', context=context,
                          monitor=monitor, executor=executor, timeout_s=300, overrides=overrides)
                for i, overrides in enumerate([None, {'cycle_file': str(prefix)}])]
    finally:
        executor.shutdown()
        rclpy.try_shutdown(context=context)


if __name__ == '__main__':
    runs = two_runs(Path(tempfile.mkdtemp(prefix='rbla_sedan_')))
    Path(sys.argv[1]).write_bytes(pickle.dumps(runs))
