"""CPU budget of the HIL graph per topology, logger and monitor included, against bare baselines.

    python bench/bench_hil_cpu.py [SECONDS=60] [live | RATE_HZ]

A RATE_HZ (1000, 500, 200, ...: a whole number of milliseconds a sample) runs only that rate's
baselines and its ``can udp_multicast`` graph (at 200 Hz the ``direct`` one too), then the
targets.  ``live`` runs only the live view's rows: the direct graph, and the same with
``live_view`` and Foxglove's own client (test/live_client, Node) watching every topic of the rig
layout, twice each, interleaved.  Target: the live view at <= 10% of one core at the default
rates.

Run as root (or with CAP_SYS_ADMIN): the script re-runs itself in a network namespace of its
own for the udp_multicast topologies (ROS-ON-PIP.md).

Each configuration runs the rig plant on its looping operator profile for SECONDS (after a
start-up that is not counted) with ``mode_controller``, ``mcap_logger`` recording every topic,
and a monitor (a subscriber of joint_states on the EventsExecutor, as rbla_ros.apps.monitor;
bench/null_subscriber.py), each its own process:

* ``direct``: plant_emulator publishes joint_states and demand over DDS;
* ``can virtual``: plant_emulator on its own CAN port and the controller-side bridge in one
  ``can_hop`` process (python-can virtual bus);
* ``can udp_multicast``: plant_emulator on its own CAN port and ``can_bridge`` as processes;
* the same at a 1 kHz sensor rate (publish_rate_hz 1000, RigState every 1 ms): the cost of
  1 kHz sensing;
* ``before``: the topology and rates this issue started from, on today's code: 1 kHz sensing,
  no real-time scheduling, and the plant as a ROS node behind a rig-side ``can_bridge``.

Reported per process: CPU share of one core and CPU per sensor sample [us]; per configuration:
the whole graph's share of one core and of the machine, the controller's stale trips by cause,
and the plant's deadline misses (from /diagnostics).  The baselines, in the same run and at the
same rate: a bare rclpy pair (a JointState publisher that sleeps to each sample's time, and
bench/echo_node.py answering each, on the default executor and on the EventsExecutor) and a
bare python-can loop (4 prepacked frames a sample sent and received on one bus, no ROS, no
cantools).  Targets, printed at the end as ratios of this run's own rows: the default HIL graph
(``can udp_multicast`` at 200 Hz) at <= 30% of one core, the 1 kHz sensing graph at <= 80% with
no stale trip and no deadline miss, each node <= 1.5x the bare pair's CPU a sample at its rate,
and the bridge <= 2x the bare python-can loop plus one rclpy publish (the CPU of one
``publish()`` call in the bare pair's publisher thread, the smaller of its two runs).
"""

from __future__ import annotations

from collections.abc import Callable
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

from common import DDS, dds_setup, DDS_SETUPS, free_port, in_own_netns, layout_topics, ROOT
from common import DiagnosticsReader as Diagnostics

GROUP = '239.74.163.11'
SAMPLE_FRAMES = 4
#: The live view's client: Foxglove's own (test/live_client), not counted in the graph.
CLIENT = 'client (Foxglove, node)'


def cpu_s(pid: int) -> float:
    """CPU of ``pid`` and its children [s] (the wall-time plant's rig is a child); 0 once gone."""
    from rbla_ros.apps.processes import process_cpu_seconds

    return process_cpu_seconds(pid)


