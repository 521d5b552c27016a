"""The §5 cycle evaluation against E from the trace and against hand-worked tiny cycles."""

from __future__ import annotations

from pathlib import Path

from conftest import ROOT
import numpy as np
import pytest

from rbla_ros.errors import ConfigError
from rbla_ros.evaluation.constraints import check_design
from rbla_ros.evaluation.design_file import load_design
from rbla_ros.evaluation.epa import (
    Design,
    evaluate,
    size_spring,
    TABLE1,
    Vehicle,
)
from rbla_ros.model.cycle import DriveCycle, load_cycle
from rbla_ros.model.design import InertiaInputs

#: No rotating parts, so J = 0 and the spring's acceleration is R_s (R_A - R_B) k / (2 m r_w).
BARE = Vehicle(mass_kg=1000.0, wheel_radius_m=0.5, eta0_mpg=20.0,
               inertia=InertiaInputs(j_w=0.0, j_d=0.0, d_a1=0.0, d_b1=0.0, d_s1=0.0))
#: R_A 2, R_BL 1, R_BB 3, R_s 1: with r_w = 0.5 the spring turns R_s (R_A - R_B) / (2 r_w) =
#: -1 rad per metre in RB and +1 rad/m in LA.  The coil sizes only enter the mass.
TOY = Design(ra=2.0, rb_l=1.0, rb_b=3.0, rs=1.0, theta_smax=100.0, n_a=50.0, d_s=0.01,
             d_coil=0.1)


def cycle(t: list[float], v: list[float]) -> DriveCycle:
    return DriveCycle(np.asarray(t, dtype=np.float64), np.asarray(v, dtype=np.float64))


def test_e_for_1150_kg_is_the_trace_sum_exactly() -> None:
    """E (19) from udds.csv, read here with the csv module and summed in order: equal in
    floating point to ``cycle``'s E, and 2413.19 kJ (the sedan demo's figure)."""
    import csv

    rows = [line for line in (ROOT / 'rbla_ros' / 'data' / 'udds.csv').read_text(
        encoding='utf-8').splitlines() if line and not line.startswith('#')]
    v = [float(r['speed_mph']) * 0.44704 for r in csv.DictReader(rows)]
    e = 0.0
    for i in range(1, len(v)):
        if v[i] > v[i - 1]:
            e += 0.5 * 1150.0 * (v[i] ** 2 - v[i - 1] ** 2)
    assert len(v) == 1370
    assert evaluate(TABLE1, load_cycle()).e_j == e
    assert e == pytest.approx(2413.19e3, abs=10.0)


def test_brake_to_stop_then_launch_by_hand() -> None:
    """v = 2, 1, 0, 1, 2 m/s at t = 0..4 s, m = 1000 kg, k = 1 N·m/rad (so weak that (22) and
    (25) always apply: the spring's acceleration is k theta / 1000 <= 0.002 m/s^2 < 1).

    RB: dx = 1.5 then 0.5 m (21), theta = 1.5 then 2.0 rad (22).
    LA: dx = 0.5 then 1.5 m, theta = 1.5 then 0 rad (25); x_c = 0.5 then 1.5 m/s (28).
    E = 1/2 1000 ((1 - 0) + (4 - 1)) = 2000 J (19); E_L = 1/2 1000 (0.25 + (2.25 - 0.25)) =
    1125 J (29); the spring released 1/2 k (2^2 - 0) = 2 J.  eta = 20 (1 + 1125/2000) = 31.25.
    """
    r = evaluate(TOY, cycle([0, 1, 2, 3, 4], [2, 1, 0, 1, 2]), BARE, k_theta=1.0)
    assert r.mode == ['idle', 'brake', 'brake', 'launch', 'launch']
    assert r.theta == pytest.approx([0.0, 1.5, 2.0, 1.5, 0.0])
    assert r.x_c_dot == pytest.approx([0.0, 0.0, 0.0, 0.5, 1.5])
    assert r.e_j == pytest.approx(2000.0)
    assert r.e_l_j == pytest.approx(1125.0)
    assert r.spring_released_j == pytest.approx(2.0) and r.spring_absorbed_j == pytest.approx(2.0)
    assert r.eta_mpg == pytest.approx(31.25)


def test_a_stiff_spring_stops_short_and_the_limit_clamps() -> None:
    """k = 1000 N·m/rad: the spring's acceleration is 1 m/s^2 per rad (J = 0).

    v = 1, 0.5, 1: RB with dx = 0.75 m would give theta = 0.75 rad (22) and 0.75 m/s^2 (23),
    more than the trace's 0.5, so theta = 0.5 rad, where (23) equals it (24).  LA: (25) gives
    0.5 - 0.75 < 0, so theta = 0 and x_c = 0.5 m/s (28).  E = 1/2 1000 (1 - 0.25) = 375 J;
    E_L = 1/2 1000 (0.25 - 0) = 125 J, equal here to the 1/2 1000 0.5^2 = 125 J released.
    A weak spring (k = 1) with theta_smax = 1 rad and v = 3, 0, 0: (22) gives 1.5 rad, clamped
    to 1; then at rest the spring holds (idle).
    """
    r = evaluate(TOY, cycle([0, 1, 2], [1.0, 0.5, 1.0]), BARE, k_theta=1000.0)
    assert r.theta == pytest.approx([0.0, 0.5, 0.0])
    assert r.x_c_dot == pytest.approx([0.0, 0.0, 0.5])
    assert r.e_j == pytest.approx(375.0) and r.e_l_j == pytest.approx(125.0)
    assert r.spring_released_j == pytest.approx(125.0)
    capped = Design(**{**TOY.__dict__, 'theta_smax': 1.0})
    r = evaluate(capped, cycle([0, 1, 2], [3.0, 0.0, 0.0]), BARE, k_theta=1.0)
    assert r.theta == pytest.approx([0.0, 1.0, 1.0])
    assert r.mode == ['idle', 'brake', 'idle']


