"""config/rig.yaml holds the paper's values, and the README documents every parameter."""

from __future__ import annotations

import math
import re

from conftest import RIG_YAML, ROOT
import pytest

from rbla_ros.errors import ConfigError
from rbla_ros.params import (
    build_policy,
    build_rig,
    CONTROLLER_PARAMS,
    defaults,
    load_params_file,
    PLANT_PARAMS,
)


@pytest.mark.parametrize(('node', 'specs'), [('plant_emulator', PLANT_PARAMS),
                                             ('mode_controller', CONTROLLER_PARAMS)])
def test_yaml_equals_declared_defaults(node: str, specs: tuple[object, ...]) -> None:
    assert load_params_file(RIG_YAML, node, specs) == defaults(specs)  # type: ignore[arg-type]


def test_rig_yaml_holds_the_papers_prototype() -> None:
    """§6: R_A = 1, 16T over 14/16/18T, 0.36 N/mm, 900 mm strap, r_d = 184 mm, 0.73 N·m drag."""
    cfg = build_rig(load_params_file(RIG_YAML, 'plant_emulator', PLANT_PARAMS))
    assert cfg.transmission.ratio_a == 1.0
    assert cfg.transmission.sprocket_ratios == (14 / 16, 16 / 16, 18 / 16)
    assert cfg.spring.stiffness_n_per_m == pytest.approx(360.0)
    assert (cfg.spring.strap_length_m, cfg.spring.spool_radius_m) == (0.9, 0.184)
    assert cfg.drag_torque_nm == 0.73
    policy = build_policy(load_params_file(RIG_YAML, 'mode_controller', CONTROLLER_PARAMS))
    assert policy.spring_angle_max_rad < 0.9 / 0.184
    assert policy.full_threshold_rad == pytest.approx(4.8 - math.pi / 16 - 0.05)


def test_unknown_parameter_in_node_section(tmp_path: object) -> None:
    path = tmp_path / 'p.yaml'  # type: ignore[operator]
    path.write_text('plant_emulator:\n  ros__parameters:\n    stifness: 1.0\n')
    with pytest.raises(ConfigError, match='stifness'):
        load_params_file(str(path), 'plant_emulator', PLANT_PARAMS)


def test_readme_documents_every_parameter_and_topic() -> None:
    readme = (ROOT / 'README.md').read_text(encoding='utf-8')
    documented = set(re.findall(r'^\| `([a-z0-9_.]+)` \|', readme, flags=re.M))
    for spec in PLANT_PARAMS + CONTROLLER_PARAMS:
        assert spec.name in documented, f'README lacks parameter {spec.name}'
    for topic in ('joint_states', 'demand', 'derailleur/gear', 'derailleur/engaged',
                  'rbla/mode', '/diagnostics'):
        assert f'| `{topic}` |' in readme, f'README lacks topic {topic}'
