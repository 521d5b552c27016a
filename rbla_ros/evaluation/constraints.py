"""What a design must satisfy: §5's constraints, and the ones a builder adds.

Pure core.  Each constraint is a :class:`Constraint`: a value, its limit, and a relative
margin that is >= 0 when it holds.  §5 states three (:func:`paper_constraints`):
R_BL < R_A < R_BB, 4 <= C <= 12 and sigma <= the endurance limit.  They admit designs that
cannot be built, and §5's own objective finds one (ratios within 0.3 % of each other, a 2 mm
wire), so :class:`BuildLimits` adds, each with its reasoning:

* **wire diameter** d_s >= 3 mm.  The model has one modulus and one stress limit per material;
  real music wire grows stronger and stiffer as it gets thinner (S_ut = A / d^m), so below a
  few mm the constants of §5 do not describe the wire.  It is also where §5's degenerate
  optimum sits (2.09 mm).  A parameter.
* **coil on its arbor.**  A torsion spring winds down onto the shaft it sits on: at full wind
  its inside diameter is N_a D_s / (N_a + theta_smax / 2 pi) - d_s (Shigley, torsion springs).
  The arbor carries the spring's torque T = k theta_smax, so it is at least
  (16 T / (pi tau))^(1/3) across, with tau = 100 MPa (a steel shaft, AISI 1045: 0.577 S_y =
  306 MPa over a factor of 3); the wound coil must clear it by 10 % (Shigley's guidance).
* **ratio steps.**  A derailleur shifts a chain between adjacent sprockets, whose tooth
  counts differ by one at least.  On §6's 16-tooth axle sprocket that is 17/16: so
  R_A / R_BL >= 17/16 and R_BB / R_A >= 17/16 (the rig's own cassette, 14/16/18, steps 2).
* **packaging envelope.**  The spring may take the space Table 1's own spring takes as
  printed, 219 mm across and 933 mm long, rounded to 220 mm outside diameter and 1000 mm of
  body at full wind, d_s (N_a + 1 + theta_smax / 2 pi) (Shigley's body length, plus the
  turns it winds; Table 1's is 992 mm).  No more.
* **fatigue margin.**  §5's 1030 MPa is an endurance limit with no margin.  The spring is
  loaded once per launch, from the angle the launch starts at; the evaluation gives those
  angles for one run of the cycle, and a car covers 13,500 mi a year (the US average, as the
  report cites) for 15 years (EPA's Tier 3 useful life), so each run's launches recur
  13,500 x 15 / cycle miles times.  Each stress, times n_f = 1.25 (this project's assumption
  for the scatter of endurance data; a parameter), is read on Shigley's S-N line for steel,
  from 0.9 S_ut at 10^3 cycles to the endurance limit 0.5 S_ut at 10^6 (a factor 1.8 over
  three decades), unlimited below the endurance limit; Miner's sum over the life must stay
  at or below 1.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import math
from typing import Any

import numpy as np

from rbla_ros.errors import check_number, ConfigError
from rbla_ros.evaluation.epa import A228, CycleResult, Design, Material, size_spring
from rbla_ros.model.cycle import FloatArray, MPH
from rbla_ros.model.design import spring_index

#: A constraint within this relative margin of its limit is reported as active.
ACTIVE_MARGIN = 0.01
METRES_PER_MILE = 3600.0 * MPH


@dataclass(frozen=True)
class Constraint:
    """One constraint at one design: ``value`` against ``limit`` (``upper``: value <= limit)."""

    name: str
    value: float
    limit: float
    unit: str
    upper: bool
    source: str
    strict: bool = False  # the limit itself is not allowed

    @property
    def margin(self) -> float:
        """(limit - value) / |limit| for an upper limit, the reverse for a lower one."""
        gap = self.limit - self.value if self.upper else self.value - self.limit
        return gap / abs(self.limit) if self.limit else gap

    @property
    def ok(self) -> bool:
        """True if the constraint holds."""
        return self.margin > 0.0 if self.strict else self.margin >= 0.0

    @property
    def active(self) -> bool:
        """True if it holds within :data:`ACTIVE_MARGIN` of its limit: the optimum leans on it."""
        return self.ok and self.margin <= ACTIVE_MARGIN

    def __str__(self) -> str:
        """E.g. ``wire diameter 3.02 >= 3 mm (margin +0.7%)``."""
        sign = '<=' if self.upper else '>='
        unit = '' if self.unit == '-' else f' {self.unit}'
        return (f'{self.name} {self.value:.4g} {sign} {self.limit:.4g}{unit} '
                f'(margin {100 * self.margin:+.1f}%)')


@dataclass(frozen=True)
class BuildLimits:
    """The builder's limits (see the module docstring for each one's reasoning).

    Attributes:
        min_wire_mm: smallest wire diameter [mm].
        arbor_shear_mpa: allowable shear stress of the arbor [MPa].
        arbor_clearance: wound inside diameter over arbor diameter, at least [-].
        min_ratio_step: smallest ratio between adjacent sprockets [-].
        max_outer_diameter_mm: envelope: spring outside diameter [mm].
        max_wound_length_mm: envelope: body length at full wind [mm].
        fatigue_factor: n_f on the stress at theta_smax [-].
        annual_miles: miles a year [mi].
        life_years: years of service [a].

    """

    min_wire_mm: float = 3.0
    arbor_shear_mpa: float = 100.0
    arbor_clearance: float = 1.1
    min_ratio_step: float = 17.0 / 16.0
    max_outer_diameter_mm: float = 220.0
    max_wound_length_mm: float = 1000.0
    fatigue_factor: float = 1.25
    annual_miles: float = 13_500.0
    life_years: float = 15.0

    def __post_init__(self) -> None:
        """Raises: ConfigError naming a limit that is not a positive number."""
        for f in fields(self):
            check_number(f.name, getattr(self, f.name), minimum=0.0)
        if self.min_ratio_step <= 1.0:
            raise ConfigError('min_ratio_step', f'{self.min_ratio_step:g} must exceed 1: '
                              'adjacent sprockets differ')

    @classmethod
    def from_mapping(cls, values: dict[str, Any], where: str = 'constraints') -> BuildLimits:
        """From a mapping of field names (a ``constraints:`` section).

        Raises:
            ConfigError: naming ``where.key`` for an unknown key or a bad value.

        """
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ConfigError(f'{where}.{unknown[0]}',
                              f'is not a build limit ({", ".join(sorted(names))})')
        for key, value in values.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f'{where}.{key}', f'must be a number, got {value!r}')
        return cls(**{k: float(v) for k, v in values.items()})

    def runs(self, cycle_distance_m: float) -> float:
        """Runs of a cycle of this distance in the service life (annual miles x years)."""
        return self.annual_miles * self.life_years * METRES_PER_MILE / cycle_distance_m


#: Cycles at the endurance limit, and the S-N line's slope: log10 cycles per log10 stress.
KNEE_CYCLES = 1e6
SN_SLOPE = 3.0 / math.log10(1.8)


def cycles_to_failure(stress_pa: float, endurance_pa: float) -> float:
    """Shigley's S-N line for steel, inverted: the cycles a stress amplitude survives.

    The line runs straight in log-log from 1.8 x the endurance limit at 10^3 cycles (0.9 S_ut
    against 0.5 S_ut) to the endurance limit at 10^6; at or below the endurance limit the
    life is unlimited (inf).
    """
    if stress_pa <= endurance_pa:
        return math.inf
    return float(KNEE_CYCLES * (stress_pa / endurance_pa) ** -SN_SLOPE)


def _launch_stresses(result: CycleResult, design: Design, material: Material,
                     limits: BuildLimits) -> FloatArray:
    """n_f x the stress of each launch: sigma(theta_smax) theta / theta_smax (Eq. (17))."""
    sigma_max = size_spring(design, material).stress_pa
    scale: FloatArray = limits.fatigue_factor * sigma_max / design.theta_smax * (
        result.launch_angles())
    return scale


def _damage(stresses: FloatArray, endurance_pa: float, runs: float) -> float:
    over = stresses[stresses > endurance_pa] / endurance_pa
    return float(np.sum(over ** SN_SLOPE) / KNEE_CYCLES * runs)


def life_damage(result: CycleResult, design: Design, material: Material, limits: BuildLimits,
                cycle_distance_m: float) -> tuple[float, float]:
    """(Miner's damage over the service life, load cycles over the life).

    Each launch is one load cycle, from the angle it starts at down to empty, at n_f times
    its stress; the runs of the cycle in a life are annual miles x years / its distance.
    """
    runs = limits.runs(cycle_distance_m)
    stresses = _launch_stresses(result, design, material, limits)
    return _damage(stresses, material.stress_limit_pa, runs), stresses.size * runs


def paper_constraints(design: Design, material: Material) -> list[Constraint]:
    """§5's three, as :class:`Constraint` (C's two sides count as two)."""
    c = spring_index(design.d_s, design.d_coil)
    differential = 'R_BL < R_A < R_BB'
    out = [
        Constraint(differential, design.ra, design.rb_l, '-', False, '§5, the differential',
                   strict=True),
        Constraint(differential, design.ra, design.rb_b, '-', True, '§5, the differential',
                   strict=True),
        Constraint('4 <= C <= 12', c, 4.0, '-', False, '§5, manufacturing'),
        Constraint('4 <= C <= 12', c, 12.0, '-', True, '§5, manufacturing'),
    ]
    if all(x.ok for x in out[2:]):
        sigma = size_spring(design, material).stress_pa
        out.append(Constraint('sigma <= limit', sigma / 1e6, material.stress_limit_pa / 1e6,
                              'MPa', True, "§5: the material's endurance limit at theta_smax"))
    return out


def builder_constraints(design: Design, material: Material,
                        limits: BuildLimits) -> list[Constraint]:
    """The builder's constraints that follow from the design alone (all but fatigue)."""
    spring = size_spring(design, material) if design.d_coil > design.d_s else None
    turns = design.theta_smax / (2.0 * math.pi)
    wound_id = design.n_a * design.d_coil / (design.n_a + turns) - design.d_s
    torque = (spring.k_theta if spring else 0.0) * design.theta_smax
    arbor = (16.0 * torque / (math.pi * limits.arbor_shear_mpa * 1e6)) ** (1.0 / 3.0)
    out = [
        Constraint('wire diameter', design.d_s * 1e3, limits.min_wire_mm, 'mm', False,
                   "the model's single E and stress limit per material"),
        Constraint('wound inside diameter over arbor', wound_id / arbor if arbor else math.inf,
                   limits.arbor_clearance, '-', False,
                   'Shigley: the coil winds down onto a shaft that carries k theta_smax'),
        Constraint('launch step R_A / R_BL', design.ra / design.rb_l, limits.min_ratio_step, '-',
                   False, 'a derailleur: one tooth on a 16-tooth sprocket'),
        Constraint('brake step R_BB / R_A', design.rb_b / design.ra, limits.min_ratio_step, '-',
                   False, 'a derailleur: one tooth on a 16-tooth sprocket'),
        Constraint('outside diameter D_s + d_s', (design.d_coil + design.d_s) * 1e3,
                   limits.max_outer_diameter_mm, 'mm', True, "Table 1's spring as printed"),
        Constraint('body length at full wind', design.d_s * (design.n_a + 1.0 + turns) * 1e3,
                   limits.max_wound_length_mm, 'mm', True, "Table 1's spring as printed"),
    ]
    return out


