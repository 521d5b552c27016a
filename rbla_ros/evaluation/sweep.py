"""Design sweeps: a grid of vehicle mass x cycle x material x bounds, and its Pareto front.

Pure core.  A sweep file (``config/sweeps/*.yaml``) names the axes; :func:`load_sweep`
expands them in a fixed order into :class:`Point` s, each evaluated or optimized by
:func:`run_point` from nothing but the point (so a worker process on another machine computes
exactly what this one would).  :func:`pareto` finds the front of fuel-economy gain against
added mass.  Where the points run, in this process or on a Dask cluster, is
:mod:`.cluster`'s business.

    mode: optimize               # or evaluate (then `designs:` instead of `bounds`)
    measure: released            # or paper
    grid:
      mass_kg: [1150, 1600]
      cycle: [udds, hwfet]       # names or CSV files
      material: [A228, CNT]
      bounds:                    # named sets of variable bounds (Table 1 units); {} = Table 1's
        table1: {}
        compact: {D_s: [8, 120]}
    vehicle: {eta0_mpg: 27.4}    # the rest of the vehicle (config/sedan.yaml's by default)
    constraints: {fatigue_factor: 1.25}   # BuildLimits; `constraints: paper` keeps §5's only
    optimizer: {maxiter: 100, popsize: 15, seed: 1}
"""

from __future__ import annotations

from collections.abc import Iterable
import csv
from dataclasses import dataclass, field
import itertools
import math
from pathlib import Path
import time
from typing import Any

from rbla_ros.errors import ConfigError
from rbla_ros.evaluation.constraints import BuildLimits
from rbla_ros.evaluation.design_file import load_design
from rbla_ros.evaluation.epa import (
    Design,
    evaluate,
    MATERIALS,
    NAMES,
    TABLE1,
    Vehicle,
)
from rbla_ros.evaluation.optimize import Mapper, measured, MEASURES, optimize, Problem
from rbla_ros.model.cycle import cycle_label, load_cycle

AXES = ('mass_kg', 'cycle', 'material', 'bounds')
OPTIMIZER_KEYS = {'maxiter': 100, 'popsize': 15, 'seed': 1}
#: The columns of the table, in order.
COLUMNS = ('index', 'mass_kg', 'cycle', 'material', 'bounds', 'measure', 'feasible',
           'eta0_mpg', 'eta_obj_mpg', 'gain_pct', 'net_gain_pct', 'added_mass_kg', 'active',
           *NAMES, 'evaluations', 'wall_s')


