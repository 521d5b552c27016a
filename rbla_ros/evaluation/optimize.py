"""The §5 design optimization: the eight variables under Table 1's bounds and §5's constraints.

Pure core (numpy, scipy).  The objective is Eq. (31), eta_obj = -(eta0 (1 + E_L/E) - eps m_d),
from :func:`~.epa.evaluate`.  It is piecewise in the design (the policy's mode changes
step by step), so the search is global: scipy's differential evolution, by default seeded
with Table 1's design so that it can only improve on it.  A broken constraint (R_BL < R_A < R_BB,
sigma <= limit, 4 <= C <= 12) is a penalty above every feasible value, graded by how far it is
broken, so the search is led back into the feasible set.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import time

import numpy as np
from scipy.optimize import differential_evolution, minimize

from rbla_ros.errors import ConfigError
from rbla_ros.evaluation.epa import (
    A228,
    constraint_violations,
    Design,
    evaluate,
    Material,
    NAMES,
    size_spring,
    TABLE1,
    VARIABLES,
    Vehicle,
)
from rbla_ros.model.cycle import DriveCycle
from rbla_ros.model.design import spring_index

MEASURES = ('paper', 'released')
#: Objective value of an infeasible design, plus how far it is broken (feasible values are
#: -eta_obj, a few tens of mpg at most).
PENALTY = 1e3


@dataclass
class Problem:
    """The optimization for one vehicle, cycle and material.

    ``measure`` is the E_L of (30)-(31): 'paper', Eq. (29); 'released', the spring energy
    actually released.  ``fixed`` holds some variables at given values (Table 1 names and
    units), so that the search runs over the others only: a reduced problem.
    """

    cycle: DriveCycle
    vehicle: Vehicle = field(default_factory=Vehicle)
    material: Material = A228
    measure: str = 'paper'
    fixed: dict[str, float] = field(default_factory=dict)
    evaluations: int = 0

    def __post_init__(self) -> None:
        """Raises: ConfigError naming ``measure`` or a ``fixed`` name that is unknown."""
        if self.measure not in MEASURES:
            raise ConfigError('measure', f'{self.measure!r} is not one of {", ".join(MEASURES)}')
        unknown = sorted(set(self.fixed) - set(NAMES))
        if unknown:
            raise ConfigError('fixed', f'{unknown[0]} is not a design variable '
                              f'({", ".join(NAMES)})')

    @property
    def free(self) -> tuple[str, ...]:
        """The variables the search varies, in Table 1's order."""
        return tuple(n for n in NAMES if n not in self.fixed)

    @property
    def bounds(self) -> list[tuple[float, float]]:
        """Table 1's bounds of the free variables, in Table 1 units."""
        return [(v.low, v.high) for v in VARIABLES if v.name not in self.fixed]

    def design(self, x: np.ndarray) -> Design:
        """The design of a point (the free variables, in Table 1 units)."""
        values = dict(self.fixed) | dict(zip(self.free, (float(a) for a in x), strict=True))
        return Design.from_table_units(values)

    def start(self, design: Design) -> np.ndarray:
        """The point of ``design``'s free variables."""
        units = design.table_units()
        return np.array([units[n] for n in self.free])

    def eta_obj(self, design: Design) -> tuple[float, float]:
        """(eta_obj by (29), eta_obj by the spring energy released) [mpg]."""
        r = evaluate(design, self.cycle, self.vehicle, self.material)
        penalty = r.epsilon_mpg_per_kg * r.m_d_kg
        released = r.eta0_mpg * (1.0 + r.spring_released_j / r.e_j) - penalty
        return r.eta_obj_mpg, released

    def __call__(self, x: np.ndarray) -> float:
        """The objective: -eta_obj of ``measure``, or the penalty of an infeasible point."""
        self.evaluations += 1
        design = self.design(x)
        broken = violation(design, self.material)
        if broken > 0.0:
            return PENALTY + broken
        paper, released = self.eta_obj(design)
        return -(paper if self.measure == 'paper' else released)


def violation(design: Design, material: Material) -> float:
    """How far ``design`` breaks §5's constraints (0 when feasible), in comparable units."""
    if not constraint_violations(design, material):
        return 0.0
    gap = max(0.0, design.rb_l - design.ra) + max(0.0, design.ra - design.rb_b)
    if design.rb_l >= design.ra or design.ra >= design.rb_b:
        gap += 1e-3
    c = spring_index(design.d_s, design.d_coil)
    gap += max(0.0, 4.0 - c) + max(0.0, c - 12.0)
    if 4.0 <= c <= 12.0:
        gap += max(0.0, size_spring(design, material).stress_pa / material.stress_limit_pa - 1)
    return gap + 1e-6


@dataclass
class Outcome:
    """The optimum and how it was reached."""

    design: Design
    objective: float
    evaluations: int
    wall_s: float
    history: list[float]  # best objective per generation (or iteration)


def optimize(problem: Problem, *, maxiter: int = 200, popsize: int = 15, seed: int = 1,
             from_table1: bool = True,
             progress: Callable[[int, float, int], None] | None = None) -> Outcome:
    """Differential evolution over Table 1's bounds.

    With ``from_table1``, Table 1's design is in the first population (the search can then only
    improve on it); without, the population is random.  ``progress(generation, best objective,
    evaluations)`` is called after each generation.
    """
    history: list[float] = []
    start = time.perf_counter()
    problem.evaluations = 0

    def callback(intermediate_result: object) -> None:
        best = float(intermediate_result.fun)  # type: ignore[attr-defined]
        history.append(best)
        if progress is not None:
            progress(len(history), best, problem.evaluations)

    x0 = problem.start(TABLE1) if from_table1 else None
    result = differential_evolution(problem, problem.bounds, maxiter=maxiter, popsize=popsize,
                                    seed=seed, x0=x0, polish=False, tol=0.0, atol=0.0,
                                    callback=callback, updating='deferred')
    return Outcome(problem.design(result.x), float(result.fun), problem.evaluations,
                   time.perf_counter() - start, history)


def local_baseline(problem: Problem, *, maxiter: int = 2000) -> Outcome:
    """A single-start local search on the same objective: the global search's baseline.

    Nelder-Mead from Table 1's design, within the bounds.
    """
    history: list[float] = []
    start = time.perf_counter()
    problem.evaluations = 0
    result = minimize(problem, problem.start(TABLE1), method='Nelder-Mead', bounds=problem.bounds,
                      options={'maxiter': maxiter, 'xatol': 1e-6, 'fatol': 1e-9},
                      callback=lambda xk: history.append(float(problem(xk))))
    return Outcome(problem.design(result.x), float(result.fun), problem.evaluations,
                   time.perf_counter() - start, history)