def fatigue_constraint(design: Design, material: Material, limits: BuildLimits,
                       result: CycleResult, cycle_distance_m: float) -> Constraint:
    """The fatigue margin, as a stress.

    The largest launch's n_f sigma, against the largest that keeps Miner's damage over the
    life at 1 when every launch's stress scales with it.

    (Damage itself jumps from 0 to well over 1 at the endurance limit, for a life of millions
    of cycles, so only a stress gives a margin that says how close the design is.)
    """
    runs = limits.runs(cycle_distance_m)
    stresses = _launch_stresses(result, design, material, limits)
    endurance = material.stress_limit_pa
    peak = float(stresses.max()) if stresses.size else 0.0
    if peak <= 0.0:
        allowed = 1.8 * endurance
    else:  # bisect the common scale of the stresses on Miner's sum = 1
        low, high = endurance / peak, 1.8 * endurance / peak * 10.0
        for _ in range(60):
            mid = math.sqrt(low * high)
            low, high = (mid, high) if _damage(stresses * mid, endurance, runs) <= 1.0 else (
                low, mid)
        allowed = low * peak
    return Constraint(
        'fatigue: n_f sigma of the largest launch', peak / 1e6, allowed / 1e6, 'MPa', True,
        f'Miner over {stresses.size * runs:.3g} load cycles ({result.releases} launches a '
        f'run, {limits.annual_miles:g} mi a year for {limits.life_years:g} years), S-N line '
        f'for steel, n_f {limits.fatigue_factor:g}')


def constraint_violations(design: Design, material: Material) -> list[tuple[str, str]]:
    """Each broken §5 constraint as (name, reason); empty when the design is feasible."""
    return [(c.name, str(c)) for c in paper_constraints(design, material) if not c.ok]


def check_design(design: Design, material: Material = A228) -> None:
    """Table 1's bounds and §5's constraints.

    Raises:
        ConfigError: naming the variable out of its bounds, or the broken constraint.

    """
    from rbla_ros.evaluation.epa import VARIABLES

    for v, value in zip(VARIABLES, design.table_units().values(), strict=True):
        if not math.isfinite(value) or not v.low <= value <= v.high:
            raise ConfigError(v.name, f"{value:g} {v.unit} is outside Table 1's bounds "
                                      f'[{v.low:g}, {v.high:g}]')
    violated = constraint_violations(design, material)
    if violated:
        name, text = violated[0]
        raise ConfigError(name, text)


def violation(constraints: list[Constraint]) -> float:
    """How far the broken ones are broken, summed (0 when all hold)."""
    broken = [-c.margin for c in constraints if not c.ok]
    return sum(broken) + 1e-6 if broken else 0.0
