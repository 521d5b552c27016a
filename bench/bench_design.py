"""The cycle evaluation and the optimization, each against a baseline in the same run.

    python bench/bench_design.py [REPEATS] [GENERATIONS] [--before REV]

1. One full-UDDS evaluation of Table 1 (``rbla_ros.evaluation.epa.evaluate``: the policy
   kernel compiled by numba inside the compiled step loop), against
   * a plain-Python per-step reference with the same equations and the paper's rule inline;
   * the same kernel and loop interpreted (``RBLA_NO_JIT=1``: what runs without numba);
   * the per-step ModePolicy/PolicyInput path, as the evaluation stepped it before.
   Target: <= 1 ms per evaluation.  The energies of all four must agree to 1e-9.
2. The default optimization (200 generations x 15 x 8, physical objective, builder's
   constraints), compiled against interpreted, and the optimization of revision REV (default:
   the last commit before the compiled kernel, e7aa6d2) run from a copy of that revision.
3. The controller's cost per ModePolicy.decide, here and in revision REV (the kernel runs
   interpreted in the node).
"""

from __future__ import annotations

from collections.abc import Callable
import os
import subprocess
import sys
import tempfile
import time
from typing import TypeVar

from common import ROOT

from rbla_ros.control.policy import Mode, PolicyInput
from rbla_ros.evaluation.epa import (
    effective_inertia_kinetic,
    evaluate,
    paper_policy,
    size_spring,
    TABLE1,
    Vehicle,
)
from rbla_ros.evaluation.optimize import optimize, Problem
from rbla_ros.jit import DISABLE_ENV
from rbla_ros.model.cycle import load_cycle

T = TypeVar('T')
BEFORE = 'e7aa6d2'
#: The controller's per-decision cost: ModePolicy.decide on the rig's thresholds, a stream of
#: samples that brakes, holds and launches (run the same here and in revision REV).
DECIDE = """
import time
from rbla_ros.control.policy import ModePolicy, PolicyConfig, PolicyInput
policy = ModePolicy(PolicyConfig(spring_angle_max_rad=4.8, charge_lookahead_rad=0.25,
                                 discharge_lookahead_rad=0.2, recovery_s=0.25))
inputs = [PolicyInput(now_ns=i * 1_000_000, demand=(-2.0, 0.0, 2.0)[(i // 3000) % 3],
                      spring_angle_rad=(i % 3000) * 0.0015, axle_speed_rad_s=12.0,
                      sample_time_ns=i * 1_000_000) for i in range(60_000)]
for x in inputs[:1000]: policy.decide(x)
t = time.perf_counter()
for x in inputs: policy.decide(x)
print(f'ModePolicy.decide {1e6 * (time.perf_counter() - t) / len(inputs):.2f} us a decision')
"""
OLD_RUN = DECIDE + """
import time
from rbla_ros.evaluation.epa import evaluate, TABLE1
from rbla_ros.evaluation.optimize import optimize, Problem
from rbla_ros.model.cycle import load_cycle
c = load_cycle(); evaluate(TABLE1, c)
t = time.perf_counter()
for _ in range(50): r = evaluate(TABLE1, c)
ms = 1e3 * (time.perf_counter() - t) / 50
print(f'evaluation {ms:.3f} ms, released {r.spring_released_j!r}')
out = optimize(Problem(c), maxiter=GENERATIONS)
print(f'optimization {out.wall_s:.1f} s, {out.evaluations} evaluations, '
      f'eta_obj {-out.objective:.4f}')
"""


def reference(cycle: object, *, policy: bool = False) -> tuple[float, float]:
    """(E, spring energy released) by the same steps, inline; with ``policy``, the mode from
    ModePolicy.decide on a PolicyInput each step (the evaluation before the kernel)."""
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
    mode_of = paper_policy(d.theta_smax)
    th, e, rel = 0.0, 0.0, 0.0
    for i in range(1, len(t)):
        dt = t[i] - t[i - 1]
        a = (v[i] - v[i - 1]) / dt
        dx = 0.5 * (v[i] + v[i - 1]) * dt
        th0 = th
        if policy:
            now = round(t[i - 1] * 1e9)
            mode = mode_of.decide(PolicyInput(now_ns=now, demand=a, spring_angle_rad=th0,
                                              axle_speed_rad_s=v[i - 1] / r,
                                              sample_time_ns=now)).mode
            brake, launch = mode is Mode.BRAKE, mode is Mode.LAUNCH
        else:
            brake, launch = a < 0 and th0 < d.theta_smax, a > 0 and th0 > 0
        if brake:
            th = th0 - g_b * dx
            if abs(a_b * th) > abs(a):
                th = max(th0, a / a_b)
            th = min(th, d.theta_smax)
        elif launch:
            th = th0 - g_l * dx
            if a_l * th > a:
                th = min(th0, a / a_l)
            th = max(th, 0.0)
            rel += 0.5 * k * (th0 * th0 - th * th)
        if v[i] > v[i - 1]:
            e += 0.5 * m * (v[i] ** 2 - v[i - 1] ** 2)
    return e, rel


