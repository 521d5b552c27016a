"""sedan_demo: the §5 sedan on the EPA city cycle, plant and controller in lockstep over DDS.

``plant_emulator`` (timing: lockstep, the /clock source) and ``mode_controller`` (use_sim_time,
lockstep) run as two processes on ``config/sedan.yaml``.  A monitor records joint_states and the
energy account; the demo prints E (Eq. 19), the spring energy returned, the fuel economy of
Eq. (30) for eta0 = 27.4 mpg and the real-time factor, and plots speed, spring angle and gear
over the cycle as in Fig. 7.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import os
from pathlib import Path
import sys

from rclpy.context import Context
from rclpy.executors import Executor

from rbla_ros.apps.monitor import monitor_session, RigMonitor, spin_until
from rbla_ros.apps.processes import new_bag_path, node_command, NodeProcess
from rbla_ros.errors import ConfigError
from rbla_ros.evaluation.analysis import RigRecording
from rbla_ros.nodes.common import prepare_environment
from rbla_ros.params.paths import config_file
from rbla_ros.params.specs import build_vehicle, load_params_file, plant_specs

#: The paper's city fuel economy without the RBLA [mpg] (§5).
ETA0_MPG = 27.4
STARTUP_TIMEOUT_S = 30.0


@dataclass(frozen=True)
class SedanRun:
    """What one lockstep cycle produced."""

    recording: RigRecording
    energy: dict[str, float]
    cycle_energy_j: float
    wall_s: float
    model_s: float
    wheel_radius_m: float


def run_sedan(*, params_file: str, out_dir: Path, context: Context, monitor: RigMonitor,
              executor: Executor, overrides: dict[str, object] | None = None,
              timeout_s: float = 600.0, bag: Path | None = None) -> SedanRun:
    """Drive the whole cycle once in lockstep and collect the results.

    With ``bag``, an ``mcap_logger`` on sim time records the run there.  The plant then waits
    for three joint_states readers (controller, monitor, logger), so the bag starts at t = 0.

    Raises:
        RuntimeError: if a node fails or the cycle does not complete in ``timeout_s``.

    """
    plant_values = load_params_file(params_file, 'plant_emulator', plant_specs('sedan'))
    plant_values.update(overrides or {})  # type: ignore[arg-type]
    config = build_vehicle(plant_values)
    assert config.cycle is not None
    end_s = float(config.cycle.t_s[-1])
    monitor.reset()
    logger = (None if bag is None else NodeProcess(
        node_command('mcap_logger', overrides={'output': str(bag), 'use_sim_time': True},
                     scratch_dir=out_dir / 'logger'),
        log_path=out_dir / 'mcap_logger.log'))
    controller = NodeProcess(
        node_command('mode_controller', params_file=params_file,
                     overrides={'use_sim_time': True, **(overrides or {})},
                     scratch_dir=out_dir / 'controller'),
        log_path=out_dir / 'mode_controller.log')
    plant = NodeProcess(node_command('plant_emulator', params_file=params_file,
                                     overrides={'start_subscribers': 2 if bag is None else 3,
                                                **(overrides or {})},
                                     scratch_dir=out_dir / 'plant'),
                        log_path=out_dir / 'plant_emulator.log')
    try:
        wall = spin_until(executor, context, [controller, plant], monitor,
                          lambda: (monitor.last_stamp_s or 0.0) >= end_s - 1e-6
                          and bool(monitor.energy),
                          startup_timeout_s=STARTUP_TIMEOUT_S, timeout_s=timeout_s)
        for _ in range(20):  # let the last energy account arrive
            executor.spin_once(timeout_sec=0.01)
    finally:
        codes = (plant.close(), controller.close(), logger.close() if logger else 0)
    if any(codes):
        raise RuntimeError(f'a node exited with {codes}:\n{plant.log()}\n{controller.log()}'
                           + (f'\n{logger.log()}' if logger else ''))
    return SedanRun(monitor.recording(), dict(monitor.energy),
                    config.cycle.positive_kinetic_energy(config.mass_kg), wall, end_s,
                    config.wheel_radius_m)


def summary_lines(run: SedanRun) -> list[str]:
    """The demo's printed summary."""
    e = run.energy
    cycle_e = e.get('cycle_positive_ke_j', float('nan'))
    returned = e.get('spring_delivered_j', float('nan'))
    eta = ETA0_MPG * (1.0 + returned / cycle_e)
    return [
        f'E, energy the cycle needs (Eq. 19)  {cycle_e / 1e3:10.2f} kJ   (from the trace: '
        f'{run.cycle_energy_j / 1e3:.2f} kJ)',
        f'spring energy absorbed in RB        {e.get("spring_absorbed_j", 0) / 1e3:10.2f} kJ',
        f'spring energy returned in LA (E_L)  {returned / 1e3:10.2f} kJ   '
        f'({100 * returned / cycle_e:.2f}% of E)',
        f'left in the spring at the end       {e.get("spring_stored_j", 0) / 1e3:10.2f} kJ',
        f'engine / brake work                 {e.get("engine_j", 0) / 1e6:10.3f} / '
        f'{e.get("brake_j", 0) / 1e6:.3f} MJ',
        f'fuel economy, Eq. (30)              {ETA0_MPG:.1f} -> {eta:.2f} mpg '
        f'({100 * (eta / ETA0_MPG - 1):+.2f}%)',
        f'real-time factor                    {run.model_s / run.wall_s:10.1f} x   '
        f'({run.model_s:.0f} s of cycle in {run.wall_s:.1f} s wall)',
    ]


