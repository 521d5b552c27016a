"""rig_demo: the benchtop HIL demo: plant and controller as two processes over real DDS.

For each spring, ``plant_emulator`` and ``mode_controller`` run as separate processes.  The rig
is cranked in the brake gear until the controller stops at the spring limit, held in idle, then
let go in the launch gear until the spring is empty.  A monitor node records joint_states and the
gear topics; the demo prints the energy summary and writes the Fig. 10 plot.

With ``--can MODE`` the plant and the controller are in two ROS domains and only a CAN bus joins
them (the HIL topology, plant ⇄ bus ⇄ can_bridge ⇄ mode_controller): ``plant_emulator`` puts the
rig's frames on the bus itself, as the rig's firmware would, and ``mode_controller`` +
``can_bridge side:=controller`` (and the monitor and logger) are on the other domain.  MODE is
``virtual`` (plant and bridge in one ``can_hop`` process on a python-can virtual bus),
``udp_multicast`` (the demo re-runs itself in a network namespace of its own) or ``socketcan``
(``--can-channel``, vcan0 by default, on a rig PC).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import os
from pathlib import Path
import subprocess
import sys
import time

from rclpy.context import Context
from rclpy.executors import Executor

from rbla_ros import graph
from rbla_ros.apps.monitor import monitor_session, RigMonitor, spin_until
from rbla_ros.apps.processes import (
    EXECUTABLES,
    LIVE_PORT,
    netns_command,
    NETNS_MARK,
    netns_unavailable,
    new_bag_path,
    node_command,
    NodeProcess,
    start_live_view,
    summaries,
)
from rbla_ros.control.realtime import PRIORITIES
from rbla_ros.errors import ConfigError
from rbla_ros.evaluation.analysis import (
    brake_torque_line,
    RigRecording,
    RigSummary,
    summarize,
    TorqueLine,
)
from rbla_ros.nodes.common import AS_THE_PROCESS, prepare_environment
from rbla_ros.params.paths import config_file
from rbla_ros.params.specs import build_profile, build_rig, load_params_file, PLANT_PARAMS

#: The three springs of the §6 tests [N/mm].
PAPER_SPRINGS = (0.36, 0.72, 1.44)
#: Seconds allowed for discovery and start-up before the profile must be running.
STARTUP_TIMEOUT_S = 30.0
#: --can modes, and the default channel of each.
CAN_MODES = {'virtual': 'rbla_can_hop', 'udp_multicast': '239.74.163.2', 'socketcan': 'vcan0'}


@dataclass(frozen=True)
class CanHop:
    """The CAN hop between the plant's ROS domain and the controller's."""

    mode: str
    channel: str
    rig_domain: int

    @staticmethod
    def for_here(mode: str, channel: str | None) -> CanHop:
        """The hop with the rig on the domain after this process's ROS_DOMAIN_ID."""
        here = int(os.environ.get('ROS_DOMAIN_ID', '0'))
        return CanHop(mode, channel or CAN_MODES[mode], (here + 1) % 100)

    def processes(self, out_dir: Path, tag: str, *, params_file: str,
                  plant_overrides: dict[str, object]) -> list[NodeProcess]:
        """The emulated rig on the bus and the controller-side bridge.

        ``virtual``: one ``can_hop`` process runs both (the virtual bus is in-process).
        Otherwise ``plant_emulator`` puts its frames on the bus itself (``can_interface``), on
        the rig's domain, and a ``can_bridge`` process is the controller side.
        """
        here = int(os.environ.get('ROS_DOMAIN_ID', '0'))
        if self.mode == 'virtual':
            ros_args = node_command('plant_emulator', params_file=params_file,
                                    overrides=plant_overrides, scratch_dir=out_dir / tag)
            argv = [sys.executable, '-m', EXECUTABLES['can_hop'], '--rig-domain',
                    str(self.rig_domain), '--controller-domain', str(here),
                    '--channel', self.channel, '--start-subscribers',
                    str(plant_overrides.get('start_subscribers', 1)),
                    '--'] + ros_args[ros_args.index('--ros-args'):]
            return [NodeProcess(argv, log_path=out_dir / f'{tag}_can_hop.log')]
        bus = {'interface': self.mode, 'channel': self.channel}
        readers = {'start_subscribers': plant_overrides.get('start_subscribers', 1)}
        bridge = NodeProcess(node_command('can_bridge', overrides={'side': 'controller', **bus,
                                                                   **readers},
                                          scratch_dir=out_dir / tag / 'controller'),
                             log_path=out_dir / f'{tag}_can_bridge_controller.log')
        plant_argv = node_command('plant_emulator', params_file=params_file, overrides={
            **plant_overrides, 'can_interface': self.mode, 'can_channel': self.channel},
            scratch_dir=out_dir / tag)
        plant = NodeProcess(plant_argv, log_path=out_dir / f'{tag}_plant_emulator.log',
                            env={'ROS_DOMAIN_ID': str(self.rig_domain)})
        return [bridge, plant]


