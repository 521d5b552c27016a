"""rbla_hil: run fault scenarios on the emulated rig, check each run offline, report the lot.

    rbla_hil run [SCENARIO.yaml ...] [--out DIR] [--set mode_controller.supervision=false]
    rbla_hil compare RUN_A RUN_B
    rbla_hil list

``run`` takes the installed ``config/scenarios/*.yaml`` by default.  For each scenario it
starts the logger, the controller under test (and, on the CAN topology, the controller-side
``can_bridge``) and the plant with the scenario's faults, as separate processes over real DDS;
the plant ends the run at ``duration_s`` of model time and exits.  The bag is then decoded and
every check evaluated (:mod:`rbla_ros.scenario.checks`), with one progress line per scenario.
Into ``--out`` go, per scenario, the bag, the node logs and the plot, and for the run
``summary.txt`` (the terminal table), ``junit.xml``, ``report.md`` and ``results.json``.  The
exit status is 1 if any check failed.

``--jobs N`` runs N scenarios at once, each in a ROS domain (and on a CAN group) of its own.

``compare`` lists every outcome that changed between two runs' ``results.json`` (two
controller builds run from their own checkouts, or two ``--set`` parameter sets).

CAN scenarios put the rig on ``--can-interface`` (default ``udp_multicast``; ``socketcan`` with
``--can-channel vcan0`` on a rig PC).  With ``udp_multicast`` the runner re-runs itself inside
a network namespace of its own (ROS-ON-PIP.md: never multicast on the machine's network).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from concurrent.futures import as_completed, ThreadPoolExecutor
from contextlib import nullcontext
import os
from pathlib import Path
import subprocess
import sys
import threading
import time
from types import ModuleType

import yaml

from rbla_ros import graph
from rbla_ros.apps.hil_bag import read_recording, TOPICS
from rbla_ros.apps.processes import (
    LIVE_PORT,
    netns_command,
    NETNS_MARK,
    netns_unavailable,
    node_command,
    NodeProcess,
    start_live_view,
)
from rbla_ros.errors import BagError, ConfigError
from rbla_ros.faults.spec import GRAPH, of_class
from rbla_ros.nodes.common import prepare_environment
from rbla_ros.params.paths import config_file
from rbla_ros.params.specs import (
    build_spring,
    build_transmission,
    controller_specs,
    load_params_file,
    ParamValue,
    plant_specs,
)
from rbla_ros.scenario import report
from rbla_ros.scenario.checks import check_names, CheckContext, evaluate
from rbla_ros.scenario.scenario import Scenario

#: Wall seconds a run may take beyond its model time (start-up, discovery, shutdown).
STARTUP_S = 45.0
#: Lock-step runs slower or faster than real time; this bounds how much slower [wall/model].
LOCKSTEP_SLOWDOWN = 6.0
#: The CAN group the rig and the bridge share with udp_multicast (inside the namespace); a job
#: slot k uses the k-th group after it.
CAN_GROUP = '239.74.163.{}'
CAN_GROUP_BASE = 3


def scenario_files(given: Sequence[str]) -> list[Path]:
    """The scenario files named, or every installed one."""
    if given:
        return [Path(p) for p in given]
    return sorted(Path(config_file('scenarios')).glob('*.yaml'))


def parse_sets(items: Sequence[str]) -> dict[str, dict[str, ParamValue]]:
    """``node.param=value`` overrides by node (the value as YAML reads it).

    Raises:
        ConfigError: naming ``--set`` for an item that is not ``node.param=value``.

    """
    out: dict[str, dict[str, ParamValue]] = {'plant_emulator': {}, 'mode_controller': {}}
    for item in items:
        key, eq, text = item.partition('=')
        node, dot, name = key.partition('.')
        if not (eq and dot and name) or node not in out:
            raise ConfigError('--set', f'{item!r} is not plant_emulator.<param>=<value> or '
                              'mode_controller.<param>=<value>')
        out[node][name] = yaml.safe_load(text)
    return out


class Runner:
    """Runs scenarios one after another; see the module docstring."""

    def __init__(self, out: Path, *, sets: dict[str, dict[str, ParamValue]],
                 can_interface: str, can_channel: str, slot: int = 0) -> None:
        self.out = out
        self.sets = sets
        self.can_interface = can_interface
        self.can_channel = can_channel or (CAN_GROUP.format(CAN_GROUP_BASE + slot)
                                           if can_interface == 'udp_multicast' else 'vcan0')
        base = int(os.environ.get('ROS_DOMAIN_ID', '0'))
        #: Slot 0 runs in this process's domain; slot k in the k-th one after it.
        self.env = {'ROS_DOMAIN_ID': str((base + slot) % 100 if slot else base)}

    def params(self, sc: Scenario) -> tuple[str, dict[str, object], dict[str, object]]:
        """The params file of the scenario's model, and the plant's and controller's overrides."""
        params_file = str(config_file(f'{sc.model}.yaml'))
        wall = sc.timing == 'wall'
        plant: dict[str, object] = {
            **sc.plant_params, **self.sets['plant_emulator'], 'timing': sc.timing,
            'fault_file': str(sc.path.resolve()), 'run_for_s': sc.duration_s,
            'exit_when_finished': True, 'start_subscribers': 2, 'wait_for_controller': wall}
        controller: dict[str, object] = {**sc.controller_params,
                                         **self.sets['mode_controller'],
                                         'lockstep': sc.timing == 'lockstep'}
        if sc.topology == 'can':
            plant.update(can_interface=self.can_interface, can_channel=self.can_channel)
        return params_file, plant, controller

    def context(self, sc: Scenario, params_file: str, plant: dict[str, object],
                controller: dict[str, object]) -> CheckContext:
        """What the checks need to know of this run's model, from the same parameters."""
        values = load_params_file(params_file, 'plant_emulator', plant_specs(sc.model))
        for key, value in plant.items():
            if key in values:
                values[key] = value  # type: ignore[assignment]  # checked by the plant itself
        cvalues = load_params_file(params_file, 'mode_controller', controller_specs(sc.model))
        trans = build_transmission(values)
        limit = (build_spring(values).wound_limit_rad if sc.model == 'rig'
                 else float(str(cvalues['spring_angle_limit_rad'])))
        inertia = float(str(values.get('inertia_kg_m2', 0.0)))
        return CheckContext(model=sc.model, idle_gear=trans.idle_gear, limit_rad=limit,
                            inertia_kg_m2=inertia,
                            spring_rates=trans.spring_rates,
                            sample_period_s=1.0 / float(str(values['publish_rate_hz'])))

    def run_one(self, sc: Scenario) -> report.Outcome:
        """Run, record and check one scenario."""
        folder = self.out / sc.name
        folder.mkdir(parents=True, exist_ok=True)
        bag = folder / 'bag'
        outcome = report.Outcome(sc.name, sc.description, bag=str(bag))
        started = mark = time.monotonic()
        phases = outcome.phases

        def phase(name: str) -> None:
            nonlocal mark
            now = time.monotonic()
            phases[name] = round(now - mark, 3)
            mark = now

        params_file, plant, controller = self.params(sc)
        procs: list[NodeProcess] = []
        try:
            env = self.env
            procs.append(NodeProcess(node_command('mcap_logger', overrides={
                'output': str(bag), 'topics': list(TOPICS),
                'start_publishers': start_publishers(sc)}, scratch_dir=folder / 'logger'),
                log_path=folder / 'mcap_logger.log', env=env))
            procs.append(NodeProcess(node_command('mode_controller', params_file=params_file,
                                                  overrides=controller,
                                                  scratch_dir=folder / 'controller'),
                                     log_path=folder / 'mode_controller.log', env=env))
            plant_argv = node_command('plant_emulator', params_file=params_file,
                                      overrides=plant, scratch_dir=folder / 'plant')
            if sc.topology == 'can':
                procs.append(NodeProcess(node_command('can_bridge', overrides={
                    'side': 'controller', 'interface': self.can_interface,
                    'channel': self.can_channel, 'start_subscribers': 2},
                    scratch_dir=folder / 'bridge'), log_path=folder / 'can_bridge.log', env=env))
                # Only the bus joins the rig to the controller: its own gear topics are private.
                plant_argv += ['-r', 'derailleur/gear:=rig/derailleur/gear',
                               '-r', 'derailleur/engaged:=rig/derailleur/engaged']
            if of_class(sc.schedule.faults, GRAPH):  # another node on the graph: its own process
                procs.append(NodeProcess(node_command('stray_commander'),
                                         log_path=folder / 'stray_commander.log', env=env))
            plant_proc = NodeProcess(plant_argv, log_path=folder / 'plant_emulator.log', env=env)
            procs.append(plant_proc)
            phase('spawn')
            outcome.spawned_at = time.time()
            # matplotlib takes 0.2 s to import: while the nodes run, not after.
            threading.Thread(target=_import_plots, daemon=True).start()
            limit = STARTUP_S + sc.duration_s * (LOCKSTEP_SLOWDOWN if sc.timing == 'lockstep'
                                                 else 1.5)
            try:
                code = plant_proc.process.wait(limit)
            except subprocess.TimeoutExpired:
                code = None
            if code != 0:
                outcome.error = (f'plant did not finish within {limit:.0f} s' if code is None
                                 else f'plant exited with status {code} ({last_error(plant_proc)})'
                                 f'; see {plant_proc.log_path}')
            phase('run')
        finally:
            NodeProcess.close_all(list(reversed(procs)))
        phase('shutdown')
        if not outcome.error:
            try:
                rec = read_recording(bag, lockstep=sc.timing == 'lockstep')
                phase('read bag')
                ctx = self.context(sc, params_file, plant, controller)
                outcome.checks = evaluate(rec, ctx, sc.checks)
                phase('checks')
                outcome.plot = str(_import_plots().plot_run(
                    rec, outcome.checks, folder / f'{sc.name}.png', title=sc.name,
                    duration_s=sc.duration_s))
                phase('plot')
            except (BagError, ConfigError) as err:
                outcome.error = str(err)
        outcome.wall_s = time.monotonic() - started
        return outcome


