"""Design tools v2: a buildable default optimum, the compiled evaluation, the HWFET.

Every expected number here is derived in the test from the paper's equations or the trace
itself, never taken from the code's output.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from conftest import ROOT
import pytest

from rbla_ros.control.policy import Mode, PolicyInput
from rbla_ros.evaluation.constraints import builder_constraints, BuildLimits
from rbla_ros.evaluation.epa import (
    A228,
    Design,
    effective_inertia_kinetic,
    evaluate,
    paper_policy,
    TABLE1,
    Vehicle,
)
from rbla_ros.evaluation.optimize import optimize, Problem
from rbla_ros.model.cycle import load_cycle, MPH

#: Today's (issue 13's) degenerate optimum of (29), which does nothing on a car.
DEGENERATE = Design.from_table_units({'R_A': 1.016, 'R_BL': 1.013, 'R_BB': 1.019, 'R_s': 3.919,
                                      'theta_smax': 16.0, 'N_a': 137.8, 'd_s': 2.089,
                                      'D_s': 9.432})


def spring_by_hand(d: Design) -> tuple[float, float]:
    """(k_theta, sigma at theta_smax) from Eqs. (16)-(18), written out here."""
    e = 196.5e9  # A228, §5
    k = d.d_s ** 4 * e / (64.0 * d.d_coil * d.n_a)  # (16)
    c = d.d_coil / d.d_s
    k_i = (4 * c * c - c - 1) / (4 * c * (c - 1))  # (18)
    return k, 32.0 * k_i * k * d.theta_smax / (math.pi * d.d_s ** 3)  # (17)


def test_the_default_optimum_is_buildable() -> None:
    """The default search (physical objective, builder's constraints, 200 generations, seed 1:
    what `rbla_design optimize` runs) must return a design that meets each constraint,
    checked here from the formulas themselves, and whose ratios a derailleur can shift:
    adjacent ratios one tooth apart on a 16-tooth sprocket at least (17/16).  A design like
    today's, with every ratio within 2 % of 1, fails here."""
    problem = Problem(load_cycle())
    out = optimize(problem)
    d = out.design
    assert out.feasible, [str(c) for c in out.constraints if not c.ok]
    # The ratios: spread as a derailleur needs, and nowhere near all-equal.
    assert d.ra / d.rb_l >= 17 / 16 and d.rb_b / d.ra >= 17 / 16
    assert d.rb_b / d.rb_l >= (17 / 16) ** 2
    assert not all(abs(x - 1.0) < 0.02 for x in (d.ra, d.rb_l, d.rb_b))
    # The spring, by hand: §5's three, then the builder's.
    k, sigma = spring_by_hand(d)
    c = d.d_coil / d.d_s
    assert d.rb_l < d.ra < d.rb_b and 4 <= c <= 12 and sigma <= 1030e6
    assert d.d_s >= 3e-3  # wire
    assert d.d_coil + d.d_s <= 0.220  # envelope: outside diameter
    turns = d.theta_smax / (2 * math.pi)
    assert d.d_s * (d.n_a + 1 + turns) <= 1.000  # envelope: body length at full wind
    arbor = (16 * k * d.theta_smax / (math.pi * 100e6)) ** (1 / 3)
    assert d.n_a * d.d_coil / (d.n_a + turns) - d.d_s >= 1.1 * arbor  # coil on its arbor
    # Fatigue: each launch at n_f = 1.25 times its stress, at or below the endurance limit
    # (a life of millions of load cycles, so Miner's sum reaches 1 just above it).
    r = evaluate(d, problem.cycle)
    runs = 13_500 * 15 * 1609.344 / problem.cycle.distance_m()
    assert r.releases * runs > 1e6
    worst = max(r.launch_angles())
    assert 1.25 * sigma * worst / d.theta_smax <= 1030e6 * (1 + 1e-9)
    # And it is a real spring that releases energy (today's degenerate one releases 0.001 % of
    # E), though its mass costs about as much as it gives: eta_obj is near eta0.
    assert r.released_gain > 0.02 > 20 * evaluate(DEGENERATE, problem.cycle).released_gain
    assert out.objective == pytest.approx(-r.eta_released_mpg, rel=1e-12)
    # The optimizer says what it leans on: the fatigue margin, here.
    assert any(x.name.startswith('fatigue') for x in out.active), [str(x) for x in out.active]


def test_todays_degenerate_optimum_breaks_the_builders_constraints() -> None:
    """Its ratios step 0.3 % and 0.3 % (R_A / R_BL = 1.016 / 1.013), below a one-tooth step
    on 16 teeth (6.25 %), and its wire is 2.09 mm, below 3 mm."""
    broken = {c.name for c in builder_constraints(DEGENERATE, A228, BuildLimits()) if not c.ok}
    assert {'wire diameter', 'launch step R_A / R_BL', 'brake step R_BB / R_A'} <= broken
    problem = Problem(load_cycle())
    assert problem(problem.start(DEGENERATE)) > 999.0  # the default objective refuses it


def test_the_paper_measure_still_reproduces_the_degenerate_optimum() -> None:
    """§5 as printed ((29), §5's constraints only) from the same start drives the ratios
    together: a short run already has R_A - R_BL under 10 % of Table 1's 0.19."""
    problem = Problem(load_cycle(), measure='paper', limits=None)
    out = optimize(problem, maxiter=40, seed=1)
    assert -out.objective > 27.4  # (29) says it beats no RBLA; the physical measure does not
    assert out.design.ra - out.design.rb_l < 0.1 * (TABLE1.ra - TABLE1.rb_l)