#: Per process (its log's name): CPU seconds, wall seconds, and what its nodes summarised.
Processes = list[tuple[str, float, float, dict[str, dict[str, str]]]]


@dataclass(frozen=True)
class SpringRun:
    """What one spring's run produced."""

    stiffness_n_per_mm: float
    drag_nm: float
    summary: RigSummary
    line: TorqueLine
    predicted_slope: float
    gear_events: list[tuple[float, int]]
    engaged_events: list[tuple[float, int]]
    samples: int
    recording: RigRecording
    processes: Processes


def node_figures(processes: Processes) -> dict[str, dict[str, str]]:
    """What each node summarised, by node name, whichever process it ran in."""
    return {name: values for *_, found in processes for name, values in found.items()}


class IncompleteRunError(RuntimeError):
    """A run whose recording lacks a phase that its figures need (no launch, say).

    A controller that idled on every stale trip may never have launched.  The nodes' own
    figures (``processes``, as in SpringRun) are kept, and the message gives their timing.
    """

    def __init__(self, stiffness: float, why: str, processes: Processes) -> None:
        self.processes = processes
        self.nodes = node_figures(processes)
        super().__init__(f'spring k = {stiffness:g} N/mm: {why}; the nodes said:\n'
                         + '\n'.join(timing_lines(self.nodes)))


def run_spring(stiffness: float, *, params_file: str, out_dir: Path,
               context: Context, monitor: RigMonitor, executor: Executor,
               extra: dict[str, object] | None = None, bag: Path | None = None,
               hop: CanHop | None = None,
               controller_extra: dict[str, object] | None = None) -> SpringRun:
    """Run the brake-hold-launch profile once with one spring and analyse it.

    With ``bag``, an ``mcap_logger`` records the whole run there (started first, stopped last).
    With ``hop``, the plant is on the hop's rig domain and only the CAN bridges join it to the
    controller; the monitor and the logger see what the controller sees.

    Raises:
        RuntimeError: if a node fails to start or exits early, with its log.

    """
    overrides: dict[str, object] = {'spring_stiffness_n_per_mm': stiffness}
    overrides.update(extra or {})
    plant_values = load_params_file(params_file, 'plant_emulator', PLANT_PARAMS)
    plant_values.update(overrides)  # type: ignore[arg-type]
    config = build_rig(plant_values)
    duration = build_profile(plant_values).duration_s
    # The last spring's nodes must have left the graph, or the new plant would count their
    # readers as its start_subscribers and start before this run's monitor and logger listen.
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and (monitor.count_publishers(graph.JOINT_STATES)
                                           or monitor.count_subscribers(graph.JOINT_STATES) > 1):
        executor.spin_once(timeout_sec=0.05)
    # Take what the last plant left queued before forgetting it: a stale sample taken after
    # reset() would start this run's span early and cut the run short.
    quiet = time.monotonic() + 0.3
    while time.monotonic() < quiet:
        executor.spin_once(timeout_sec=0.05)
    monitor.reset()
    tag = f'k{stiffness:g}'.replace('.', 'p')
    logger = (None if bag is None else NodeProcess(
        node_command('mcap_logger', overrides={'output': str(bag)}, scratch_dir=out_dir / tag),
        log_path=out_dir / f'{tag}_mcap_logger.log'))
    controller = NodeProcess(node_command('mode_controller', params_file=params_file,
                                          overrides={**overrides, **(controller_extra or {})},
                                          scratch_dir=out_dir / tag),
                             log_path=out_dir / f'{tag}_mode_controller.log')
    # The controller's first (latched) gear reaches the monitor before the plant exists, so the
    # run's gear history starts with it even when discovery is slow.
    heard = time.monotonic() + STARTUP_TIMEOUT_S
    while not monitor.gear_commands and time.monotonic() < heard and controller.alive():
        executor.spin_once(timeout_sec=0.05)
    # Its joint_states readers: the controller, the monitor and the logger.  Over CAN the plant
    # waits for the first gear command, which the controller-side bridge holds back until as
    # many readers are matched to its joint_states.
    readers = 2 if bag is None else 3
    plant_overrides = {**overrides, 'wait_for_controller': True, 'start_subscribers': readers}
    if hop is None:
        rig_side = [NodeProcess(node_command('plant_emulator', params_file=params_file,
                                             overrides=plant_overrides,
                                             scratch_dir=out_dir / tag),
                                log_path=out_dir / f'{tag}_plant_emulator.log')]
    else:
        rig_side = hop.processes(out_dir, tag, params_file=params_file,
                                 plant_overrides=plant_overrides)
    nodes = [controller] + rig_side
    try:
        spin_until(executor, context, nodes, monitor,
                   lambda: monitor.rows[-1][0] - monitor.rows[0][0] >= duration + 0.25,
                   startup_timeout_s=STARTUP_TIMEOUT_S, timeout_s=10 * duration + 60)
    finally:
        everyone = nodes + ([logger] if logger else [])
        usage = [(p.log_path.stem.removeprefix(f'{tag}_'), p.cpu_seconds(),
                  time.monotonic() - p.started_s) for p in everyone]
        codes = tuple(p.close() for p in nodes) + (logger.close() if logger else 0,)
    figures = [(name, cpu, wall, summaries(p.log()))
               for (name, cpu, wall), p in zip(usage, everyone, strict=True)]
    if any(codes):
        raise RuntimeError(f'a node exited with {codes}:\n'
                           + '\n'.join(p.log() for p in nodes + ([logger] if logger else [])))
    rec = monitor.recording()
    g = config.transmission.spring_rate(config.transmission.brake_gear)
    try:
        summary, line = summarize(rec, config), brake_torque_line(rec)
    except ValueError as err:
        raise IncompleteRunError(stiffness, str(err), figures) from None
    return SpringRun(stiffness, config.drag_torque_nm, summary, line,
                     config.spring.torsional_stiffness_nm_per_rad * g * g,
                     list(monitor.gear_commands), list(monitor.engaged), len(rec.t_s), rec,
                     figures)