def _import_plots() -> ModuleType:
    """rbla_ros.scenario.plots (matplotlib), imported once, on first use."""
    from rbla_ros.scenario import plots

    return plots


def start_publishers(sc: Scenario) -> list[str]:
    """The writers the logger must hear before the plant may start (its ``start_publishers``).

    Every writer that exists before the plant starts: each node's /diagnostics (the controller,
    the plant and, over CAN, the controller-side bridge; with a graph fault, its node), the
    controller's latched gear and mode, and the plant's truth and faults (a scenario always
    gives it a fault file).  The plant waits for the logger's joint_states reader (over CAN the
    bridge does), which the logger creates only then; so a check never reads a recording that
    missed a writer's first messages to slow discovery.
    """
    nodes = (3 if sc.topology == 'can' else 2) + bool(of_class(sc.schedule.faults, GRAPH))
    return [f'{graph.DIAGNOSTICS}={nodes}', f'/{graph.GEAR}=1', f'/{graph.MODE}=1',
            f'/{graph.TRUTH}=1', f'/{graph.FAULTS}=1']


def last_error(proc: NodeProcess) -> str:
    """The last ERROR line a node process printed (or its last line), for a report."""
    lines = [line for line in proc.log().splitlines() if line.strip()]
    errors = [line for line in lines if 'ERROR' in line or 'Error' in line]
    return (errors or lines or ['no output'])[-1].split(']: ', 1)[-1][:300]


