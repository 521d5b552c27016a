"""Plant loop period at 1 kHz, idle and with a CPU hog on the other core, against create_timer.

Run: .venv/bin/python bench/bench_loop_period.py [seconds=60]

For each load (idle; a busy loop pinned to CPU 1) it runs, pinned to CPU 0, first the plain
rclpy ``create_timer`` baseline (bench/timer_loop.py), then plant_emulator (rig, timing: wall,
its real-time thread on absolute deadlines, waking at 1 kHz with publish_rate_hz 1000),
without and with SCHED_FIFO, then at its default 200 Hz sensor rate, each for ``seconds``.
Each reports |tick interval - period| (p50, p99, max) from every tick; "missed" counts ticks
that came more than one period late
(plant: deadlines it had to catch up; baseline: intervals over 2 ms).  The plant's figures come
from its /diagnostics.  Target: plant p99 <= 50 us, 0 missed.
"""

from __future__ import annotations

from pathlib import Path
import signal
import sys
import tempfile
import time

from common import DiagnosticsReader, hog, pinned, ROOT

from rbla_ros.apps.processes import node_command


def baseline(seconds: float, out: Path) -> str:
    proc = pinned([sys.executable, str(ROOT / 'bench' / 'timer_loop.py')], 0,
                  out / 'timer.log')
    time.sleep(seconds + 1.0)
    proc.send_signal(signal.SIGINT)
    proc.wait(30)
    # The figures are the last line of five numbers (rclpy may log after it at shutdown).
    lines = [ln.split() for ln in (out / 'timer.log').read_text().splitlines()]
    p50, p99, worst, missed, ticks = next(
        f for f in reversed(lines)
        if len(f) == 5 and all(x.replace('.', '', 1).isdigit() for x in f))
    return (f'p50 {float(p50):7.1f} us  p99 {float(p99):7.1f} us  max {float(worst):8.1f} us  '
            f'missed {missed} of {ticks}')


def plant(seconds: float, out: Path, priority: int, rate_hz: float = 1000.0) -> str:
    argv = node_command('plant_emulator', params_file=str(ROOT / 'config' / 'rig.yaml'),
                        overrides={'diagnostics_period_s': 0.5, 'realtime_priority': priority,
                                   'profile.loop': True, 'publish_rate_hz': rate_hz},
                        scratch_dir=out)
    return figures(run_plant(argv, 0, out / 'plant.log', seconds + 1.0))


def run_plant(argv: list[str], cpu: int | None, log: Path, seconds: float,
              others: list[object] | None = None) -> dict[str, str]:
    """Run the plant ``argv`` (pinned to ``cpu``) for ``seconds``, then stop it and ``others``
    (NodeProcess); its last /diagnostics values."""
    reader = DiagnosticsReader()
    proc = pinned(argv, cpu, log)
    try:
        reader.spin(seconds)
        return reader.find('plant_emulator')
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
        for other in others or []:
            other.close()  # type: ignore[attr-defined]
        reader.close()


def figures(d: dict[str, str]) -> str:
    """The period-error line of the plant's /diagnostics values."""
    return (f"p50 {float(d['period_error_p50_us']):7.1f} us  p99 "
            f"{float(d['period_error_p99_us']):7.1f} us  max "
            f"{float(d['period_error_max_us']):8.1f} us  missed {d['missed_deadlines']} of "
            f"{d['period_samples']} (skipped steps {d['skipped_steps']})")


def graph(seconds: float, out: Path, in_process: bool, rate_hz: float) -> str:
    """The rig loop with the HIL graph around it, sensing at ``rate_hz``; the plant's figures."""
    from rbla_ros.apps.processes import NodeProcess

    rig_yaml = str(ROOT / 'config' / 'rig.yaml')
    tag = out / f"{'thread' if in_process else 'process'}_{rate_hz:g}_{time.monotonic_ns()}"
    procs = [NodeProcess(node_command('mode_controller', params_file=rig_yaml, scratch_dir=tag),
                         log_path=tag / 'controller.log'),
             NodeProcess(node_command('mcap_logger', overrides={'output': str(tag / 'bag')},
                                      scratch_dir=tag), log_path=tag / 'logger.log'),
             NodeProcess([sys.executable, str(ROOT / 'bench' / 'null_subscriber.py'),
                          'joint_state', 'joint_states'], log_path=tag / 'monitor.log')]
    plant_argv = node_command('plant_emulator', params_file=rig_yaml, overrides={
        'diagnostics_period_s': 0.5, 'profile.loop': True, 'publish_rate_hz': rate_hz,
        'wait_for_controller': True, 'start_subscribers': 3, 'rig_in_process': in_process},
        scratch_dir=tag)
    d = run_plant(plant_argv, None, tag / 'plant.log', seconds + 3.0, others=list(procs))
    return figures(d)[:-1] + f"; {d.get('rig_process', '?')})"


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 and sys.argv[1][0] != '-' else 60.0
    out = Path(tempfile.mkdtemp())
    if '--graph' in sys.argv:
        print(f'The rig loop (1 kHz steps) with the HIL graph (controller, logger, monitor), '
              f'{seconds:g} s each; |interval - tick period|:')
        for load in ('idle', 'hog on CPU 1'):
            burner = hog(1) if load != 'idle' else None
            try:
                for rate in (200.0, 1000.0):
                    for in_process, name in ((True, 'in-process plant (thread)'),
                                             (False, "rig's own process       ")):
                        print(f'  [{load}] graph at {rate:4.0f} Hz, {name}: '
                              f'{graph(seconds, out, in_process, rate)}', flush=True)
            finally:
                if burner is not None:
                    burner.kill()
                    burner.wait()
        return
    print(f'1 kHz loop, {seconds:g} s each, pinned to CPU 0; |interval - 1 ms|:')
    for load in ('idle', 'hog on CPU 1'):
        burner = hog(1) if load != 'idle' else None
        try:
            print(f'  [{load}] create_timer baseline     : {baseline(seconds, out)}', flush=True)
            print(f'  [{load}] plant_emulator, no RT     : {plant(seconds, out, 0)}', flush=True)
            print(f'  [{load}] plant, SCHED_FIFO 80      : {plant(seconds, out, 80)}', flush=True)
            print(f'  [{load}] plant, FIFO 80, 200 Hz    : '
                  f'{plant(seconds, out, 80, 200.0)} (|interval - 5 ms|)', flush=True)
        finally:
            if burner is not None:
                burner.kill()
                burner.wait()


if __name__ == '__main__':
    main()