def test_table1_spring_sizing() -> None:
    """Table 1, ASTM A228 (E = 196.5 GPa): k = d^4 E / (64 D N) = 0.0174^4 196.5e9 /
    (64 0.202 53) = 26.29 N·m/rad (16); C = 202/17.4 = 11.61; K_i = (4C^2 - C - 1) /
    (4C (C - 1)) = 1.0687 (18); OD = D + d = 219.4 mm; L = N_a d = 922.2 mm."""
    s = size_spring(TABLE1)
    assert s.k_theta == pytest.approx(0.0174 ** 4 * 196.5e9 / (64 * 0.202 * 53))
    assert s.k_theta == pytest.approx(26.29, abs=0.01)
    assert s.index == pytest.approx(11.609, abs=1e-3) and s.k_i == pytest.approx(1.0687, abs=1e-4)
    assert s.outer_diameter_m == pytest.approx(0.2194) and s.length_m == pytest.approx(0.9222)


def design_file(tmp_path: Path, text: str) -> str:
    path = tmp_path / 'design.yaml'
    path.write_text(text, encoding='utf-8')
    return str(path)


GOOD = ('design: {R_A: 2.23, R_BL: 2.04, R_BB: 3.35, R_s: 0.34, theta_smax: 18.8, N_a: 53,'
        ' d_s: 17.4, D_s: 202}\n')


@pytest.mark.parametrize(('text', 'name'), [
    (GOOD.replace(' N_a: 53,', ''), 'N_a'),  # missing
    (GOOD.replace('d_s: 17.4', 'd_s: 25'), 'd_s'),  # out of bounds
    (GOOD.replace('R_BL: 2.04', 'R_BL: 2.5'), 'R_BL < R_A < R_BB'),  # broken constraint
    (GOOD.replace('D_s: 202', 'D_s: 60'), '4 <= C <= 12'),  # C = 3.4
    (GOOD.replace('theta_smax: 18.8', 'theta_smax: 30'), 'sigma <= limit'),  # 1630 MPa
    (GOOD.replace('R_s: 0.34', 'R_s: fast'), 'R_s'),  # not a number
    (GOOD + 'material: unobtainium\n', 'material'),
    ('design: 3\n', 'design'),
])
def test_bad_design_files_name_what_is_wrong(tmp_path: Path, text: str, name: str) -> None:
    with pytest.raises(ConfigError) as err:
        load_design(design_file(tmp_path, text))
    assert err.value.name == name, str(err.value)


def test_the_table1_file_loads() -> None:
    design, material, vehicle = load_design(str(ROOT / 'config' / 'table1.yaml'))
    assert design == TABLE1 and material.name == 'ASTM A228 steel'
    assert vehicle.mass_kg == 1150.0
    check_design(design, material)


def test_the_optimizer_finds_table1s_level_without_being_shown_it() -> None:
    """Differential evolution from a random start (Table 1 not in the population; seed 1) on a
    reduced budget (5 generations of 5 x 8) under Table 1's bounds and §5's constraints.

    Its first generation's best is below Table 1's eta_obj (31) (25.40 mpg by the same
    evaluation: the Table 1 spring weighs 82 kg by the paper's own mass formula), so the search
    itself has to climb past the paper's optimum; the design it returns must be feasible and
    at least as good.  A search that does not evolve, or ignores the constraints, fails here.
    """
    from rbla_ros.evaluation.optimize import optimize, Problem

    problem = Problem(load_cycle(), measure='paper', limits=None)  # §5 as printed
    table1 = problem.eta_obj(TABLE1)[0]
    out = optimize(problem, maxiter=5, popsize=5, seed=1, from_table1=False)
    assert -out.history[0] < table1  # the start is worse than the paper's design
    check_design(out.design)
    assert problem.eta_obj(out.design)[0] > table1
    assert out.objective == pytest.approx(-problem.eta_obj(out.design)[0], rel=1e-12)
    assert len(out.history) == 5 and out.history == sorted(out.history, reverse=True)


