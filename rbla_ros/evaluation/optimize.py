"""The design optimization: the eight variables of §5 under bounds and constraints.

Pure core (numpy, scipy). The objective is Eq. (31), eta_obj = -(eta0 (1 + E_L/E) - eps m_d), from
:func:`~.epa.evaluate`, by default with E_L the spring energy delivered to the car and m_d the
wire's true mass (the physical measure, :func:`measured`); ``measure='paper'`` takes (29) as
printed, which the search exploits (:data:`PAPER_WARNING`). The objective is piecewise in the
design (the policy's mode changes step by step), so the search is global: scipy's differential
evolution, by default with Table 1's design in its first population. A broken constraint (§5's and,
by default, the builder's: :mod:`.constraints`) is a penalty above every feasible value, graded by
how far it is broken, so the search is led back into the feasible set.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
import math
import time
from typing import Any

import numpy as np
from scipy.optimize import differential_evolution, OptimizeResult

from rbla_ros.errors import ConfigError
from rbla_ros.evaluation.constraints import (
    builder_constraints,
    BuildLimits,
    Constraint,
    fatigue_constraint,
    life_damage,
    paper_constraints,
    violation,
)
from rbla_ros.evaluation.epa import (
    A228,
    CycleResult,
    Design,
    evaluate,
    Material,
    NAMES,
    TABLE1,
    VARIABLES,
    Vehicle,
)
from rbla_ros.model.cycle import DriveCycle

MEASURES = ('released', 'paper')
#: Objective value of an infeasible design, plus how far it is broken (feasible values are
#: -eta_obj, a few tens of mpg at most).
PENALTY = 1e3
#: The printed paper's (29) flaw, shown beside every result optimized on it.
PAPER_WARNING = ('(29) is not an energy: it credits the spring with speed it did not give '
                 '(it divides the angle change by R_s (R_A - R_BL), so ratios near 1 make a '
                 'tiny spring look strong); this optimum reproduces §5 as printed and does '
                 'nothing on a car')
#: The fraction of a variable's range within which it counts as at its bound.
AT_BOUND = 0.01

Mapper = Callable[[Callable[[Any], float], Iterable[Any]], Iterable[float]]


@dataclass
class Problem:
    """The optimization for one vehicle, cycle and material.

    ``measure`` is the E_L of (30)-(31): 'released' (the default), the spring energy delivered to
    the car; 'paper', Eq. (29) as printed (:func:`measured`). ``limits`` adds the builder's
    constraints to §5's (:mod:`.constraints`); None keeps §5's only. ``fixed`` holds some variables
    at given values (Table 1 names and units), so that the search runs over the others only: a
    reduced problem. ``bounds`` replaces Table 1's bounds of some variables (Table 1 units).
    """

    cycle: DriveCycle
    vehicle: Vehicle = field(default_factory=Vehicle)
    material: Material = A228
    measure: str = 'released'
    fixed: dict[str, float] = field(default_factory=dict)
    limits: BuildLimits | None = field(default_factory=BuildLimits)
    bounds_override: dict[str, tuple[float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        """Raises: ConfigError naming ``measure``, or a ``fixed`` or bounds name or range."""
        if self.measure not in MEASURES:
            raise ConfigError('measure', f'{self.measure!r} is not one of {", ".join(MEASURES)}')
        for what, names in (('fixed', self.fixed), ('bounds', self.bounds_override)):
            unknown = sorted(set(names) - set(NAMES))
            if unknown:
                raise ConfigError(what, f'{unknown[0]} is not a design variable '
                                  f'({", ".join(NAMES)})')
        for name, pair in self.bounds_override.items():
            low, high = (float(x) for x in pair)
            if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low < high):
                raise ConfigError(f'bounds.{name}', f'[{low:g}, {high:g}] must be 0 < low < high')
        self._distance_m = self.cycle.distance_m()

    @property
    def free(self) -> tuple[str, ...]:
        """The variables the search varies, in Table 1's order."""
        return tuple(n for n in NAMES if n not in self.fixed)

    @property
    def bounds(self) -> list[tuple[float, float]]:
        """The bounds of the free variables, in Table 1 units (Table 1's unless replaced)."""
        out = []
        for v in VARIABLES:
            if v.name not in self.fixed:
                low, high = self.bounds_override.get(v.name, (v.low, v.high))
                out.append((float(low), float(high)))
        return out

    def design(self, x: np.ndarray) -> Design:
        """The design of a point (the free variables, in Table 1 units)."""
        values = dict(self.fixed) | dict(zip(self.free, (float(a) for a in x), strict=True))
        return Design.from_table_units(values)

    def start(self, design: Design) -> np.ndarray:
        """The point of ``design``'s free variables, clipped into the bounds."""
        units = design.table_units()
        return np.array([min(max(units[n], lo), hi)
                         for n, (lo, hi) in zip(self.free, self.bounds, strict=True)])

    def eta_obj(self, design: Design) -> tuple[float, float]:
        """(eta_obj by (29), the physical eta_obj) [mpg]."""
        r = evaluate(design, self.cycle, self.vehicle, self.material)
        return r.eta_obj_mpg, r.eta_released_mpg

    def constraints(self, design: Design,
                    result: CycleResult | None = None) -> list[Constraint]:
        """Every constraint of this problem at ``design`` (fatigue only with a ``result``)."""
        out = paper_constraints(design, self.material)
        if self.limits is not None:
            out += builder_constraints(design, self.material, self.limits)
            if result is not None:
                out.append(fatigue_constraint(design, self.material, self.limits, result,
                                              self._distance_m))
        return out

    def __call__(self, x: np.ndarray) -> float:
        """The objective: -eta_obj of ``measure``, or the penalty of an infeasible point."""
        design = self.design(x)
        broken = violation(self.constraints(design))
        if broken > 0.0:
            return PENALTY + broken
        r = evaluate(design, self.cycle, self.vehicle, self.material)
        if self.limits is not None:
            damage = life_damage(r, design, self.material, self.limits, self._distance_m)[0]
            if damage > 1.0:
                return PENALTY + damage - 1.0 + 1e-6
        return -measured(r, self.measure)[0]