def write_reports(outcomes: list[report.Outcome], out: Path, label: str) -> str:
    """summary.txt, junit.xml, report.md and results.json in ``out``; returns the table."""
    table = report.summary_table(outcomes)
    (out / 'summary.txt').write_text(table + '\n', encoding='utf-8')
    (out / 'junit.xml').write_text(report.junit_xml(outcomes), encoding='utf-8')
    (out / 'report.md').write_text(report.markdown(outcomes, title=f'rbla_hil run: {label}',
                                                   folder=out), encoding='utf-8')
    report.save(outcomes, out / 'results.json', label=label)
    return table


def cmd_run(args: argparse.Namespace) -> int:
    """``rbla_hil run``."""
    scenarios = [Scenario.load(p) for p in scenario_files(args.scenarios)]
    if args.timing:
        scenarios = [s for s in scenarios if s.timing == args.timing]
    if not scenarios:
        raise ConfigError('scenarios', 'no scenario to run')
    for sc in scenarios:
        check_names(sc.checks)
    sets = parse_sets(args.set or [])
    needs_netns = (args.can_interface == 'udp_multicast'
                   and any(s.topology == 'can' for s in scenarios))
    if needs_netns and os.environ.get(NETNS_MARK) != '1':
        reason = netns_unavailable()
        if reason:
            raise ConfigError('--can-interface', f'udp_multicast needs a network namespace of '
                              f'its own, and {reason}; use socketcan on a rig PC')
        command = netns_command([sys.executable, '-m', 'rbla_ros.apps.hil', *sys.argv[1:]])
        return subprocess.run(command, env=dict(os.environ, **{NETNS_MARK: '1'})).returncode
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = max(1, min(args.jobs, len(scenarios)))
    runners = [Runner(out, sets=sets, can_interface=args.can_interface,
                      can_channel=args.can_channel, slot=k) for k in range(jobs)]
    free = list(range(jobs))
    started = time.monotonic()
    done: dict[str, report.Outcome] = {}

    def job(sc: Scenario) -> report.Outcome:
        slot = free.pop()
        try:
            return runners[slot].run_one(sc)
        finally:
            free.append(slot)

    live = (start_live_view(out, args.live_port, env=runners[0].env) if args.live else None)
    with ThreadPoolExecutor(max_workers=jobs) as pool, live or nullcontext():
        futures = {pool.submit(job, sc): sc for sc in scenarios}
        for future in as_completed(futures):
            sc, outcome = futures[future], future.result()
            done[sc.name] = outcome
            verdict = 'PASS' if outcome.passed else 'FAIL'
            print(f'[{len(done)}/{len(scenarios)}] {sc.name} ({sc.timing}, {sc.topology}, '
                  f'{sc.duration_s:g} s): {verdict} {sum(c.passed for c in outcome.checks)}/'
                  f'{len(outcome.checks)} checks in {outcome.wall_s:.1f} s'
                  + (f': {outcome.error or _evidence(outcome)}' if not outcome.passed else ''),
                  flush=True)
    outcomes = [done[sc.name] for sc in scenarios]
    print(write_reports(outcomes, out, args.label or out.name))
    print(f'{len(outcomes)} scenarios in {time.monotonic() - started:.1f} s of wall time '
          f'with {jobs} job(s)')
    print(f'report: {out / "report.md"}; JUnit: {out / "junit.xml"}')
    return 0 if all(o.passed for o in outcomes) else 1