def timed(func: Callable[[], T], repeats: int) -> tuple[float, T]:
    out = func()
    start = time.perf_counter()
    for _ in range(repeats):
        out = func()
    return (time.perf_counter() - start) / repeats, out


def main() -> int:
    args = [a for a in sys.argv[1:] if not a.startswith('--')]
    before = sys.argv[sys.argv.index('--before') + 1] if '--before' in sys.argv else BEFORE
    if before in args:
        args.remove(before)
    repeats = int(args[0]) if args else 200
    generations = int(args[1]) if len(args) > 1 else 200
    cycle = load_cycle()
    core, r = timed(lambda: evaluate(TABLE1, cycle), repeats)
    os.environ[DISABLE_ENV] = '1'
    interpreted, ri = timed(lambda: evaluate(TABLE1, cycle), max(repeats // 10, 5))
    del os.environ[DISABLE_ENV]
    ref, (e, rel) = timed(lambda: reference(cycle), max(repeats // 10, 5))
    per_step, (e2, rel2) = timed(lambda: reference(cycle, policy=True), max(repeats // 20, 3))
    for name, (ee, rr) in (('reference', (e, rel)),
                           ('interpreted', (ri.e_j, ri.spring_released_j)),
                           ('per-step policy', (e2, rel2))):
        assert abs(ee / r.e_j - 1) <= 1e-9, name
        assert abs(rr / r.spring_released_j - 1) <= 1e-9, name
    print(f'one full-UDDS evaluation of Table 1 ({len(cycle.t_s)} samples), {repeats} repeats:')
    print(f'  evaluate, numba-compiled kernel and loop    : {1e3 * core:8.3f} ms')
    print(f'  plain-Python per-step reference (inline rule): {1e3 * ref:8.3f} ms')
    print(f'  evaluate interpreted (RBLA_NO_JIT=1)         : {1e3 * interpreted:8.3f} ms')
    print(f'  per-step ModePolicy + PolicyInput (before)   : {1e3 * per_step:8.3f} ms')
    print(f'  ratio to the reference {core / ref:.3f}; to the per-step policy '
          f'{core / per_step:.4f}; target <= 1 ms: {"met" if core <= 1e-3 else "not met"}')
    print(f'  energies agree to 1e-9: E {r.e_j / 1e3:.3f} kJ, released '
          f'{r.spring_released_j / 1e3:.3f} kJ')
    here = subprocess.run([sys.executable, '-c', DECIDE], cwd=ROOT, capture_output=True,
                          text=True, check=True, env=os.environ | {'PYTHONPATH': str(ROOT)})
    print(f'\nthe controller, per decision (the kernel interpreted): {here.stdout.strip()}')
    print(f'\noptimization, {generations} generations x 15 x 8, physical objective, builder '
          'constraints:')
    out = optimize(Problem(cycle), maxiter=generations)
    print(f'  compiled   : {out.wall_s:6.1f} s, {out.evaluations} evaluations, eta_obj '
          f'{-out.objective:.4f} mpg, active: {[c.name for c in out.active]}')
    os.environ[DISABLE_ENV] = '1'
    slow = optimize(Problem(cycle), maxiter=generations)
    del os.environ[DISABLE_ENV]
    print(f'  interpreted: {slow.wall_s:6.1f} s, {slow.evaluations} evaluations, eta_obj '
          f'{-slow.objective:.4f} mpg (the same optimum: {slow.design == out.design})')
    print(f'  speed-up {slow.wall_s / out.wall_s:.1f}x')
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(['git', 'archive', before, 'rbla_ros'], cwd=ROOT,
                                 capture_output=True, check=True).stdout
        subprocess.run(['tar', '-x', '-C', tmp], input=archive, check=True)
        done = subprocess.run([sys.executable, '-c', OLD_RUN.replace('GENERATIONS',
                                                                    str(generations))],
                              cwd=tmp, env=os.environ | {'PYTHONPATH': tmp},
                              capture_output=True, text=True, check=True)
        print(f'  revision {before} (before; its default objective, (29); and its controller):')
        for line in done.stdout.splitlines():
            print(f'    {line}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
