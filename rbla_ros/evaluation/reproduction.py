"""The reproduction table of ``rbla_design report``: each figure §4-§5 print, against this code.

Pure core.  Each row holds the paper's value as printed, this project's value, the difference,
and the reason for it.  Where the paper disagrees with itself the row says so with numbers.
Nothing here is tuned to reach the paper's figure.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from rbla_ros.evaluation.epa import (
    CNT,
    CNT_TUBE,
    CycleResult,
    Design,
    evaluate,
    L100KM_MPG,
    size_tube,
    TABLE1,
    Vehicle,
)
from rbla_ros.model.cycle import DriveCycle
from rbla_ros.model.design import LaunchResponse
from rbla_ros.model.sedan import SEDAN

#: §5: "average annual driving miles in the US (418 km, 260 mi)", $3.36 a gallon, $325 cost.
PAPER_MILES = 260.0
PRICE_USD_GAL = 3.36
COST_USD = 325.0
PAPER_SAVING_USD = 81.25
KG_PER_LB = 0.45359237


@dataclass(frozen=True)
class Row:
    """One line of the table."""

    item: str
    paper: str
    ours: str
    difference: str
    reason: str


def _pct(ours: float, paper: float) -> str:
    return f'{100.0 * (ours / paper - 1.0):+.1f}%'


def annual_saving_usd(miles: float, eta0: float, eta: float,
                      price: float = PRICE_USD_GAL) -> float:
    """Fuel cost saved in a year of ``miles`` when eta0 mpg becomes eta mpg [USD]."""
    return miles * (1.0 / eta0 - 1.0 / eta) * price


def miles_for_saving(saving: float, eta0: float, eta: float,
                     price: float = PRICE_USD_GAL) -> float:
    """The yearly miles at which the saving is ``saving`` [mi]."""
    return saving / (price * (1.0 / eta0 - 1.0 / eta))


def mpg_at_epsilon(eps_mpg_per_kg: float) -> float:
    """The fuel economy at which 0.7 L/100 km per 100 kg is ``eps`` mpg per kg.

    d(mpg)/d(L/100 km) = -235.215 / L^2, so eps = 235.215 * 0.007 / L^2 and
    L = sqrt(235.215 * 0.007 / eps); the economy is 235.215 / L.
    """
    return L100KM_MPG / math.sqrt(L100KM_MPG * 0.007 / eps_mpg_per_kg)


def rows(cycle: DriveCycle, vehicle: Vehicle | None = None,
         optimum: CycleResult | None = None) -> list[Row]:
    """The reproduction rows for the UDDS ``cycle`` (``optimum``: an optimized design's result)."""
    vehicle = vehicle or Vehicle()
    hold = evaluate(TABLE1, cycle, vehicle)
    zero = evaluate(TABLE1, cycle, vehicle, rb_attributed='zero')
    eta0 = vehicle.eta0_mpg
    released_gain = hold.spring_released_j / hold.e_j
    eta_released = eta0 * (1.0 + released_gain)
    s = hold.spring
    v = cycle.v_m_s
    stops = int(sum(1 for a, b in zip(v[:-1], v[1:], strict=True) if a > 0.0 and b == 0.0))
    km = cycle.distance_m() / 1e3
    out = [
        Row('UDDS: distance, duration, top speed, stops',
            '12.0 km, 22.8 min, 90 km/h, 18 stops',
            f'{km:.2f} km, {cycle.duration_s / 60:.1f} min, {3.6 * float(v.max()):.1f} km/h, '
            f'{stops} stops', f'{_pct(km, 12.0)} distance',
            'the packaged 40 CFR 86 App. I trace; the paper rounds, and counts 18 stops where '
            'the trace comes to rest 17 times after moving'),
        Row('E for 1150 kg on the UDDS (19)', 'not printed',
            f'{hold.e_j / 1e3:.2f} kJ', '-',
            "sum over the rising steps of the trace; equal in floating point to the test's "
            'own sum (test_epa)'),
        Row('Table 1 design: eta by (30)', '27.4 -> 28.8 mpg (+5.1%)',
            f'{eta0:g} -> {hold.eta_mpg:.2f} mpg ({100 * hold.gain:+.2f}%) with E_L by (29)',
            f'{100 * hold.gain - 5.1:+.2f} points',
            f'(29) as printed, x_c held through RB as §5 says of idle: E_L = '
            f'{hold.e_l_j / 1e3:.1f} kJ.  With x_c = 0 in RB, E_L = {zero.e_l_j / 1e3:.0f} kJ '
            f'({100 * zero.gain:+.0f}%): (29) counts the speed again at every accel-decel-accel '
            f'turn, so it is not an energy.  The spring energy actually released is '
            f'{hold.spring_released_j / 1e3:.1f} kJ, giving {eta_released:.2f} mpg '
            f'({100 * released_gain:+.2f}%)'),
        Row('Table 1 design: eta_obj (31), with the mass penalty', 'not printed',
            f'{hold.eta_obj_mpg:.2f} mpg (m_d {hold.m_d_kg:.1f} kg, eps '
            f'{hold.epsilon_mpg_per_kg:.4f} mpg/kg)', '-',
            "m_d: the spring by the paper's formula plus six 25 mm steel discs sized from "
            'config/sedan.yaml; eps converted from Reynolds and Kandlikar at 27.4 mpg'),
        Row('Table 1 spring: outer diameter', '219 mm', f'{1e3 * s.outer_diameter_m:.1f} mm',
            _pct(1e3 * s.outer_diameter_m, 219.0), 'D_s + d_s = 202 + 17.4'),
        Row('Table 1 spring: length', '933 mm', f'{1e3 * s.length_m:.1f} mm',
            _pct(1e3 * s.length_m, 933.0),
            'N_a d_s = 53 x 17.4 (close wound); 933 mm would be 53.6 coils'),
        Row('Table 1 spring: mass', '7.1 kg',
            f"{s.mass_paper_kg:.1f} kg by the paper's pi rho N_a D_s d_s^2; "
            f'{s.mass_wire_kg:.1f} kg of wire', _pct(s.mass_paper_kg, 7.1),
            "the paper's own formula on its own Table 1 gives 82 kg, not 7.1; the formula is "
            '4/pi times the wire volume times rho'),
        Row('Table 1 spring: stress at theta_smax (17)', '<= 1030 MPa (constraint)',
            f'{s.stress_pa / 1e6:.0f} MPa (C = {s.index:.2f}, K_i = {s.k_i:.4f})', 'holds',
            'k_theta = 26.29 N·m/rad with E = 196.5 GPa (A228 above 3 mm)'),
    ]
    low, high = (mpg_at_epsilon(e / KG_PER_LB) for e in (0.0018, 0.0040))
    out.insert(5, Row(
        'eps, fuel economy per mass', '0.0018-0.0040 mpg/lb (from 0.7 L/100 km per 100 kg)',
        f'{hold.epsilon_mpg_per_kg * KG_PER_LB:.4f} mpg/lb at {eta0:g} mpg',
        f'{hold.epsilon_mpg_per_kg * KG_PER_LB / 0.0040:.1f}x the top of the range',
        f'0.7 L/100 km per 100 kg is {hold.epsilon_mpg_per_kg:.4f} mpg/kg at {eta0:g} mpg; the '
        f'printed range is that conversion for cars of {low:.1f}-{high:.1f} mpg'))
    tube = size_tube(*CNT_TUBE, CNT)
    cnt_design = Design(**{**TABLE1.__dict__, 'theta_smax': tube.max_angle_rad})
    cnt = evaluate(cnt_design, cycle, vehicle, CNT, k_theta=tube.k_theta)
    cnt_released = cnt.spring_released_j / cnt.e_j
    cnt_mass = cnt.m_d_kg - cnt.masses['spring'] + tube.mass_kg
    cnt_obj = eta0 * (1.0 + cnt_released) - cnt.epsilon_mpg_per_kg * cnt_mass
    miles_needed = miles_for_saving(PAPER_SAVING_USD, eta0, 28.8)
    at_paper_miles = annual_saving_usd(PAPER_MILES, eta0, 28.8)
    out += [
        Row('annual saving at $3.36/gal', '$81.25 (260 mi, "418 km" a year)',
            f"${at_paper_miles:.2f} at 260 mi and the paper's 27.4 -> 28.8 mpg",
            f'{PAPER_SAVING_USD / at_paper_miles:.0f}x less',
            f'$81.25 needs {miles_needed:,.0f} mi a year (the US average is about 13,500); '
            '260 mi is the distance the paper converts to 418 km correctly, but it is about a '
            'week of driving, not a year'),
        Row('payback on $325', f'{COST_USD / PAPER_SAVING_USD:.1f} years at $81.25',
            f'{COST_USD / at_paper_miles:.0f} years at 260 mi; at {miles_needed:,.0f} mi with '
            f"this code's released-energy gain: "
            f'{COST_USD / annual_saving_usd(miles_needed, eta0, eta_released):.1f} years', '-',
            "the payback follows the mileage; the paper's own figures give 4.0 years"),
        Row('CNT spring (+18%; 1.49 m, 0.019/0.012 m, 0.345 kg)', '+18%, 0.345 kg',
            f'tube mass {tube.mass_kg:.3f} kg from its stated dimensions; with G = E/2.6 '
            f'(assumed), k = {tube.k_theta:.0f} N·m/rad and theta_max = '
            f"{tube.max_angle_rad:.2f} rad; on Table 1's ratios: {100 * cnt_released:+.2f}% "
            f'by the energy released, {100 * cnt.gain:+.2f}% by (29), eta_obj '
            f'{cnt_obj:.2f} mpg', _pct(tube.mass_kg, 0.345),
            '§5 gives E = 1100 GPa but no shear modulus, and no design variables or bounds '
            'for a tube, so the +18% optimum cannot be re-run; the row is indicative'),
    ]
    fig4 = LaunchResponse(ra=1.0, rb=0.4, rs=1.0, k_theta=4.5 * 180 / math.pi,
                          theta_s0=math.radians(240.0), m_c=SEDAN.mass_kg,
                          r_w=SEDAN.wheel_radius_m)
    out.append(Row('Fig. 4 launch (R_A 1, R_BL 0.4, R_s 1, 4.5 N·m/deg, 240 deg)',
                   'curves only; "within 2%" of the multibody model',
                   f'omega {fig4.omega:.4f} rad/s, spring empty at {fig4.time_to_top_speed:.3f} '
                   f's, {fig4.top_speed:.3f} m/s, peak {fig4.peak_acceleration:.3f} m/s^2',
                   '-', 'Eqs. (8)-(15); RK4 on Eq. (7) agrees to 0.1% (test_closed_forms)'))
    if optimum is not None:
        out.append(Row('optimized design: eta_obj (31)', "Table 1 is the paper's optimum",
                       f"{optimum.eta_obj_mpg:.2f} mpg against Table 1's "
                       f'{hold.eta_obj_mpg:.2f} mpg by the same code', '-',
                       "differential evolution under Table 1's bounds and §5's constraints"))
    return out


def urban_claim(per_cycle: dict[str, tuple[CycleResult, CycleResult, float]]) -> Row:
    """§5's claim that the RBLA matters most in urban driving, in numbers.

    ``per_cycle`` maps each cycle ('udds', 'hwfet') to (Table 1's result, the result of that
    cycle's own optimum, physical objective and builder constraints, the cycle's distance
    [m]).  The gain is the spring energy delivered over E (Eq. (30) before the mass); the
    net one is the physical (31).  The reason is worked from the numbers: how often each
    cycle charges the spring, and the load cycles that set the builder's fatigue limit.
    """
    from rbla_ros.evaluation.constraints import BuildLimits

    limits = BuildLimits()

    def pct(x: float) -> str:
        return f'{100 * x:+.2f}%'

    parts, per_km, life = [], {}, {}
    for name, (t1, best, distance) in per_cycle.items():
        per_km[name] = t1.releases / (distance / 1e3)
        life[name] = best.releases * limits.runs(distance)
        parts.append(f'{name}: Table 1 {pct(t1.released_gain)} ((29): {pct(t1.gain)}), '
                     f'{per_km[name]:.1f} launches a km; its own optimum '
                     f'{pct(best.released_gain)} before the mass, '
                     f'{pct(best.eta_released_mpg / best.eta0_mpg - 1)} net '
                     f'({best.m_build_kg:.1f} kg, {life[name]:.2g} load cycles in a life)')
    (c1, c_opt, _), (h1, h_opt, _) = per_cycle['udds'], per_cycle['hwfet']
    ratio = c1.released_gain / h1.released_gain if h1.released_gain > 0 else math.inf
    table1_holds = c1.released_gain > h1.released_gain
    optima_hold = c_opt.released_gain > h_opt.released_gain
    why = [f"Table 1's spring, the same on both, gains {ratio:.2f}x as much in the city: the "
           f"UDDS charges it {per_km['udds']:.1f} times a km against the HWFET's "
           f"{per_km['hwfet']:.1f}" + ('' if table1_holds else ', yet gains less')]
    if optima_hold:
        why.append("and each cycle's own optimum gains more in the city too")
    else:
        why.append("but the builder's optima gain more on the highway: the fatigue margin "
                   "limits the spring's stress, and the city spring takes "
                   f"{life['udds']:.2g} load cycles in a life against the highway's "
                   f"{life['hwfet']:.2g}, so the highway spring runs higher on the S-N line "
                   '(fewer than 10^6 cycles) and store more')
    verdict = ('holds' if table1_holds and optima_hold else
               'holds for Table 1 only' if table1_holds else 'does not hold')
    return Row("§5's urban claim: the gain on the city (UDDS) against the highway (HWFET)",
               'the RBLA matters most in urban driving (no figure)', '; '.join(parts),
               f'{verdict}: Table 1 gains {ratio:.2f}x as much in the city',
               '; '.join(why))


def markdown(table: list[Row]) -> str:
    """The rows as a Markdown table."""
    lines = ['| item | paper | this project | difference | reason |', '|---|---|---|---|---|']
    lines += [f'| {r.item} | {r.paper} | {r.ours} | {r.difference} | {r.reason} |' for r in table]
    return '\n'.join(lines) + '\n'