def graph(config: str, rate_hz: float, out: Path, seconds: float,
          on_start: Callable[[dict[str, int]], None] | None = None) -> dict[str, object]:
    """Run one configuration; its figures.

    ``on_start`` gets each process's pid by name when the counted window starts (a profiler).
    """
    from rbla_ros.apps.processes import node_command, NodeProcess
    from rbla_ros.apps.rig_demo import CanHop

    rig_yaml = str(ROOT / 'config' / 'rig.yaml')
    here = int(os.environ['ROS_DOMAIN_ID'])
    before = config == 'before'
    rt = {'realtime_priority': 0} if before else {}
    plant_overrides: dict[str, object] = {
        'profile.loop': True, 'publish_rate_hz': rate_hz, 'wait_for_controller': True,
        'start_subscribers': 3, 'diagnostics_period_s': 0.5, **rt}
    live = config.endswith(' + live')
    config = config.removesuffix(' + live')
    tag = out / (config.replace(' ', '_') + ('_live' if live else '')) / f'{rate_hz:g}'
    procs: dict[str, NodeProcess] = {}
    if live:  # the live view, and Foxglove's own client watching every topic of the layout
        port = free_port()
        procs['live_view'] = NodeProcess(node_command(
            'live_view', overrides={'port': port}, scratch_dir=tag), log_path=tag / 'live.log')
        procs[CLIENT] = NodeProcess(
            ['node', str(ROOT / 'test' / 'live_client' / 'client.js'),
             '--url', f'ws://127.0.0.1:{port}', '--topics', ','.join(layout_topics()),
             '--seconds', str(seconds + 120), '--out', str(tag / 'decoded.json')],
            log_path=tag / 'client.log')
    procs['mode_controller'] = NodeProcess(node_command(
        'mode_controller', params_file=rig_yaml,
        overrides={'diagnostics_period_s': 0.5, **rt}, scratch_dir=tag),
        log_path=tag / 'controller.log')
    procs['mcap_logger'] = NodeProcess(node_command(
        'mcap_logger', overrides={'output': str(tag / 'bag'), **rt}, scratch_dir=tag),
        log_path=tag / 'logger.log')
    procs['monitor'] = NodeProcess([sys.executable, str(ROOT / 'bench' / 'null_subscriber.py'),
                                    '--events', 'joint_state', 'joint_states'],
                                   log_path=tag / 'monitor.log')
    rig_domain = here
    if config == 'direct':
        procs['plant_emulator'] = NodeProcess(node_command(
            'plant_emulator', params_file=rig_yaml, overrides=plant_overrides,
            scratch_dir=tag), log_path=tag / 'plant.log')
    elif before:
        rig_domain = (here + 1) % 100
        bus = {'interface': 'udp_multicast', 'channel': GROUP, **rt}
        rig_env = {'ROS_DOMAIN_ID': str(rig_domain)}
        procs['can_bridge (controller)'] = NodeProcess(node_command(
            'can_bridge', overrides={'side': 'controller', **bus}, scratch_dir=tag / 'c'),
            log_path=tag / 'bridge_c.log')
        procs['can_bridge (rig)'] = NodeProcess(node_command(
            'can_bridge', overrides={'side': 'rig', **bus}, scratch_dir=tag / 'r'),
            log_path=tag / 'bridge_r.log', env=rig_env)
        procs['plant_emulator'] = NodeProcess(node_command(
            'plant_emulator', params_file=rig_yaml,
            overrides={**plant_overrides, 'wait_for_controller': False,
                       'start_subscribers': 1, 'commander': '/can_bridge'}, scratch_dir=tag),
            log_path=tag / 'plant.log', env=rig_env)
    else:
        mode = config.split()[1]
        hop = CanHop.for_here(mode, GROUP if mode == 'udp_multicast' else None)
        rig_domain = hop.rig_domain
        if rate_hz != 200.0:
            # The RigState cycle follows the sensor rate: a DBC copy with its GenMsgCycleTime.
            dbc = tag / 'rig.dbc'
            tag.mkdir(parents=True, exist_ok=True)
            text = (ROOT / 'config' / 'rbla_rig.dbc').read_text(encoding='utf-8')
            for frame in (256, 257, 258, 259):
                text = text.replace(f'BA_ "GenMsgCycleTime" BO_ {frame} 5;',
                                    f'BA_ "GenMsgCycleTime" BO_ {frame} '
                                    f'{round(1000 / rate_hz)};')
            dbc.write_text(text, encoding='utf-8')
            plant_overrides['dbc_file'] = str(dbc)
        for p in hop.processes(tag, 'hop', params_file=rig_yaml,
                               plant_overrides=plant_overrides):
            procs[p.log_path.stem.removeprefix('hop_')] = p
    controller_diag = Diagnostics(here)
    rig_diag = controller_diag if rig_domain == here else Diagnostics(rig_domain)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            controller_diag.spin(0.2)
            if rig_diag is not controller_diag:
                rig_diag.spin(0.05)
            if int(controller_diag.find('mode_controller').get('samples', 0)) > 0:
                break
        else:
            raise RuntimeError(f'{config}: no samples reached the controller:\n'
                               + '\n'.join(p.log()[-2000:] for p in procs.values()))
        controller_diag.spin(2.0)  # start-up is not counted
        at_start = {**rig_diag.find('plant_emulator'), **controller_diag.find('mode_controller')}
        samples0 = int(controller_diag.find('mode_controller').get('samples', 0))
        cpu0 = {name: cpu_s(p.process.pid) for name, p in procs.items()}
        if on_start is not None:
            on_start({name: p.process.pid for name, p in procs.items()})
        t0 = time.monotonic()
        end = t0 + seconds
        while time.monotonic() < end:
            controller_diag.spin(0.2)
            if rig_diag is not controller_diag:
                rig_diag.spin(0.05)
        wall = time.monotonic() - t0
        cpu = {name: cpu_s(p.process.pid) - cpu0[name] for name, p in procs.items()}
        control = controller_diag.find('mode_controller')
        plant = rig_diag.find('plant_emulator')
        samples = int(control.get('samples', 0)) - samples0

        def during(values: dict[str, str], key: str) -> str:
            try:
                return f'{int(values[key]) - int(at_start.get(key, 0))} ({values[key]} total)'
            except (KeyError, ValueError):
                return '?'

    finally:
        for p in procs.values():
            p.close()
        if rig_diag is not controller_diag:
            rig_diag.close()
        controller_diag.close()
    return {'cpu': cpu, 'wall': wall, 'samples': samples,
            'stale_streams': during(control, 'stale_streams'),
            'own_overruns': during(control, 'own_overruns'),
            'missed_deadlines': during(plant, 'missed_deadlines'),
            'host_missed': during(plant, 'host_missed_deadlines'),
            'gc': f'plant {plant.get("gc_pauses", "?")}, controller '
                  f'{control.get("gc_pauses", "?")}',
            'scheduling': control.get('scheduling', '?')}