def per_step(design: Design, cycle_name: str) -> tuple[float, float, float]:
    """(E, E_L, released) by the controller's own object API, one PolicyInput a step: the
    evaluation as it was before the compiled kernel."""
    cycle = load_cycle(cycle_name)
    veh = Vehicle()
    policy = paper_policy(design.theta_smax)
    k, _ = spring_by_hand(design)
    m, r = veh.mass_kg, veh.wheel_radius_m
    g_b = design.rs * (design.ra - design.rb_b) / (2 * r)
    g_l = design.rs * (design.ra - design.rb_l) / (2 * r)
    j_b = effective_inertia_kinetic(veh.inertia, design.ra, design.rb_b, design.rs)
    j_l = effective_inertia_kinetic(veh.inertia, design.ra, design.rb_l, design.rs)
    a_b = design.rs * (design.ra - design.rb_b) * r * k / (2 * (j_b + m * r * r))
    a_l = design.rs * (design.ra - design.rb_l) * r * k / (2 * (j_l + m * r * r))
    t, v = cycle.t_s.tolist(), cycle.v_m_s.tolist()
    th = x = e = e_l = rel = 0.0
    for i in range(1, len(t)):
        dt = t[i] - t[i - 1]
        a = (v[i] - v[i - 1]) / dt
        dx = 0.5 * (v[i] + v[i - 1]) * dt
        th0, x0 = th, x
        now = round(t[i - 1] * 1e9)
        mode = policy.decide(PolicyInput(now_ns=now, demand=a, spring_angle_rad=th0,
                                         axle_speed_rad_s=v[i - 1] / r,
                                         sample_time_ns=now)).mode
        if mode is Mode.BRAKE:
            th = th0 - g_b * dx
            if abs(a_b * th) > abs(a):
                th = max(th0, a / a_b)
            th = min(th, design.theta_smax)
        elif mode is Mode.LAUNCH:
            th = th0 - g_l * dx
            if a_l * th > a:
                th = min(th0, a / a_l)
            th = max(th, 0.0)
            x = (th0 - th) / (g_l * dt)
            rel += 0.5 * k * (th0 * th0 - th * th)
        if v[i] > v[i - 1]:
            e += 0.5 * m * (v[i] ** 2 - v[i - 1] ** 2)
            e_l += 0.5 * m * (x * x - x0 * x0)
    return e, e_l, rel


@pytest.mark.parametrize('cycle_name', ['udds', 'hwfet'])
@pytest.mark.parametrize('design', [TABLE1, Design.from_table_units(
    {'R_A': 1.05, 'R_BL': 0.58, 'R_BB': 1.22, 'R_s': 3.87, 'theta_smax': 19.07, 'N_a': 65.95,
     'd_s': 12.68, 'D_s': 148.7})], ids=['table1', 'buildable'])
def test_the_compiled_evaluation_equals_the_per_step_policy(design: Design,
                                                            cycle_name: str) -> None:
    """The energies of the compiled loop equal those of the controller's per-step API to
    1e-9 relative (the issue's bound), on both cycles."""
    e, e_l, rel = per_step(design, cycle_name)
    r = evaluate(design, load_cycle(cycle_name))
    assert r.e_j == pytest.approx(e, rel=1e-9)
    assert r.e_l_j == pytest.approx(e_l, rel=1e-9)
    assert r.spring_released_j == pytest.approx(rel, rel=1e-9)


def test_hwfet_energy_from_the_trace_and_the_urban_claim() -> None:
    """E (19) for 1150 kg on the HWFET, from the CSV read here: 1/2 m sum over rising steps of
    (v_i^2 - v_i-1^2), mph x 0.44704.  Then Table 1's gain (the spring energy released over E)
    on each cycle: the city must gain more than the highway (§5's urban claim)."""
    with (ROOT.parent / 'shared' / 'data' / 'hwfet.csv').open(encoding='utf-8') as handle:
        rows = [(float(r['time_s']), float(r['speed_mph']) * MPH)
                for r in csv.DictReader(handle)]
    assert len(rows) == 766 and rows[-1][0] == 765.0
    v = [s for _, s in rows]
    e = 0.5 * 1150.0 * sum(b * b - a * a for a, b in zip(v, v[1:], strict=False) if b > a)
    hw = evaluate(TABLE1, load_cycle('hwfet'))
    assert hw.e_j == pytest.approx(e, rel=1e-12)
    assert 1.2e6 < e < 1.5e6  # about 0.55 of the UDDS's 2413 kJ: fewer stops, one long run
    _, _, rel_hw = per_step(TABLE1, 'hwfet')
    e_city, _, rel_city = per_step(TABLE1, 'udds')
    assert rel_city / e_city > rel_hw / e  # urban claim, from the reference loop
    city = evaluate(TABLE1, load_cycle('udds'))
    assert city.released_gain > hw.released_gain
    assert city.spring_released_j / city.e_j == pytest.approx(rel_city / e_city, rel=1e-9)


def test_the_packaged_hwfet_is_the_shared_trace() -> None:
    from rbla_ros.model.cycle import HWFET_PATH

    data = [ln for ln in HWFET_PATH.read_text(encoding='utf-8').splitlines()
            if not ln.startswith('#')]
    shared = (ROOT.parent / 'shared' / 'data' / 'hwfet.csv').read_text(
        encoding='utf-8').splitlines()
    assert data == shared


def test_bad_limits_and_bounds_name_what_is_wrong(tmp_path: Path) -> None:
    from rbla_ros.errors import ConfigError

    with pytest.raises(ConfigError, match=r'^constraints\.min_wire: is not a build limit'):
        BuildLimits.from_mapping({'min_wire': 3})
    with pytest.raises(ConfigError, match=r'^min_ratio_step'):
        BuildLimits(min_ratio_step=1.0)
    with pytest.raises(ConfigError, match=r'^bounds\.D_s'):
        Problem(load_cycle(), bounds_override={'D_s': (50.0, 10.0)})
