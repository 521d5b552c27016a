"""The §5 evaluation and optimization, each against a baseline in the same run.

    python bench/bench_design.py [REPEATS] [GENERATIONS]

1. One full-UDDS evaluation (``rbla_ros.evaluation.epa.evaluate`` of Table 1, which steps the
   controller's ModePolicy), against a plain-Python per-step reference with the same equations
   and the paper's rule written inline.  Target: <= 1 ms per evaluation.
2. The optimization (differential evolution, GENERATIONS x 15 x 8) against a single-start
   local search (Nelder-Mead from Table 1) on the same objective: wall time, evaluations and
   both optima.
"""

from __future__ import annotations

import sys
import time

from common import ROOT  # noqa: F401  (puts the project on sys.path)

from rbla_ros.evaluation.epa import evaluate, size_spring, TABLE1, Vehicle
from rbla_ros.evaluation.optimize import local_baseline, optimize, Problem
from rbla_ros.model.cycle import load_cycle
from rbla_ros.model.design import effective_inertia_kinetic


def reference(cycle: object) -> tuple[float, float]:
    """(E, spring energy released) by the same steps, inline: no policy object, no arrays."""
    d, veh = TABLE1, Vehicle()
    k = size_spring(d).k_theta
    m, r = veh.mass_kg, veh.wheel_radius_m
    g_b = d.rs * (d.ra - d.rb_b) / (2 * r)
    g_l = d.rs * (d.ra - d.rb_l) / (2 * r)
    j_b = effective_inertia_kinetic(veh.inertia, d.ra, d.rb_b, d.rs)
    j_l = effective_inertia_kinetic(veh.inertia, d.ra, d.rb_l, d.rs)
    a_b = d.rs * (d.ra - d.rb_b) * r * k / (2 * (j_b + m * r * r))
    a_l = d.rs * (d.ra - d.rb_l) * r * k / (2 * (j_l + m * r * r))
    t, v = cycle.t_s.tolist(), cycle.v_m_s.tolist()  # type: ignore[attr-defined]
    th, e, rel = 0.0, 0.0, 0.0
    for i in range(1, len(t)):
        dt = t[i] - t[i - 1]
        a = (v[i] - v[i - 1]) / dt
        dx = 0.5 * (v[i] + v[i - 1]) * dt
        th0 = th
        if a < 0 and th0 < d.theta_smax:
            th = th0 - g_b * dx
            if abs(a_b * th) > abs(a):
                th = max(th0, a / a_b)
            th = min(th, d.theta_smax)
        elif a > 0 and th0 > 0:
            th = th0 - g_l * dx
            if a_l * th > a:
                th = min(th0, a / a_l)
            th = max(th, 0.0)
            rel += 0.5 * k * (th0 * th0 - th * th)
        if v[i] > v[i - 1]:
            e += 0.5 * m * (v[i] ** 2 - v[i - 1] ** 2)
    return e, rel


def main() -> int:
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 200
    generations = int(sys.argv[2]) if len(sys.argv) > 2 else 200
    cycle = load_cycle()
    evaluate(TABLE1, cycle)
    t0 = time.perf_counter()
    for _ in range(repeats):
        r = evaluate(TABLE1, cycle)
    core = (time.perf_counter() - t0) / repeats
    t0 = time.perf_counter()
    for _ in range(repeats):
        e, rel = reference(cycle)
    ref = (time.perf_counter() - t0) / repeats
    assert e == r.e_j, (e, r.e_j)
    print(f'one full-UDDS evaluation ({len(cycle.t_s)} samples), {repeats} repeats:')
    print(f'  rbla_ros.evaluation.epa.evaluate (ModePolicy per step): {1e3 * core:8.3f} ms')
    print(f'  plain-Python per-step reference          : {1e3 * ref:8.3f} ms')
    print(f'  ratio {core / ref:.2f}; target <= 1 ms: {"met" if core <= 1e-3 else "not met"}')
    print(f'  spring energy released: {r.spring_released_j / 1e3:.3f} kJ (policy), '
          f'{rel / 1e3:.3f} kJ (the inline §5 rule)')
    problem = Problem(cycle)
    table1 = problem.eta_obj(TABLE1)
    print(f'\noptimization, objective (31) by (29); Table 1: eta_obj {table1[0]:.3f} mpg')
    out = optimize(problem, maxiter=generations, popsize=15, seed=1,
                   progress=lambda g, b, n: print(
                       f'  generation {g}: {-b:.4f} mpg, {n} evaluations', flush=True)
                   if g % 25 == 0 else None)
    base = local_baseline(problem)
    for label, o in (('differential evolution', out), ('single-start Nelder-Mead', base)):
        print(f'  {label:25s}: eta_obj {-o.objective:.4f} mpg, {o.evaluations} evaluations, '
              f'{o.wall_s:.1f} s; {o.design.table_units()}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
