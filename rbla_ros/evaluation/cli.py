"""rbla_design: the paper's design tools, without ROS.

    rbla_design launch  [--k-nm-per-deg 4.5 --theta0-deg 240 ... --png launch.png]
    rbla_design spring  [DESIGN.yaml] [--material A228|CNT]
    rbla_design cycle   DESIGN.yaml [--cycle udds|hwfet|FILE] [--png fig7.png]
    rbla_design optimize [--cycle ...] [--measure released|paper] [--scheduler tcp://H:P]
    rbla_design report  [--markdown report.md] [--png report.png]
    rbla_design sweep   SWEEP.yaml [--out DIR] [--scheduler tcp://H:P | --workers N]

Each prints a table; ``--png`` also writes the plot.  Exit status 0; 1 if ``optimize`` finds
no design that meets every constraint (or a sweep none at all); 2 with the reason for a bad
design, sweep or limits file or argument.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
import sys
import time
from typing import Any, TYPE_CHECKING

from rbla_ros.errors import ConfigError
from rbla_ros.evaluation.constraints import (
    BuildLimits,
    check_design,
    Constraint,
    paper_constraints,
)
from rbla_ros.evaluation.design_file import load_design
from rbla_ros.evaluation.epa import (
    A228,
    Design,
    evaluate,
    Material,
    MATERIALS,
    size_spring,
    TABLE1,
    VARIABLES,
    Vehicle,
)
from rbla_ros.model.cycle import cycle_label, DriveCycle, load_cycle
from rbla_ros.model.design import INERTIA_MODELS, LaunchResponse
from rbla_ros.model.sedan import SEDAN

if TYPE_CHECKING:
    from rbla_ros.evaluation.optimize import Mapper, Outcome
    from rbla_ros.evaluation.sweep import Point


def _launch(args: argparse.Namespace) -> int:
    lr = LaunchResponse(ra=args.ra, rb=args.rb, rs=args.rs,
                        k_theta=args.k_nm_per_deg * 180.0 / math.pi,
                        theta_s0=math.radians(args.theta0_deg), m_c=args.mass_kg,
                        r_w=args.wheel_radius_m, j=args.j_kg_m2)
    print(f'launch (8)-(15): omega {lr.omega:.4f} rad/s, amplitude {lr.amplitude:.4f} m, '
          f'spring empty at t_s = {lr.time_to_top_speed:.3f} s, top speed '
          f'{lr.top_speed:.3f} m/s, peak acceleration {lr.peak_acceleration:.3f} m/s^2')
    print(f'{"t [s]":>7} {"x [m]":>9} {"v [m/s]":>9} {"a [m/s^2]":>10}')
    ts = [lr.time_to_top_speed * i / 10 for i in range(11)]
    for t in ts:
        print(f'{t:7.3f} {lr.position(t):9.4f} {lr.velocity(t):9.4f} {lr.acceleration(t):10.4f}')
    if args.png:
        from rbla_ros.evaluation.plots import fig4

        print(f'plot: {fig4(lr, Path(args.png))}')
    return 0


def _design_from(args: argparse.Namespace) -> tuple[Design, Material, Vehicle]:
    if getattr(args, 'design', None):
        design, material, vehicle = load_design(args.design)
    else:
        design, material, vehicle = TABLE1, A228, Vehicle()
    if getattr(args, 'material', None):
        material = MATERIALS[args.material]
        check_design(design, material)
    if getattr(args, 'inertia', None):
        vehicle = dataclasses.replace(vehicle, inertia_model=args.inertia)
    return design, material, vehicle


def inertia_lines(designs: list[tuple[str, Design]], cycle: DriveCycle,
                  vehicle: Vehicle) -> list[str]:
    """Each design's J in its brake and launch gears, and what the cycle gives, both ways.

    ``printed`` sizes the variable pair's output sheave as §5 prints it (d_B2 = d_B1 R_B),
    ``kinematic`` as a belt needs it (d_B2 = d_B1 / R_B); docs/paper-notes.md.
    """
    lines = ['Eq. (32) both ways (J at R_BB / R_BL; the mass with B2 sized the same way):']
    for label, design in designs:
        for model in INERTIA_MODELS:
            v = dataclasses.replace(vehicle, inertia_model=model)
            r = evaluate(design, cycle, v)
            lines.append(f'  {label:28s} {model:9s} J {v.inertia_at(design, design.rb_b):6.3f}'
                         f' / {v.inertia_at(design, design.rb_l):6.3f} kg·m^2, (30) '
                         f'{r.eta_mpg:.3f} mpg, m_d {r.m_d_kg:.1f} kg, (31) physical '
                         f'{r.eta_released_mpg:.2f} mpg')
    return lines


def _spring(args: argparse.Namespace) -> int:
    if args.tube:
        from rbla_ros.evaluation.epa import CNT, size_tube

        length, od, inner = args.tube
        t = size_tube(length, od, inner, CNT, poisson=args.poisson)
        for name, value, unit in (
                ('hollow tube in torsion', CNT.name, ''),
                ('length, OD, ID', f'{length:g}, {od:g}, {inner:g}', 'm'),
                (f'G = E / (2 (1 + {args.poisson:g})) (assumed)',
                 f'{t.shear_modulus_pa / 1e9:.0f}', 'GPa'),
                ('k_theta = G J_p / L', f'{t.k_theta:.1f}', 'N·m/rad'),
                ('theta_max (tau = sigma_max / 2 at OD)', f'{t.max_angle_rad:.3f}', 'rad'),
                ('energy at theta_max', f'{t.energy_j / 1e3:.2f}', 'kJ'),
                ('mass', f'{t.mass_kg:.3f}', 'kg')):
            print(f'  {name:44s} {value:>16s} {unit}')
        return 0
    design, material, _ = _design_from(args)
    s = size_spring(design, material)
    rows = (('material', material.name, ''),
            ('k_theta (16)', f'{s.k_theta:.3f}', 'N·m/rad'),
            ('spring index C = D_s/d_s', f'{s.index:.3f}', '-'),
            ('K_i (18)', f'{s.k_i:.4f}', '-'),
            ('sigma at theta_smax (17)', f'{s.stress_pa / 1e6:.1f}', 'MPa'),
            ('stress limit', f'{material.stress_limit_pa / 1e6:g}', 'MPa'),
            ('mass, paper: pi rho N_a D_s d_s^2', f'{s.mass_paper_kg:.2f}', 'kg'),
            ('mass of the wire: pi^2/4 rho N_a D_s d_s^2', f'{s.mass_wire_kg:.2f}', 'kg'),
            ('length N_a d_s', f'{1e3 * s.length_m:.1f}', 'mm'),
            ('outer diameter D_s + d_s', f'{1e3 * s.outer_diameter_m:.1f}', 'mm'))
    for name, value, unit in rows:
        print(f'  {name:44s} {value:>16s} {unit}')
    if args.png:
        from rbla_ros.evaluation.plots import spring_curve

        print('plot: ' + str(spring_curve(s.k_theta, design.theta_smax, s.stress_pa,
                                         material.stress_limit_pa,
                                         f'Torsion spring, {material.name}', Path(args.png))))
    return 0


def _constraint_lines(constraints: list[Constraint], paper_count: int) -> list[str]:
    out = []
    for i, c in enumerate(constraints):
        tag = '§5' if i < paper_count else 'builder'
        state = 'ACTIVE' if c.active else ('ok' if c.ok else 'BROKEN')
        out.append(f'  {state:7s} [{tag}] {c}')
    return out


def _cycle(args: argparse.Namespace) -> int:
    from rbla_ros.evaluation.optimize import Problem

    design, material, vehicle = _design_from(args)
    cycle = load_cycle(args.cycle)
    r = evaluate(design, cycle, vehicle, material, rb_attributed=args.rb_attributed)
    rows = (('cycle', f'{cycle_label(args.cycle)}: {cycle.distance_m() / 1e3:.2f} km in '
                      f'{cycle.duration_s:.0f} s'),
            ('E, cycle energy (19)', f'{r.e_j / 1e3:.2f} kJ'),
            (f'J (32) at R_BB / R_BL, {vehicle.inertia_model}',
             f'{vehicle.inertia_at(design, design.rb_b):.3f} / '
             f'{vehicle.inertia_at(design, design.rb_l):.3f} kg·m^2'),
            ('E_L, KE attributed to the spring (29)', f'{r.e_l_j / 1e3:.2f} kJ '
             f'({100 * r.e_l_j / r.e_j:.2f}% of E)'),
            ('spring energy released, 1/2 k (th_i-1^2 - th_i^2)',
             f'{r.spring_released_j / 1e3:.2f} kJ '
             f'({100 * r.spring_released_j / r.e_j:.2f}% of E)'),
            ('spring energy absorbed in RB', f'{r.spring_absorbed_j / 1e3:.2f} kJ'),
            ("launches (the spring's load cycles) a run", f'{r.releases}'),
            ('eta (30)', f'{r.eta0_mpg:g} -> {r.eta_mpg:.2f} mpg ({100 * r.gain:+.2f}%)'),
            ('m_d (spring + six 25 mm gears)', f"{r.m_d_kg:.1f} kg by the paper's spring mass, "
             f"{r.m_build_kg:.1f} kg with the wire's"),
            ('epsilon (0.7 L/100 km per 100 kg at eta0)', f'{r.epsilon_mpg_per_kg:.5f} mpg/kg'),
            ('eta_obj (31), as printed: (29), paper mass', f'{r.eta_obj_mpg:.2f} mpg '
             f'({100 * (r.eta_obj_mpg / r.eta0_mpg - 1):+.2f}%)'),
            ('eta_obj (31), physical: delivered, wire mass', f'{r.eta_released_mpg:.2f} mpg '
             f'({100 * (r.eta_released_mpg / r.eta0_mpg - 1):+.2f}%)'))
    for name, value in rows:
        print(f'  {name:52s} {value}')
    problem = Problem(cycle, vehicle, material)
    constraints = problem.constraints(design, r)
    print("constraints (§5, then the builder's; docs/design-tools.md gives each one's source):")
    print('\n'.join(_constraint_lines(constraints, len(paper_constraints(design, material)))))
    if args.png:
        from rbla_ros.evaluation.plots import fig7_cycle

        print(f'plot: {fig7_cycle(cycle, r, Path(args.png))}')
    return 0


def _limits(args: argparse.Namespace) -> BuildLimits | None:
    """The builder's limits the arguments ask for; None for §5's constraints only."""
    which = args.constraints or ('paper' if args.measure == 'paper' else 'builder')
    if which == 'paper':
        return None
    if not args.limits:
        return BuildLimits()
    import yaml

    try:
        doc = yaml.safe_load(Path(args.limits).read_text(encoding='utf-8')) or {}
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError('limits', f'cannot read {args.limits}: {err}') from err
    section = doc.get('constraints') if isinstance(doc, dict) else None
    if not isinstance(section, dict):
        raise ConfigError('limits', f'{args.limits} has no `constraints:` mapping')
    return BuildLimits.from_mapping(section, f'{args.limits}: constraints')


def _optimize(args: argparse.Namespace) -> int:
    from rbla_ros.evaluation.optimize import measured, optimize, PAPER_WARNING, Problem

    _, material, vehicle = _design_from(args)
    limits = _limits(args)
    problem = Problem(load_cycle(args.cycle), vehicle, material, args.measure, limits=limits)
    table1 = problem.eta_obj(TABLE1)
    print(f"differential evolution over Table 1's bounds on the {cycle_label(args.cycle)}: "
          f'popsize {args.popsize} x 8, up to {args.maxiter} generations, seed {args.seed}, '
          f'objective (31) by {args.measure}, constraints: '
          f'{"§5 only" if limits is None else "§5 and the builder" + chr(39) + "s"}',
          flush=True)

    def progress(generation: int, best: float, evaluations: int) -> None:
        if generation == 1 or generation % args.every == 0 or generation == args.maxiter:
            print(f'  generation {generation:4d}/{args.maxiter}: best eta_obj {-best:8.4f} mpg, '
                  f'{evaluations} evaluations', flush=True)

    def run(mapper: Mapper = map) -> Outcome:
        return optimize(problem, maxiter=args.maxiter, popsize=args.popsize, seed=args.seed,
                        mapper=mapper, progress=progress)

    if args.scheduler or args.workers is not None:
        from rbla_ros.evaluation import cluster

        with cluster.connect(args.scheduler, args.workers) as client:
            print(f'  each generation on {cluster.worker_count(client)} Dask workers',
                  flush=True)
            out = run(cluster.mapper(client))
    else:
        out = run()
    r = out.result
    best = (r.eta_obj_mpg, r.eta_released_mpg)
    print(f'\n{"variable":12s} {"Table 1":>10s} {"optimum":>10s}  bounds')
    found = out.design.table_units()
    for v, (low, high) in zip(VARIABLES, problem.bounds, strict=True):
        print(f'{v.name + " [" + v.unit + "]":12s} {v.table1:10.4g} {found[v.name]:10.4g}  '
              f'[{low:g}, {high:g}]')
    for label, (paper, released) in (('Table 1', table1), ('optimum', best)):
        print(f'{label:8s}: eta_obj {paper:.3f} mpg by (29) as printed, {released:.3f} mpg '
              f'physical (energy delivered, wire mass); eta0 {vehicle.eta0_mpg:g} mpg')
    eta, gain, _ = measured(r, args.measure)
    net = eta / vehicle.eta0_mpg - 1.0
    print(f'the optimum: {100 * gain:+.2f}% before the mass penalty, {100 * net:+.2f}% net '
          'against no RBLA'
          + ('' if net > 0 else ': under these constraints no RBLA pays for its mass here'))
    print('constraints at the optimum:')
    print('\n'.join(_constraint_lines(out.constraints,
                                      len(paper_constraints(out.design, material)))))
    active = [c.name for c in out.active] + out.at_bounds
    print('active at the optimum: '
          + ('; '.join(active) if active else 'none (an interior optimum)'))
    print(f'{out.evaluations} evaluations in {out.wall_s:.1f} s')
    if args.measure == 'paper':
        print(f'WARNING: {PAPER_WARNING}')
    if args.png:
        from rbla_ros.evaluation.plots import convergence

        reference = table1[0 if args.measure == 'paper' else 1]
        print(f'plot: {convergence([-b for b in out.history], reference, Path(args.png))}')
    if not out.feasible:
        print('rbla_design: no design found that meets every constraint; the best above '
              'breaks the ones marked BROKEN', file=sys.stderr)
        return 1
    return 0


def _report(args: argparse.Namespace) -> int:
    from rbla_ros.evaluation.optimize import optimize, Problem
    from rbla_ros.evaluation.reproduction import markdown, rows, urban_claim

    vehicle = _design_from(args)[2]
    table = rows(load_cycle(args.cycle))
    per_cycle = {}
    optima: dict[str, Design] = {}
    for name in ('udds', 'hwfet'):
        cycle = load_cycle(name)
        print(f'optimizing for the {name} (physical objective, builder constraints, '
              f'{args.maxiter} generations) ...', flush=True)
        out = optimize(Problem(cycle, vehicle), maxiter=args.maxiter, seed=1)
        per_cycle[name] = (evaluate(TABLE1, cycle, vehicle), out.result, cycle.distance_m())
        optima[name] = out.design
    table.append(urban_claim(per_cycle))
    for row in table:
        print(f'* {row.item}\n    paper: {row.paper}\n    here:  {row.ours}\n'
              f'    diff:  {row.difference}\n    why:   {row.reason}')
    print('\n'.join(inertia_lines([('Table 1', TABLE1),
                                   ('default optimum (udds)', optima['udds'])],
                                  load_cycle(args.cycle), vehicle)))
    if args.markdown:
        Path(args.markdown).write_text(markdown(table), encoding='utf-8')
        print(f'table: {args.markdown}')
    if args.png:
        from rbla_ros.evaluation.plots import economy_bars

        r = evaluate(TABLE1, load_cycle(args.cycle), vehicle)
        released = r.eta0_mpg * (1.0 + r.spring_released_j / r.e_j)
        bars = [('paper, Table 1 (+5.1%)', 28.8), ('(30) with E_L by (29)', r.eta_mpg),
                ('(30) with the energy released', released),
                ('(31) with (29), mass counted', r.eta_obj_mpg),
                ('(31) physical: delivered, wire mass', r.eta_released_mpg)]
        print(f'plot: {economy_bars(bars, r.eta0_mpg, Path(args.png))}')
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from rbla_ros.evaluation import cluster
    from rbla_ros.evaluation.sweep import describe, load_sweep, pareto, run_point, write_table

    sweep = load_sweep(args.sweep)
    points = sweep.points
    out_dir = Path(args.out)
    start = time.perf_counter()
    with cluster.connect(args.scheduler, args.workers) as client:
        where = args.scheduler or 'local processes'
        print(f'{len(points)} points ({sweep.mode}, {sweep.measure}) on '
              f'{cluster.worker_count(client)} Dask workers ({where}), '
              f'parallel over {args.parallel}', flush=True)

        def progress(done: int, point: Point, row: dict[str, Any]) -> None:
            print(f'  [{done:3d}/{len(points)}] {describe(point)}: eta_obj '
                  f'{row["eta_obj_mpg"]:.3f} mpg ({row["net_gain_pct"]:+.2f}% net, '
                  f'{row["gain_pct"]:+.2f}% before the mass), {row["added_mass_kg"]:.1f} kg'
                  f'{"" if row["feasible"] else ", INFEASIBLE"}, {row["wall_s"]:.1f} s',
                  flush=True)

        if args.parallel == 'points':
            table = cluster.run_points(client, points, progress)
        else:
            table = []
            mapped = cluster.mapper(client)
            for done, point in enumerate(points, start=1):
                table.append(run_point(point, mapped))
                progress(done, point, table[-1])
    written = write_table(table, out_dir)
    front = pareto(table)
    from rbla_ros.evaluation.plots import pareto_front

    written.append(pareto_front(table, front, out_dir / 'pareto.png'))
    print(f'Pareto front (gain before the mass penalty against added mass), '
          f'{len(front)} of {len(table)} points:')
    for r in front:
        print(f'  {r["added_mass_kg"]:7.1f} kg  {r["gain_pct"]:+6.2f}%  (net '
              f'{r["net_gain_pct"]:+.2f}%)  {r["mass_kg"]:g} kg car, {r["cycle"]}, '
              f'{r["material"]}, {r["bounds"]}')
    print(f'wrote {", ".join(str(p) for p in written)} in {time.perf_counter() - start:.1f} s')
    return 0 if any(r['feasible'] for r in table) else 1


def parser() -> argparse.ArgumentParser:
    """The command line of ``rbla_design``."""
    p = argparse.ArgumentParser(prog='rbla_design', description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest='command', required=True)
    launch = sub.add_parser('launch', help='the launch response (8)-(15), as in Fig. 4')
    for name, default, text in (('ra', 1.0, 'R_A'), ('rb', 0.4, 'R_BL'), ('rs', 1.0, 'R_s'),
                                ('k-nm-per-deg', 4.5, 'spring stiffness [N·m/deg]'),
                                ('theta0-deg', 240.0, 'initial spring deflection [deg]'),
                                ('mass-kg', SEDAN.mass_kg, 'vehicle mass [kg]'),
                                ('wheel-radius-m', SEDAN.wheel_radius_m, 'wheel radius [m]'),
                                ('j-kg-m2', 0.0, 'effective inertia J [kg·m^2]')):
        launch.add_argument(f'--{name}', type=float, default=default,
                            help=f'{text} (default: %(default)s, the Fig. 4 case)')
    launch.add_argument('--png', help='write position, velocity and acceleration to this PNG')
    spring = sub.add_parser('spring', help='torsion spring sizing (16)-(18)')
    spring.add_argument('design', nargs='?', help='design file (default: Table 1)')
    spring.add_argument('--material', choices=sorted(MATERIALS), help="override the file's")
    spring.add_argument('--tube', nargs=3, type=float, metavar=('L', 'OD', 'ID'),
                        help="a CNT hollow tube in torsion instead of a coil, e.g. §5's "
                             '1.49 0.019 0.012 [m]')
    spring.add_argument('--poisson', type=float, default=0.3,
                        help="Poisson ratio for the tube's assumed G (default: %(default)s)")
    spring.add_argument('--png', help='write torque and stress against deflection (coil)')
    cyc = sub.add_parser('cycle', help='the EPA city-cycle evaluation (19)-(31)')
    cyc.add_argument('design', help='design file, e.g. config/table1.yaml')
    cyc.add_argument('--material', choices=sorted(MATERIALS), help="override the file's")
    _cycle_argument(cyc)
    cyc.add_argument('--rb-attributed', choices=('hold', 'zero'), default='hold',
                     help='x_c (28) during RB, which §5 leaves open (default: %(default)s)')
    cyc.add_argument('--png', help='write the Fig. 7 plot to this PNG')
    _inertia_argument(cyc)
    opt = sub.add_parser('optimize', help="the eight variables under Table 1's bounds (§5)")
    opt.add_argument('--material', choices=sorted(MATERIALS), default='A228')
    _cycle_argument(opt)
    opt.add_argument('--measure', choices=('released', 'paper'), default='released',
                     help='E_L in (30)-(31): the spring energy delivered to the car (released, '
                          'capped at the work done), with the wire mass (default); or (29) as '
                          "printed, with the paper's mass formula")
    opt.add_argument('--constraints', choices=('builder', 'paper'),
                     help="§5's and the builder's (the default with released), or §5's only "
                          '(the default with paper)')
    opt.add_argument('--limits', help='YAML with a `constraints:` mapping of build limits')
    _inertia_argument(opt)
    opt.add_argument('--scheduler', help='evaluate each generation on this Dask scheduler, '
                                         'tcp://HOST:PORT')
    opt.add_argument('--workers', type=int,
                     help='evaluate each generation on N local Dask worker processes')
    opt.add_argument('--maxiter', type=int, default=200, help='generations (default: %(default)s)')
    opt.add_argument('--popsize', type=int, default=15, help='population per variable')
    opt.add_argument('--seed', type=int, default=1)
    opt.add_argument('--every', type=int, default=10, help='progress every N generations')
    opt.add_argument('--png', help='write the convergence plot to this PNG')
    rep = sub.add_parser('report', help="the paper's figures against this project's")
    _cycle_argument(rep)
    rep.add_argument('--maxiter', type=int, default=200,
                     help="generations of each cycle's own optimization (default: %(default)s)")
    rep.add_argument('--markdown', help='also write the table as Markdown to this file')
    rep.add_argument('--png', help="write the Table 1 fuel economies, the paper's and these")
    _inertia_argument(rep)
    sw = sub.add_parser('sweep', help='evaluate or optimize over a grid, on Dask workers')
    sw.add_argument('sweep', help='sweep file, e.g. config/sweeps/vehicle_classes.yaml')
    sw.add_argument('--out', default='out/sweep', help='folder for the table and the plot')
    sw.add_argument('--scheduler', help='a Dask scheduler, tcp://HOST:PORT (default: a local '
                                        'cluster of worker processes)')
    sw.add_argument('--workers', type=int, help='local worker processes (default: one per CPU)')
    sw.add_argument('--parallel', choices=('points', 'population'), default='points',
                    help="a task per grid point (default), or each optimization's generations "
                         'spread over the workers')
    return p


def _inertia_argument(sub: argparse.ArgumentParser) -> None:
    sub.add_argument('--inertia', choices=INERTIA_MODELS,
                     help="J of Eq. (32) and the mass: the variable pair's output sheave d_B2 = "
                          'd_B1 R_B as §5 prints it (printed, reproduces Table 1: the design '
                          "file's, else the default), or d_B2 = d_B1 / R_B as a belt needs it "
                          '(kinematic); docs/paper-notes.md')


def _cycle_argument(sub: argparse.ArgumentParser) -> None:
    sub.add_argument('--cycle', '--cycle-file', dest='cycle', default='udds',
                     help='udds (the city, default), hwfet (the highway), or a '
                          'time_s,speed_mph CSV')


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rbla_design``."""
    args = parser().parse_args(argv)
    try:
        return {'launch': _launch, 'spring': _spring, 'cycle': _cycle,
                'optimize': _optimize, 'report': _report, 'sweep': _sweep}[args.command](args)
    except ConfigError as err:
        print(f'rbla_design: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    raise SystemExit(main())