def timing_lines(nodes: dict[str, dict[str, str]]) -> list[str]:
    """The run's timing as its nodes summarised it: the plant's, the stale trips, scheduling."""
    plant = nodes.get('plant_emulator', {})
    control = nodes.get('mode_controller', {})
    lines = [f'  plant timing:   {plant.get("missed_deadlines", "?")} missed deadlines '
             f'({plant.get("host_missed_deadlines", "?")} the host\'s), '
             f'{plant.get("skipped_steps", "?")} skipped steps, period error p99 '
             f'{plant.get("period_error_p99_us", "?")} us '
             f'(max {plant.get("period_error_max_us", "?")}); host steal '
             f'{plant.get("host_steal_ms", "?")} ms',
             f'  stale trips:    {control.get("stale_streams", "?")} stale stream (plant or bus '
             f'late), {control.get("own_overruns", "?")} own overrun (controller late), '
             f'{control.get("host_stalls", "?")} host stall (hypervisor); '
             f'{control.get("drained_backlogs", "?")} drained backlogs']
    lines += [f'  scheduling:     {name:<24} {values["scheduling"]}'
              + ''.join(f' ({what} thread {values[key]})' for what, key in
                        (('receive', 'receive_thread_scheduling'),
                         ('executor', 'executor_thread_scheduling'))
                        if values.get(key, AS_THE_PROCESS) != AS_THE_PROCESS)
              for name, values in sorted(nodes.items()) if 'scheduling' in values]
    return lines


def print_run(run: SpringRun, t0: float) -> None:
    """The per-spring summary."""
    s = run.summary
    print(f'\n=== spring k = {run.stiffness_n_per_mm:g} N/mm  '
          f'({run.samples} joint_states samples)')
    print(f'  operator work while braking   {s.operator_work_brake_j:9.2f} J')
    print(f'  energy stored (1/2 k x^2)     {s.stored_j:9.2f} J   at spool angle '
          f'{s.peak_spring_angle_rad:.3f} rad')
    print(f'  spring energy released        {s.released_j:9.2f} J   '
          f'({100 * s.spring_efficiency:.1f}% of stored)')
    print(f'  axle kinetic-energy gain      {s.kinetic_gain_j:9.2f} J')
    print(f'  drag work during launch       {s.drag_work_launch_j:9.2f} J   '
          f'(balance error {100 * s.balance_error:+.3f}%)')
    print(f'  round-trip efficiency w/ drag {100 * s.round_trip:9.1f} %   '
          '(axle KE gained in launch / operator work in brake)')
    print(f'  Fig. 10 slope                 {run.line.slope_nm_per_rad:9.5f} N·m/rad '
          f'(Eq. 5: {run.predicted_slope:.5f}), offset {run.line.offset_nm:.3f} N·m')
    names = {0: 'brake', 1: 'idle', 2: 'launch'}
    commanded = ', '.join(f'{t - t0:.3f} s {names.get(g, g)}' for t, g in run.gear_events)
    engaged = ', '.join(f'{t - t0:.3f} s {names.get(g, g)}' for t, g in run.engaged_events)
    print(f'  gear commanded: {commanded}')
    print(f'  gear engaged:   {engaged}')
    print_health(run)