def rclpy_pair(rate_hz: float, out: Path, seconds: float,
               events: bool = False) -> tuple[float, float, float]:
    """The bare rclpy echo pair: (share of one core, the publisher's share alone, the CPU of
    one ``publish()`` call in the publisher's thread [us]).

    ``events``: the echo on rclpy's EventsExecutor (as mode_controller), else the default.
    The bridge's target counts one publish on top of the bare python-can loop.
    """
    bench = ROOT / 'bench'
    echo = subprocess.Popen([sys.executable, str(bench / 'echo_node.py')]
                            + (['--events'] if events else []),
                            stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    # A paced publisher that sleeps to each sample's time (one wake-up a sample, as the plant).
    code = f"""
import time, rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from rbla_ros.nodes.common import prepare_environment, STATE_QOS
prepare_environment()
rclpy.init()
pub = Node('paced_publisher').create_publisher(JointState, 'joint_states', STATE_QOS)
msg = JointState(name=['axle', 'spring', 'handle'], position=[0.0] * 3, velocity=[0.0] * 3,
                 effort=[0.0] * 3)
start, n, inside = time.perf_counter(), 0, 0
while time.perf_counter() - start < {seconds + 4}:
    before = time.thread_time_ns()
    pub.publish(msg)
    inside += time.thread_time_ns() - before
    n += 1
    time.sleep(max(start + n / {rate_hz} - time.perf_counter(), 0.0))
print(inside / n / 1000)
"""
    flood = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE,
                             stderr=subprocess.DEVNULL, text=True)
    time.sleep(3.0)
    pids = (echo.pid, flood.pid)
    cpu0, t0 = {p: cpu_s(p) for p in pids}, time.monotonic()
    time.sleep(seconds)
    cpu1, wall = {p: cpu_s(p) for p in pids}, time.monotonic() - t0
    share = sum(cpu1[p] - cpu0[p] for p in pids) / wall
    publisher_share = (cpu1[flood.pid] - cpu0[flood.pid]) / wall
    publish_us = float(flood.communicate(timeout=60)[0].split()[-1])
    echo.send_signal(signal.SIGINT)
    echo.wait(30)
    return share, publisher_share, publish_us


