"""The design file: Table 1's eight variables, the spring's material and the vehicle, checked.

Beside the evaluation (epa) and the constraints, which it needs both of: a reader of a file
that is evaluated and checked belongs to neither.
"""

from __future__ import annotations

from typing import Any

from rbla_ros.errors import ConfigError
from rbla_ros.evaluation.constraints import check_design
from rbla_ros.evaluation.epa import Design, Material, MATERIALS, NAMES, Vehicle
from rbla_ros.model.sedan import SEDAN


def load_design(path: str) -> tuple[Design, Material, Vehicle]:
    """Read a design file.

    It holds ``design`` (the eight variables in Table 1 units), and optionally ``material``
    (A228 or CNT) and ``vehicle`` (mass_kg, wheel_radius_m, eta0_mpg, epsilon_mpg_per_kg).

    Raises:
        ConfigError: naming a missing or unknown variable, a value out of bounds, or a broken
            constraint.

    """
    import yaml  # only this loader needs it

    try:
        with open(path, encoding='utf-8') as handle:
            doc: Any = yaml.safe_load(handle) or {}
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError('design_file', f'cannot read {path}: {err}') from err
    values = doc.get('design') if isinstance(doc, dict) else None
    if not isinstance(values, dict):
        raise ConfigError('design', f'{path} has no `design:` mapping of the variables '
                                    f'{", ".join(NAMES)}')
    for name in NAMES:
        if name not in values:
            raise ConfigError(name, f'missing from `design:` in {path}')
    unknown = sorted(set(values) - set(NAMES))
    if unknown:
        raise ConfigError(unknown[0], f'is not a design variable ({", ".join(NAMES)})')
    for name in NAMES:
        if isinstance(values[name], bool) or not isinstance(values[name], (int, float)):
            raise ConfigError(name, f'must be a number, got {values[name]!r}')
    material_name = str(doc.get('material', 'A228'))
    if material_name not in MATERIALS:
        raise ConfigError('material', f'{material_name!r} is not one of {", ".join(MATERIALS)}')
    material = MATERIALS[material_name]
    design = Design.from_table_units(values)
    check_design(design, material)
    car = doc.get('vehicle') or {}
    allowed = {'mass_kg', 'wheel_radius_m', 'eta0_mpg', 'epsilon_mpg_per_kg'}
    if not isinstance(car, dict) or set(car) - allowed:
        raise ConfigError('vehicle', f'takes only {", ".join(sorted(allowed))}')
    numbers = {k: float(x) for k, x in car.items()}
    return design, material, Vehicle(
        mass_kg=numbers.get('mass_kg', SEDAN.mass_kg),
        wheel_radius_m=numbers.get('wheel_radius_m', SEDAN.wheel_radius_m),
        eta0_mpg=numbers.get('eta0_mpg', SEDAN.eta0_mpg),
        epsilon_mpg_per_kg=numbers.get('epsilon_mpg_per_kg'))