def cycle_prefix(path: Path, seconds: int) -> Path:
    """Write the first ``seconds`` of the packaged UDDS to ``path`` (its header kept)."""
    from rbla_ros.model.cycle import UDDS_PATH

    lines = UDDS_PATH.read_text(encoding='utf-8').splitlines()
    comments = [line for line in lines if line.startswith('#')]
    rows = [line for line in lines if line and not line.startswith('#')]
    path.write_text('\n'.join(comments + [f'# first {seconds} s only'] + rows[:seconds + 2])
                    + '\n', encoding='utf-8')
    return path


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rbla_ros sedan_demo``."""
    parser = argparse.ArgumentParser(prog='sedan_demo', description=__doc__.splitlines()[0])
    parser.add_argument('--params-file', default=None,
                        help='ROS 2 params file (default: the installed config/sedan.yaml)')
    parser.add_argument('--out', default='out/sedan_demo', help='output folder')
    parser.add_argument('--seconds', type=int, default=0,
                        help='drive only the first SECONDS of the UDDS (default: all of it)')
    parser.add_argument('--no-bag', action='store_true',
                        help='do not record the run (default: a bag in OUT/bags)')
    args = parser.parse_args(argv)
    prepare_environment()
    try:
        params_file = args.params_file or str(config_file('sedan.yaml'))
    except ConfigError as err:
        print(f'sedan_demo: {err}', file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    overrides: dict[str, object] = {}
    if args.seconds > 0:
        overrides['cycle_file'] = str(cycle_prefix(out / f'udds_{args.seconds}s.csv',
                                                   args.seconds))
    bag = None if args.no_bag else new_bag_path(
        out / 'bags', f'sedan_udds_{args.seconds}s' if args.seconds else 'sedan_udds')
    print(f'sedan_demo: params {params_file}, ROS_DOMAIN_ID='
          f'{os.environ.get("ROS_DOMAIN_ID", "0")}; driving the UDDS in lockstep ...', flush=True)
    try:
        with monitor_session('sedan_monitor') as (context, monitor, executor):
            run = run_sedan(params_file=params_file, out_dir=out, context=context,
                            monitor=monitor, executor=executor, overrides=overrides, bag=bag)
    except (RuntimeError, ValueError, ConfigError) as err:
        print(f'sedan_demo: {err}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    print('\n'.join(summary_lines(run)))
    if bag is not None:
        print(f'recorded: {bag}/ (rbla_bag info {bag})')
    from rbla_ros.evaluation.plots import fig7

    png = fig7(run.recording, run.wheel_radius_m, out / 'fig7_udds.png')
    print(f'plot: {png}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