def bare_can(rate_hz: float, seconds: float, interface: str) -> float:
    """A bare python-can loop at the sample rate (4 frames a sample), its own process: share."""
    code = f"""
import threading, time, can, os, sys
args = dict(interface={interface!r}, channel={(GROUP if interface == 'udp_multicast'
                                              else 'bare_loop')!r})
tx, rx = can.Bus(**args), can.Bus(**args)
frames = [can.Message(arbitration_id=0x100 + i, data=bytes(8), is_extended_id=False)
          for i in range(4)]
stop = False
def receive():
    while not stop:
        rx.recv(timeout=0.05)
threading.Thread(target=receive, daemon=True).start()
start, n = time.perf_counter(), 0
while time.perf_counter() - start < {seconds + 3}:
    for f in frames:
        tx.send(f)
    n += 1
    time.sleep(max(start + n / {rate_hz} - time.perf_counter(), 0.0))
stop = True
"""
    proc = subprocess.Popen([sys.executable, '-c', code])
    time.sleep(2.0)
    cpu0, t0 = cpu_s(proc.pid), time.monotonic()
    time.sleep(seconds)
    share = (cpu_s(proc.pid) - cpu0) / (time.monotonic() - t0)
    proc.wait(60)
    return share


def report(config: str, rate_hz: float, figures: dict[str, object]) -> None:
    cpu: dict[str, float] = figures['cpu']  # type: ignore[assignment]
    wall = float(figures['wall'])  # type: ignore[arg-type]
    samples = max(int(figures['samples']), 1)  # type: ignore[call-overload]
    total = sum(used for name, used in cpu.items() if name != CLIENT) / wall
    print(f'\n{config} at {rate_hz:g} Hz: graph {100 * total:.0f}% of one core '
          f'({50 * total:.0f}% of the machine), {samples} samples at the controller; stale '
          f'trips {figures["stale_streams"]} stream / {figures["own_overruns"]} own overrun; '
          f'plant deadline misses {figures["missed_deadlines"]}, of them the host\'s '
          f'{figures["host_missed"]}; GC {figures["gc"]}; '
          f'controller {figures["scheduling"]}')
    for name, used in sorted(cpu.items(), key=lambda kv: -kv[1]):
        print(f'    {name:<26} {100 * used / wall:5.1f}% of a core  '
              f'{1e6 * used / samples:7.1f} us/sample')


def targets(baselines: dict[float, dict[str, float]],
            graphs: dict[tuple[str, float], dict[str, object]]) -> None:
    """The issue's targets against this run's own baselines: each a ratio and a verdict."""
    def verdict(ok: bool) -> str:
        return 'met' if ok else 'NOT met'

    print('\nTargets (this run):')
    for (config, rate), figures in graphs.items():
        if config not in ('can udp_multicast', 'direct'):
            continue
        base = baselines.get(rate)
        cpu: dict[str, float] = figures['cpu']  # type: ignore[assignment]
        wall = float(figures['wall'])  # type: ignore[arg-type]
        samples = max(int(figures['samples']), 1)  # type: ignore[call-overload]
        total = sum(used for name, used in cpu.items() if name != CLIENT) / wall
        if config == 'can udp_multicast' and rate in (200.0, 1000.0):
            limit = 0.30 if rate == 200.0 else 0.80
            clean = (figures['stale_streams'].startswith('0 ')  # type: ignore[attr-defined]
                     and figures['missed_deadlines'].startswith('0 '))  # type: ignore[attr-defined]
            print(f'  {config} at {rate:g} Hz: graph {100 * total:.0f}% of one core (target '
                  f'{100 * limit:.0f}%), stale trips {figures["stale_streams"]}, deadline '
                  f'misses {figures["missed_deadlines"]} (the host\'s '
                  f'{figures["host_missed"]}): '
                  f'{verdict(total <= limit and (rate == 200.0 or clean))}')
        if base is None:
            continue
        for name, used in sorted(cpu.items(), key=lambda kv: -kv[1]):
            if name in ('monitor', 'mcap_logger', CLIENT):
                continue
            per = 1e6 * used / samples
            if name.startswith('can_bridge'):
                bound = base['can'] + base['publish']
                print(f'  {config} at {rate:g} Hz, {name}: {per:.0f} us = '
                      f'{per / bound:.2f}x (bare python-can {base["can"]:.0f} + one publish '
                      f'{base["publish"]:.0f} us; target 2x): {verdict(per <= 2 * bound)}')
                continue
            print(f'  {config} at {rate:g} Hz, {name}: {per:.0f} us = '
                  f'{per / base["pair"]:.2f}x the default-executor pair ({base["pair"]:.0f} '
                  f'us), {per / base["events pair"]:.2f}x the EventsExecutor pair '
                  f'({base["events pair"]:.0f} us); target 1.5x: '
                  f'{verdict(per <= 1.5 * base["pair"])}')