def print_health(run: SpringRun) -> None:
    """Stale trips by cause, deadline misses, the scheduling obtained and each process's CPU."""
    for line in timing_lines(node_figures(run.processes)):
        print(line)
    shares = [(name, 100 * cpu / max(wall, 1e-9)) for name, cpu, wall, _ in run.processes]
    print('  CPU (of one core, start-up included): '
          + ', '.join(f'{name} {share:.0f}%' for name, share in shares)
          + f'; all {sum(share for _, share in shares):.0f}%')


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rbla_ros rig_demo``."""
    parser = argparse.ArgumentParser(prog='rig_demo', description=__doc__.splitlines()[0])
    parser.add_argument('--params-file', default=None,
                        help='ROS 2 params file (default: the installed config/rig.yaml)')
    parser.add_argument('--springs', default=','.join(str(k) for k in PAPER_SPRINGS),
                        help='comma-separated spring stiffnesses [N/mm] (default: %(default)s)')
    parser.add_argument('--out', default='out/rig_demo', help='output folder for logs and plot')
    parser.add_argument('--no-bag', action='store_true',
                        help='do not record the runs (default: one bag per spring in OUT/bags)')
    parser.add_argument('--can', choices=sorted(CAN_MODES), default=None,
                        help='HIL topology: plant and controller on two ROS domains, joined '
                             'only by CAN of this kind (default: a direct topic link)')
    parser.add_argument('--can-channel', default=None,
                        help='CAN channel (defaults: ' + ', '.join(
                            f'{m} {c}' for m, c in CAN_MODES.items()) + ')')
    parser.add_argument('--live', action='store_true',
                        help='also serve the runs live to Foxglove (live_view, docs/live-view.md)')
    parser.add_argument('--live-port', type=int, default=LIVE_PORT,
                        help="the live view's port on 127.0.0.1 (default: %(default)s)")
    args = parser.parse_args(argv)
    dds = prepare_environment()
    if args.can == 'udp_multicast' and os.environ.get(NETNS_MARK) != '1':
        # udp_multicast between processes only inside a namespace of our own (ROS-ON-PIP.md).
        reason = netns_unavailable()
        if reason:
            print(f'rig_demo: --can udp_multicast needs a network namespace: {reason}; '
                  'use --can virtual', file=sys.stderr)
            return 2
        again = sys.argv[1:] if argv is None else argv
        command = netns_command([sys.executable, '-m', 'rbla_ros.apps.rig_demo', *again])
        print('rig_demo: re-running in a new network namespace for udp_multicast', flush=True)
        return subprocess.run(command, env=dict(os.environ, **{NETNS_MARK: '1'})).returncode
    hop = None if args.can is None else CanHop.for_here(args.can, args.can_channel)
    try:
        params_file = args.params_file or str(config_file('rig.yaml'))
        springs = [float(k) for k in args.springs.split(',') if k.strip()]
    except (ConfigError, ValueError) as err:
        print(f'rig_demo: {err}', file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f'rig_demo: params {params_file}, ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}; '
          f'DDS: {dds.describe()}')
    if hop is not None:
        print(f'rig_demo: over CAN ({hop.mode}, channel {hop.channel}): plant on '
              f'ROS_DOMAIN_ID={hop.rig_domain}, no direct topic link to the controller')
    runs = []
    live = start_live_view(out, args.live_port) if args.live else None
    try:
        with monitor_session('rig_monitor', realtime_priority=PRIORITIES['monitor']) as (
                context, monitor, executor):
            for k in springs:
                print(f'running spring k = {k:g} N/mm ...', flush=True)
                t0 = time.time()
                bag = None if args.no_bag else new_bag_path(out / 'bags', f'rig_k{k:g}')
                run = run_spring(k, params_file=params_file, out_dir=out, context=context,
                                 monitor=monitor, executor=executor, bag=bag, hop=hop)
                # Times from the plant's first sample (t = 0 of the run; the plant waits for
                # the monitor, so the monitor has it).
                print_run(run, float(run.recording.t_s[0]) if len(run.recording.t_s) else t0)
                if bag is not None:
                    print(f'  recorded: {bag}/ (rbla_bag info {bag})')
                runs.append(run)
    except (RuntimeError, ValueError, ConfigError) as err:
        print(f'rig_demo: {err}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        if live is not None:
            live.close()
    from rbla_ros.evaluation.plots import fig10

    png = fig10([(f'k = {r.stiffness_n_per_mm:g} N/mm', r.line, r.predicted_slope, r.drag_nm)
                 for r in runs], out / 'fig10_brake_torque.png',
               transport='DDS' if hop is None else f'CAN ({hop.mode})')
    print(f'\nplot: {png}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