def test_a_reduced_problem_searches_only_its_free_variables() -> None:
    """Holding seven variables at Table 1 leaves one bound (R_s, 0.3..4.0) and designs that
    keep the seven."""
    from rbla_ros.evaluation.optimize import Problem

    held = {n: v for n, v in TABLE1.table_units().items() if n != 'R_s'}
    problem = Problem(load_cycle(), fixed=held)
    assert problem.free == ('R_s',) and problem.bounds == [(0.3, 4.0)]
    design = problem.design(np.array([1.5]))
    assert design.rs == 1.5 and design.ra == TABLE1.ra and design.d_s == TABLE1.d_s
    with pytest.raises(ConfigError, match='^fixed: R_X is not a design variable'):
        Problem(load_cycle(), fixed={'R_X': 1.0})


def test_rbla_design_command_line(tmp_path: Path) -> None:
    """Each subcommand prints its table and writes its plot; a bad file exits 2 naming it."""
    import subprocess
    import sys

    bad = tmp_path / 'bad.yaml'
    bad.write_text(GOOD.replace('R_BL: 2.04', 'R_BL: 2.5'), encoding='utf-8')
    commands = {
        'cycle': ('cycle', str(ROOT / 'config' / 'table1.yaml'), '--png',
                  str(tmp_path / 'f7.png')),
        'launch': ('launch', '--png', str(tmp_path / 'f4.png')),
        'spring': ('spring', '--material', 'CNT', '--png', str(tmp_path / 's.png')),
        'optimize': ('optimize', '--measure', 'paper', '--maxiter', '2', '--popsize', '3',
                     '--png', str(tmp_path / 'c.png')),
        'report': ('report', '--maxiter', '10', '--markdown', str(tmp_path / 'r.md'), '--png',
                   str(tmp_path / 'r.png')),
        'bad': ('cycle', str(bad)),
    }
    # All at once: each is a process of its own, and most of each is its start-up.
    procs = {name: subprocess.Popen([sys.executable, '-m', 'rbla_ros.evaluation.cli', *args],
                                    cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True) for name, args in commands.items()}
    runs = {}
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=120)
        runs[name] = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)

    done = runs['cycle']
    assert done.returncode == 0, done.stderr
    assert 'E, cycle energy (19)' in done.stdout and '2413.19 kJ' in done.stdout
    assert (tmp_path / 'f7.png').stat().st_size > 10_000
    done = runs['launch']
    assert done.returncode == 0 and 'omega 0.4582 rad/s' in done.stdout
    assert (tmp_path / 'f4.png').is_file()
    done = runs['spring']
    assert done.returncode == 0 and 'carbon nanotube' in done.stdout
    assert (tmp_path / 's.png').is_file()
    done = runs['optimize']
    assert done.returncode == 0 and 'generation    2/2' in done.stdout, done.stdout
    assert 'WARNING: (29) is not an energy' in done.stdout  # §5 as printed, with the warning
    assert (tmp_path / 'c.png').is_file()
    done = runs['report']
    assert done.returncode == 0 and '82.0 kg' in done.stdout
    assert "§5's urban claim" in done.stdout
    assert (tmp_path / 'r.png').is_file()
    assert (tmp_path / 'r.md').read_text(encoding='utf-8').startswith('| item | paper |')
    done = runs['bad']
    assert done.returncode == 2 and 'R_BL < R_A < R_BB' in done.stderr


def test_report_rows_the_paper_contradicts() -> None:
    """Derived here: 260 mi at 27.4 -> 28.8 mpg saves 260 (1/27.4 - 1/28.8) = 0.4613 gal, $1.55
    at $3.36; $81.25 needs 81.25 / 3.36 / 0.0017741 = 13,630 mi.  The paper's spring-mass
    formula on Table 1: pi 8050 53 0.202 0.0174^2 = 81.97 kg."""
    from rbla_ros.evaluation.reproduction import annual_saving_usd, miles_for_saving, rows

    assert annual_saving_usd(260.0, 27.4, 28.8) == pytest.approx(1.55, abs=0.005)
    assert miles_for_saving(81.25, 27.4, 28.8) == pytest.approx(13630, abs=5)
    table = {r.item: r for r in rows(load_cycle())}
    assert '82.0 kg' in table['Table 1 spring: mass'].ours
    assert '2413.19 kJ' in table['E for 1150 kg on the UDDS (19)'].ours


def test_cnt_tube_by_hand() -> None:
    """§5's CNT tube (1.49 m, OD 0.019 m, ID 0.012 m), G = E / 2.6 = 423.1 GPa (nu = 0.3,
    assumed): J_p = pi (0.019^4 - 0.012^4) / 32 = 1.0758e-8 m^4, k = G J_p / L = 3054.8
    N·m/rad; theta_max = sigma L / (G OD) = 32e9 1.49 / (423.1e9 0.019) = 5.931 rad; mass
    1400 pi/4 (0.019^2 - 0.012^2) 1.49 = 0.3555 kg (§5: 0.345 kg)."""
    from rbla_ros.evaluation.epa import CNT, CNT_TUBE, size_tube

    t = size_tube(*CNT_TUBE, CNT)
    assert t.k_theta == pytest.approx(3054.8, abs=0.1)
    assert t.max_angle_rad == pytest.approx(5.931, abs=1e-3)
    assert t.mass_kg == pytest.approx(0.3555, abs=1e-4)