def measured(result: CycleResult, measure: str) -> tuple[float, float, float]:
    """(eta_obj [mpg], gain before the mass penalty [-], added mass [kg]) by ``measure``.

    'released': the physical (31), the energy delivered and the wire's mass; 'paper': (29)
    and the paper's mass formula.
    """
    if measure == 'released':
        return result.eta_released_mpg, result.released_gain, result.m_build_kg
    return result.eta_obj_mpg, result.gain, result.m_d_kg


@dataclass
class Outcome:
    """The optimum and how it was reached."""

    design: Design
    objective: float
    evaluations: int
    wall_s: float
    history: list[float]  # best objective per generation (or iteration)
    result: CycleResult  # the optimum's evaluation
    constraints: list[Constraint] = field(default_factory=list)
    at_bounds: list[str] = field(default_factory=list)  # e.g. 'd_s at its low bound 3'

    @property
    def feasible(self) -> bool:
        """True if every constraint holds at the optimum."""
        return all(c.ok for c in self.constraints)

    @property
    def active(self) -> list[Constraint]:
        """The constraints within 1 % of their limits: what the optimum leans on."""
        return [c for c in self.constraints if c.active]


def finish(problem: Problem, x: np.ndarray, objective: float, evaluations: int, start: float,
           history: list[float]) -> Outcome:
    """The :class:`Outcome` of point ``x``: its constraints and the bounds it sits at."""
    design = problem.design(x)
    result = evaluate(design, problem.cycle, problem.vehicle, problem.material)
    at_bounds = []
    for name, value, (low, high) in zip(problem.free, x, problem.bounds, strict=True):
        for side, limit in (('low', low), ('high', high)):
            if abs(float(value) - limit) <= AT_BOUND * (high - low):
                at_bounds.append(f'{name} at its {side} bound {limit:g}')
    return Outcome(design, objective, evaluations, time.perf_counter() - start, history,
                   result, problem.constraints(design, result), at_bounds)


def optimize(problem: Problem, *, maxiter: int = 200, popsize: int = 15, seed: int = 1,
             from_table1: bool = True, mapper: Mapper = map,
             progress: Callable[[int, float, int], None] | None = None) -> Outcome:
    """Differential evolution over the problem's bounds.

    With ``from_table1``, Table 1's design is in the first population; without, the population is
    random. ``mapper`` evaluates a generation (scipy's ``workers=``): the builtin ``map`` in this
    process, or a Dask client's (:func:`.cluster.mapper`); either gives the same result.
    ``progress(generation, best objective, evaluations)`` is called after each generation.
    """
    history: list[float] = []
    start = time.perf_counter()
    count = [0]

    def counted(func: Callable[[Any], float], points: Iterable[Any]) -> Iterable[float]:
        batch = list(points)
        count[0] += len(batch)
        return list(mapper(func, batch))

    def callback(intermediate_result: OptimizeResult) -> None:
        best = float(intermediate_result['fun'])  # an OptimizeResult is a dict
        history.append(best)
        if progress is not None:
            progress(len(history), best, count[0])

    x0 = problem.start(TABLE1) if from_table1 else None
    result = differential_evolution(problem, problem.bounds, maxiter=maxiter, popsize=popsize,
                                    seed=seed, x0=x0, polish=False, tol=0.0, atol=0.0,
                                    callback=callback, updating='deferred', workers=counted)
    return finish(problem, result.x, float(result.fun), count[0], start, history)
