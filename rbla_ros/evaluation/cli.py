"""rbla_design: the paper's design tools, without ROS.

    rbla_design launch  [--k-nm-per-deg 4.5 --theta0-deg 240 ... --png launch.png]
    rbla_design spring  [DESIGN.yaml] [--material A228|CNT]
    rbla_design cycle   DESIGN.yaml [--png fig7.png] [--rb-attributed hold|zero]

Each prints a table; ``--png`` also writes the plot.  Exit status 0, or 2 with the reason for a
bad design file or argument.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys

from rbla_ros.errors import ConfigError
from rbla_ros.evaluation.epa import (
    A228,
    check_design,
    Design,
    evaluate,
    load_design,
    Material,
    MATERIALS,
    size_spring,
    TABLE1,
    VARIABLES,
    Vehicle,
)
from rbla_ros.model.cycle import load_cycle
from rbla_ros.model.design import LaunchResponse
from rbla_ros.model.sedan import SEDAN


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
    return design, material, vehicle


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


def _cycle(args: argparse.Namespace) -> int:
    design, material, vehicle = _design_from(args)
    cycle = load_cycle(args.cycle_file or None)
    r = evaluate(design, cycle, vehicle, material, rb_attributed=args.rb_attributed)
    rows = (('E, cycle energy (19)', f'{r.e_j / 1e3:.2f} kJ'),
            ('E_L, KE attributed to the spring (29)', f'{r.e_l_j / 1e3:.2f} kJ '
             f'({100 * r.e_l_j / r.e_j:.2f}% of E)'),
            ('spring energy released, 1/2 k (th_i-1^2 - th_i^2)',
             f'{r.spring_released_j / 1e3:.2f} kJ '
             f'({100 * r.spring_released_j / r.e_j:.2f}% of E)'),
            ('spring energy absorbed in RB', f'{r.spring_absorbed_j / 1e3:.2f} kJ'),
            ('eta (30)', f'{r.eta0_mpg:g} -> {r.eta_mpg:.2f} mpg ({100 * r.gain:+.2f}%)'),
            ('m_d (spring + six 25 mm gears)', f'{r.m_d_kg:.1f} kg'),
            ('epsilon (0.7 L/100 km per 100 kg at eta0)', f'{r.epsilon_mpg_per_kg:.5f} mpg/kg'),
            ('eta_obj (31), as fuel economy', f'{r.eta_obj_mpg:.2f} mpg '
             f'({100 * (r.eta_obj_mpg / r.eta0_mpg - 1):+.2f}%)'))
    for name, value in rows:
        print(f'  {name:52s} {value}')
    if args.png:
        from rbla_ros.evaluation.plots import fig7_cycle

        print(f'plot: {fig7_cycle(cycle, r, Path(args.png))}')
    return 0


def _optimize(args: argparse.Namespace) -> int:
    from rbla_ros.evaluation.optimize import optimize, Problem

    _, material, vehicle = _design_from(args)
    problem = Problem(load_cycle(args.cycle_file or None), vehicle, material, args.measure)
    table1 = problem.eta_obj(TABLE1)
    print(f"differential evolution over Table 1's bounds: popsize {args.popsize} x 8, up to "
          f'{args.maxiter} generations, seed {args.seed}, objective (31) by {args.measure}',
          flush=True)

    def progress(generation: int, best: float, evaluations: int) -> None:
        if generation == 1 or generation % args.every == 0 or generation == args.maxiter:
            print(f'  generation {generation:4d}/{args.maxiter}: best eta_obj {-best:8.4f} mpg, '
                  f'{evaluations} evaluations', flush=True)

    out = optimize(problem, maxiter=args.maxiter, popsize=args.popsize, seed=args.seed,
                   progress=progress)
    best = problem.eta_obj(out.design)
    print(f'\n{"variable":12s} {"Table 1":>10s} {"optimum":>10s}  bounds')
    found = out.design.table_units()
    for v in VARIABLES:
        print(f'{v.name + " [" + v.unit + "]":12s} {v.table1:10.4g} {found[v.name]:10.4g}  '
              f'[{v.low:g}, {v.high:g}]')
    for label, (paper, released) in (('Table 1', table1), ('optimum', best)):
        print(f'{label:8s}: eta_obj {paper:.3f} mpg by (29), {released:.3f} mpg by the spring '
              'energy released')
    print(f'{out.evaluations} evaluations in {out.wall_s:.1f} s')
    if args.png:
        from rbla_ros.evaluation.plots import convergence

        reference = table1[0 if args.measure == 'paper' else 1]
        print(f'plot: {convergence([-b for b in out.history], reference, Path(args.png))}')
    return 0


def _report(args: argparse.Namespace) -> int:
    from rbla_ros.evaluation.reproduction import markdown, rows

    table = rows(load_cycle(args.cycle_file or None))
    for row in table:
        print(f'* {row.item}\n    paper: {row.paper}\n    here:  {row.ours}\n'
              f'    diff:  {row.difference}\n    why:   {row.reason}')
    if args.markdown:
        Path(args.markdown).write_text(markdown(table), encoding='utf-8')
        print(f'table: {args.markdown}')
    if args.png:
        from rbla_ros.evaluation.plots import economy_bars

        vehicle = Vehicle()
        r = evaluate(TABLE1, load_cycle(args.cycle_file or None), vehicle)
        released = r.eta0_mpg * (1.0 + r.spring_released_j / r.e_j)
        bars = [('paper, Table 1 (+5.1%)', 28.8), ('(30) with E_L by (29)', r.eta_mpg),
                ('(30) with the energy released', released),
                ('(31) with (29), mass counted', r.eta_obj_mpg),
                ('(31) with the energy released', released - r.epsilon_mpg_per_kg * r.m_d_kg)]
        print(f'plot: {economy_bars(bars, r.eta0_mpg, Path(args.png))}')
    return 0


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
    cyc.add_argument('--cycle-file', default='', help="time_s,speed_mph CSV ('' = the UDDS)")
    cyc.add_argument('--rb-attributed', choices=('hold', 'zero'), default='hold',
                     help='x_c (28) during RB, which §5 leaves open (default: %(default)s)')
    cyc.add_argument('--png', help='write the Fig. 7 plot to this PNG')
    opt = sub.add_parser('optimize', help="the eight variables under Table 1's bounds (§5)")
    opt.add_argument('--material', choices=sorted(MATERIALS), default='A228')
    opt.add_argument('--cycle-file', default='', help="time_s,speed_mph CSV ('' = the UDDS)")
    opt.add_argument('--measure', choices=('paper', 'released'), default='paper',
                     help='E_L in (30)-(31): (29) as printed, or the spring energy released')
    opt.add_argument('--maxiter', type=int, default=200, help='generations (default: %(default)s)')
    opt.add_argument('--popsize', type=int, default=15, help='population per variable')
    opt.add_argument('--seed', type=int, default=1)
    opt.add_argument('--every', type=int, default=10, help='progress every N generations')
    opt.add_argument('--png', help='write the convergence plot to this PNG')
    rep = sub.add_parser('report', help="the paper's figures against this project's")
    rep.add_argument('--cycle-file', default='', help="time_s,speed_mph CSV ('' = the UDDS)")
    rep.add_argument('--markdown', help='also write the table as Markdown to this file')
    rep.add_argument('--png', help="write the Table 1 fuel economies, the paper's and these")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``rbla_design``."""
    args = parser().parse_args(argv)
    try:
        return {'launch': _launch, 'spring': _spring, 'cycle': _cycle,
                'optimize': _optimize, 'report': _report}[args.command](args)
    except ConfigError as err:
        print(f'rbla_design: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    raise SystemExit(main())