@dataclass(frozen=True)
class Point:
    """One grid point: everything :func:`run_point` needs, and nothing else."""

    index: int
    mass_kg: float
    cycle: str
    material: str
    bounds_name: str
    bounds: dict[str, tuple[float, float]]
    mode: str
    measure: str
    vehicle: dict[str, float]
    limits: BuildLimits | None
    optimizer: dict[str, int]
    design: Design = TABLE1
    design_name: str = 'table1'


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file."""

    mode: str
    measure: str
    points: list[Point] = field(default_factory=list)


def _mapping(doc: dict[str, Any], key: str, where: str) -> dict[str, Any]:
    value = doc.get(key) or {}
    if not isinstance(value, dict):
        raise ConfigError(f'{where}: {key}', f'must be a mapping, got {value!r}')
    return value


def _list(grid: dict[str, Any], key: str, default: list[Any], where: str) -> list[Any]:
    value = grid.get(key, default)
    if not isinstance(value, list) or not value:
        raise ConfigError(f'{where}: grid.{key}', f'must be a non-empty list, got {value!r}')
    return value


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file.

    Raises:
        ConfigError: naming ``file: key`` for anything missing, unknown or out of range.

    """
    import yaml

    where = str(path)
    try:
        doc = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError('sweep_file', f'cannot read {where}: {err}') from err
    if not isinstance(doc, dict):
        raise ConfigError('sweep_file', f'{where} is not a mapping')
    known = {'mode', 'measure', 'grid', 'vehicle', 'constraints', 'optimizer', 'designs'}
    unknown = sorted(set(doc) - known)
    if unknown:
        raise ConfigError(f'{where}: {unknown[0]}',
                          f'is not a sweep key ({", ".join(sorted(known))})')
    mode = str(doc.get('mode', 'optimize'))
    if mode not in ('optimize', 'evaluate'):
        raise ConfigError(f'{where}: mode', f"{mode!r} is not 'optimize' or 'evaluate'")
    measure = str(doc.get('measure', 'released'))
    if measure not in MEASURES:
        raise ConfigError(f'{where}: measure', f'{measure!r} is not one of {", ".join(MEASURES)}')
    grid = _mapping(doc, 'grid', where)
    bad = sorted(set(grid) - set(AXES))
    if bad:
        raise ConfigError(f'{where}: grid.{bad[0]}', f'is not an axis ({", ".join(AXES)})')
    masses = [float(m) for m in _list(grid, 'mass_kg', [Vehicle().mass_kg], where)]
    if any(not (math.isfinite(m) and m > 0) for m in masses):
        raise ConfigError(f'{where}: grid.mass_kg', f'masses must be positive, got {masses}')
    cycles = [str(c) for c in _list(grid, 'cycle', ['udds'], where)]
    for c in cycles:
        try:
            load_cycle(c)
        except ConfigError as err:
            raise ConfigError(f'{where}: grid.cycle', str(err)) from err
    materials = [str(m) for m in _list(grid, 'material', ['A228'], where)]
    for m in materials:
        if m not in MATERIALS:
            raise ConfigError(f'{where}: grid.material', f'{m!r} is not one of '
                              f'{", ".join(MATERIALS)}')
    bounds = grid.get('bounds', {'table1': {}})
    if mode == 'evaluate' and 'bounds' in grid:
        raise ConfigError(f'{where}: grid.bounds', 'only an optimize sweep has bounds')
    if not isinstance(bounds, dict) or not bounds:
        raise ConfigError(f'{where}: grid.bounds', 'must map names to {variable: [low, high]}')
    bound_sets: dict[str, dict[str, tuple[float, float]]] = {}
    for name, spec in bounds.items():
        spec = spec or {}
        try:
            pairs = {str(k): (float(v[0]), float(v[1])) for k, v in spec.items()}
            Problem(load_cycle(None), bounds_override=pairs)
        except (TypeError, ValueError, IndexError, AttributeError) as err:
            raise ConfigError(f'{where}: grid.bounds.{name}',
                              f'must map variables to [low, high]: {err}') from err
        except ConfigError as err:
            raise ConfigError(f'{where}: grid.bounds.{name}', str(err)) from err
        bound_sets[str(name)] = pairs
    vehicle = _mapping(doc, 'vehicle', where)
    allowed = {'wheel_radius_m', 'eta0_mpg', 'epsilon_mpg_per_kg'}
    if set(vehicle) - allowed:
        raise ConfigError(f'{where}: vehicle', f'takes only {", ".join(sorted(allowed))} (the '
                          'mass is an axis)')
    vehicle = {k: float(v) for k, v in vehicle.items()}
    if doc.get('constraints') == 'paper':
        limits: BuildLimits | None = None
    else:
        limits = BuildLimits.from_mapping(_mapping(doc, 'constraints', where),
                                          f'{where}: constraints')
    opt = _mapping(doc, 'optimizer', where)
    if set(opt) - set(OPTIMIZER_KEYS):
        raise ConfigError(f'{where}: optimizer', f'takes only {", ".join(OPTIMIZER_KEYS)}')
    optimizer = OPTIMIZER_KEYS | {k: int(v) for k, v in opt.items()}
    if optimizer['maxiter'] < 1 or optimizer['popsize'] < 1:
        raise ConfigError(f'{where}: optimizer', 'maxiter and popsize must be >= 1')
    designs: list[tuple[str, Design]] = [('table1', TABLE1)]
    if doc.get('designs') is not None:
        if mode != 'evaluate':
            raise ConfigError(f'{where}: designs', 'only an evaluate sweep takes designs')
        named = doc['designs']
        if not isinstance(named, list) or not named:
            raise ConfigError(f'{where}: designs', 'must be a list of design files or table1')
        base = Path(path).parent
        designs = [('table1', TABLE1) if str(d) == 'table1' else
                   (Path(str(d)).stem, load_design(str(base / str(d)))[0]) for d in named]
    out = []
    axes = itertools.product(masses, cycles, materials, bound_sets.items(), designs)
    for i, (mass, cyc, mat, (bname, bset), (dname, design)) in enumerate(axes):
        out.append(Point(i, mass, cyc, mat, bname if mode == 'optimize' else dname, bset, mode,
                         measure, vehicle, limits, optimizer, design, dname))
    return Sweep(mode, measure, out)