def baseline_rows(rate: float, out: Path, seconds: float) -> dict[str, float]:
    """The bare rclpy pairs and python-can loops at ``rate``, printed; us a sample by name."""
    figures: dict[str, float] = {}
    for events in (False, True):
        share, publisher, publish_us = rclpy_pair(rate, out, seconds, events)
        figures['events pair' if events else 'pair'] = 1e6 * share / rate
        figures['publish'] = min(figures.get('publish', publish_us), publish_us)
        print(f'  baseline, bare rclpy pair at {rate:g} Hz, echo on the '
              f'{"EventsExecutor" if events else "default executor"}: {100 * share:5.1f}% '
              f'of a core ({1e6 * share / rate:6.1f} us/sample; the publisher alone '
              f'{1e6 * publisher / rate:6.1f}, of it in publish() {publish_us:5.1f})')
    for interface in ('virtual', 'udp_multicast'):
        share = bare_can(rate, seconds, interface)
        if interface == 'udp_multicast':
            figures['can'] = 1e6 * share / rate
        print(f'  baseline, bare python-can {interface:<13} at {rate:g} Hz: '
              f'{100 * share:5.1f}% of a core ({1e6 * share / rate:6.1f} us/sample)')
    return figures


def main() -> int:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 60.0
    only_live = sys.argv[2:3] == ['live']
    try:
        only_rate = float(sys.argv[2]) if sys.argv[2:3] and not only_live else 0.0
    except ValueError:
        print(f'bench_hil_cpu: {sys.argv[2]!r} is neither "live" nor a rate in Hz')
        return 2
    if sys.argv[2:3] and not only_live and (only_rate <= 0.0 or only_rate > 1000.0
                                            or (1000.0 / only_rate) % 1.0):
        print(f'bench_hil_cpu: no graph at {only_rate:g} Hz: the RigState cycle is a whole '
              'number of milliseconds (1000 Hz, 500, 250, 200, ...)')
        return 2
    from rbla_ros.nodes.common import prepare_environment

    outside = in_own_netns('bench_hil_cpu')
    if outside is not None:
        return outside
    prepare_environment()
    out = Path(tempfile.mkdtemp())
    print(f'HIL graph CPU, {seconds:g} s per configuration on {os.cpu_count()} CPUs '
          f'(ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}); logger and monitor included')
    if only_live:  # the live view's row against the same graph without it, side by side
        for config in ('direct', 'direct + live', 'direct', 'direct + live'):
            report(config, 200.0, graph(config, 200.0, out / str(len(os.listdir(out))),
                                        seconds))
            sys.stdout.flush()
        return 0
    # UDP's cost: the bare pair and the default graphs on both.
    for setup in [] if only_rate else DDS_SETUPS:
        with dds_setup(setup):
            share, _, _ = rclpy_pair(200.0, out / setup.split()[0], seconds)
            print(f'  [{setup}] baseline, bare rclpy pair at 200 Hz: {100 * share:5.1f}% of a '
                  f'core ({1e6 * share / 200.0:6.1f} us/sample)')
            for config in ('direct', 'can udp_multicast'):
                print(f'\n[{setup}]', end='')
                report(config, 200.0, graph(config, 200.0, out / setup.split()[0], seconds))
                sys.stdout.flush()
    print(f'\nThe rest on the default, {DDS.describe()}:')
    rates = [only_rate] if only_rate else [200.0, 1000.0]
    baselines = {rate: baseline_rows(rate, out, seconds) for rate in rates}
    graphs: dict[tuple[str, float], dict[str, object]] = {}
    configs = [('direct', 200.0), ('can virtual', 200.0), ('can udp_multicast', 200.0),
               ('can udp_multicast', 1000.0), ('before', 1000.0)]
    if only_rate:
        configs = ([('direct', 200.0)] if only_rate == 200.0 else []) + [
            ('can udp_multicast', only_rate)]
    for config, rate in configs:
        graphs[config, rate] = graph(config, rate, out, seconds)
        report(config, rate, graphs[config, rate])
        sys.stdout.flush()
    targets(baselines, graphs)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