def _evidence(outcome: report.Outcome) -> str:
    """Each failed check with its reading, so that a log alone names the cause."""
    return '; '.join(f'{c.label}: {c.detail}' for c in outcome.checks if not c.passed)


def cmd_compare(args: argparse.Namespace) -> int:
    """``rbla_hil compare``: 0 if no outcome of a scenario both ran changed, 1 otherwise."""
    result = report.compare(Path(args.a), Path(args.b))
    print('\n'.join(result.lines()) if result.changes else
          '\n'.join(['no outcome changed'] + result.lines()))
    return 1 if result.changes else 0


def cmd_list(args: argparse.Namespace) -> int:
    """``rbla_hil list``: the scenarios, their timing and their faults."""
    for path in scenario_files(args.scenarios):
        sc = Scenario.load(path)
        kinds = ', '.join(f.kind for f in sc.schedule.faults) or 'none'
        print(f'{sc.name:<34} {sc.timing:<8} {sc.topology:<6} faults: {kinds}')
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rbla_hil``."""
    parser = argparse.ArgumentParser(prog='rbla_hil', description=__doc__.split('\n\n')[0])
    sub = parser.add_subparsers(dest='command', required=True)
    run = sub.add_parser('run', help='run scenarios and report')
    run.add_argument('scenarios', nargs='*', help='scenario files (default: all installed)')
    run.add_argument('--out', default='rbla_hil_run', help='output folder')
    run.add_argument('--label', default='', help='name of this run in reports and compare')
    run.add_argument('--set', action='append', metavar='NODE.PARAM=VALUE',
                     help='override a parameter of plant_emulator or mode_controller')
    run.add_argument('--timing', choices=('lockstep', 'wall'), help='only these scenarios')
    run.add_argument('--can-interface', default='udp_multicast',
                     choices=('udp_multicast', 'socketcan'))
    run.add_argument('--can-channel', default='')
    run.add_argument('--jobs', type=int, default=1, help='scenarios run at once')
    run.add_argument('--live', action='store_true',
                     help="serve the runs (the first job's) live to Foxglove (docs/live-view.md)")
    run.add_argument('--live-port', type=int, default=LIVE_PORT,
                     help="the live view's port on 127.0.0.1 (default: %(default)s)")
    cmp = sub.add_parser('compare', help='list the outcomes that changed between two runs')
    cmp.add_argument('a')
    cmp.add_argument('b')
    lst = sub.add_parser('list', help='list the scenarios')
    lst.add_argument('scenarios', nargs='*')
    args = parser.parse_args(argv)
    prepare_environment()
    try:
        return {'run': cmd_run, 'compare': cmd_compare, 'list': cmd_list}[args.command](args)
    except ConfigError as err:
        print(f'rbla_hil: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    raise SystemExit(main())