def run_point(point: Point, mapper: Mapper = map) -> dict[str, Any]:
    """Evaluate or optimize one point; the row of the table (see :data:`COLUMNS`).

    ``mapper`` evaluates each generation of an optimization (:func:`.optimize.optimize`).
    """
    start = time.perf_counter()
    vehicle = Vehicle(mass_kg=point.mass_kg, wheel_radius_m=point.vehicle.get(
        'wheel_radius_m', Vehicle.wheel_radius_m), eta0_mpg=point.vehicle.get(
        'eta0_mpg', Vehicle.eta0_mpg), epsilon_mpg_per_kg=point.vehicle.get('epsilon_mpg_per_kg'))
    material = MATERIALS[point.material]
    problem = Problem(load_cycle(point.cycle), vehicle, material, point.measure,
                      limits=point.limits, bounds_override=point.bounds)
    if point.mode == 'optimize':
        out = optimize(problem, maxiter=point.optimizer['maxiter'],
                       popsize=point.optimizer['popsize'], seed=point.optimizer['seed'],
                       mapper=mapper)
        design, evaluations, r, constraints = (out.design, out.evaluations, out.result,
                                               out.constraints)
    else:
        design, evaluations = point.design, 1
        r = evaluate(design, problem.cycle, vehicle, material)
        constraints = problem.constraints(design, r)
    feasible = all(c.ok for c in constraints)
    objective, gain, added = measured(r, point.measure)
    row: dict[str, Any] = {
        'index': point.index, 'mass_kg': point.mass_kg, 'cycle': cycle_label(point.cycle),
        'material': point.material, 'bounds': point.bounds_name, 'measure': point.measure,
        'feasible': feasible, 'eta0_mpg': r.eta0_mpg, 'eta_obj_mpg': objective,
        'gain_pct': 100.0 * gain, 'net_gain_pct': 100.0 * (objective / r.eta0_mpg - 1.0),
        'added_mass_kg': added,
        'active': ';'.join(c.name for c in constraints if c.active),
    }
    row |= design.table_units()
    row |= {'evaluations': evaluations, 'wall_s': time.perf_counter() - start}
    return row


def pareto(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """The feasible rows no other beats on both gain (higher) and added mass (lower)."""
    pool = [r for r in rows if r['feasible']]
    front = [r for r in pool if not any(
        (o['gain_pct'] >= r['gain_pct'] and o['added_mass_kg'] <= r['added_mass_kg'])
        and (o['gain_pct'] > r['gain_pct'] or o['added_mass_kg'] < r['added_mass_kg'])
        for o in pool)]
    return sorted(front, key=lambda r: r['added_mass_kg'])


def write_table(rows: list[dict[str, Any]], out_dir: Path) -> list[Path]:
    """``sweep.csv``, and ``sweep.parquet`` where pyarrow is installed; the paths written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = sorted(rows, key=lambda r: r['index'])
    path = out_dir / 'sweep.csv'
    with path.open('w', newline='', encoding='utf-8') as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})
    written = [path]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    table = pa.table({c: [r[c] for r in rows] for c in COLUMNS})
    pq.write_table(table, out_dir / 'sweep.parquet')
    return written + [out_dir / 'sweep.parquet']


def describe(point: Point) -> str:
    """A point in one line, for progress."""
    what = point.bounds_name if point.mode == 'optimize' else point.design_name
    return f'{point.mass_kg:g} kg, {cycle_label(point.cycle)}, {point.material}, {what}'
