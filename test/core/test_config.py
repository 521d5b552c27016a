"""config/rig.yaml holds the paper's values, and docs/ documents every parameter and topic."""

from __future__ import annotations

import math
import re

from conftest import RIG_YAML, ROOT
import pytest

from rbla_ros import graph
from rbla_ros.errors import ConfigError
from rbla_ros.params.specs import (
    build_policy,
    build_rig,
    build_vehicle,
    CAN_BRIDGE_PARAMS,
    CONTROLLER_PARAMS,
    controller_specs,
    defaults,
    LIVE_VIEW_PARAMS,
    load_params_file,
    LOGGER_PARAMS,
    PLANT_PARAMS,
    plant_specs,
    REPLAY_PARAMS,
)

SEDAN_YAML = str(ROOT / 'config' / 'sedan.yaml')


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
    # The shift to idle still winds pi/16 (half a turn at 0.0625 rad/rad), then the 0.05 rad
    # charge margin and the 0.2 rad left for a chain that slips into the brake gear.
    assert policy.full_threshold_rad == pytest.approx(4.8 - math.pi / 16 - 0.05 - 0.2)


@pytest.mark.parametrize(('path', 'model'), [(RIG_YAML, 'rig'), (SEDAN_YAML, 'sedan')])
def test_yaml_lists_every_parameter(path: str, model: str) -> None:
    import yaml

    doc = yaml.safe_load(open(path, encoding='utf-8'))
    listed = set(doc['/**']['ros__parameters'])
    plant = listed | set(doc['plant_emulator']['ros__parameters'])
    controller = listed | set(doc['mode_controller']['ros__parameters'])
    assert {s.name for s in plant_specs(model)} <= plant
    assert {s.name for s in controller_specs(model)} <= controller


def test_sedan_yaml_holds_table_1() -> None:
    """Table 1 'Sedan': R_A 2.23, R_BL 2.04, R_BB 3.35, R_s 0.34, theta_smax 18.8 rad, N_a 53,
    d_s 17.4 mm, D_s 202 mm; m_c 1150 kg, 0.62 m wheel.  k from Eq. (16) with E = 196.5 GPa:
    0.0174^4 * 196.5e9 / (64 * 0.202 * 53) = 26.288 N·m/rad; C = 11.61 in [4, 12]; sigma at
    18.8 rad from Eq. (17) = 1021 MPa <= 1030 MPa."""
    values = load_params_file(SEDAN_YAML, 'plant_emulator', plant_specs('sedan'))
    cfg = build_vehicle(values)
    trans = cfg.transmission
    assert (trans.ratio_a, trans.ratio(trans.launch_gear), trans.ratio(trans.brake_gear),
            trans.spring_ratio) == (2.23, 2.04, 3.35, 0.34)
    assert cfg.spring.max_angle_rad == 18.8
    assert cfg.spring.stiffness_nm_per_rad == pytest.approx(26.288, rel=1e-4)
    assert (cfg.mass_kg, cfg.wheel_radius_m) == (1150.0, 0.31)
    c = 0.202 / 0.0174
    ki = (4 * c * c - c - 1) / (4 * c * (c - 1))
    sigma = 32 * ki * cfg.spring.stiffness_nm_per_rad * 18.8 / (math.pi * 0.0174 ** 3)
    assert sigma == pytest.approx(1021e6, rel=2e-3)


def test_unknown_parameter_in_node_section(tmp_path: object) -> None:
    path = tmp_path / 'p.yaml'  # type: ignore[operator]
    path.write_text('plant_emulator:\n  ros__parameters:\n    stifness: 1.0\n')
    with pytest.raises(ConfigError, match='stifness'):
        load_params_file(str(path), 'plant_emulator', PLANT_PARAMS)


def test_recording_yaml_holds_the_defaults() -> None:
    """config/recording.yaml: every logger and replay parameter at its default (but the
    empty ``topics`` lists, which rcl's YAML parser cannot read)."""
    path = str(ROOT / 'config' / 'recording.yaml')
    for node, specs in (('mcap_logger', LOGGER_PARAMS), ('bag_replay', REPLAY_PARAMS)):
        listed = [s for s in specs if s.default != []]
        assert load_params_file(path, node, tuple(listed)) == defaults(tuple(listed))


def test_can_bridge_yaml_lists_every_parameter_at_its_default() -> None:
    """config/can_bridge.yaml names each can_bridge parameter once, at its default."""
    import yaml

    doc = yaml.safe_load((ROOT / 'config' / 'can_bridge.yaml').read_text(encoding='utf-8'))
    listed = doc['can_bridge']['ros__parameters']
    assert set(listed) == {s.name for s in CAN_BRIDGE_PARAMS}
    assert listed == defaults(CAN_BRIDGE_PARAMS)


def test_docs_document_every_parameter_and_topic() -> None:
    """docs/parameters.md has a row per parameter, in the descriptor's own words, and
    docs/topics.md one per topic."""
    table = (ROOT / 'docs' / 'parameters.md').read_text(encoding='utf-8')
    documented = set(re.findall(r'^\| `([a-z0-9_.]+)` \|', table, flags=re.M))
    for spec in (PLANT_PARAMS + CONTROLLER_PARAMS + LOGGER_PARAMS + REPLAY_PARAMS
                 + CAN_BRIDGE_PARAMS + LIVE_VIEW_PARAMS):
        assert spec.name in documented, f'docs/parameters.md lacks parameter {spec.name}'
    # ... and says what the node's own descriptor says (the last column of its row).
    meanings: dict[str, set[str]] = {}  # a name can be in two tables (`topics`)
    for line in table.splitlines():
        cells = re.split(r'(?<!\\)\|', line)
        if len(cells) == 8 and cells[1].strip().startswith('`'):
            meanings.setdefault(cells[1].strip().strip('`'), set()).add(
                cells[6].strip().replace('\\|', '|'))
    for spec in (PLANT_PARAMS + CONTROLLER_PARAMS + LOGGER_PARAMS + REPLAY_PARAMS
                 + CAN_BRIDGE_PARAMS + LIVE_VIEW_PARAMS + plant_specs('sedan')
                 + controller_specs('sedan')):
        assert spec.description in meanings.get(spec.name, set()), spec.name
    topics = (ROOT / 'docs' / 'topics.md').read_text(encoding='utf-8')
    for topic in (graph.JOINT_STATES, graph.DEMAND, graph.ENERGY, graph.GEAR, graph.ENGAGED,
                  graph.MODE, graph.STEP_ACK, graph.STEP_DEMAND, graph.CLOCK, graph.DIAGNOSTICS):
        assert f'| `{topic}` |' in topics, f'docs/topics.md lacks topic {topic}'


def test_the_sedan_files_are_the_one_sedan_definition() -> None:
    """config/sedan.yaml and config/table1.yaml hold model/sedan.py's SEDAN, number for number
    (Table 1 "Sedan" and §5: 1150 kg, r_w 0.31 m, eta0 27.4 mpg, A228 steel)."""
    import yaml

    from rbla_ros.model.sedan import SEDAN

    # Table 1 as printed, in its own units (d_s and D_s in mm).
    assert (SEDAN.ratio_a, SEDAN.ratio_b_launch, SEDAN.ratio_b_brake, SEDAN.spring_ratio,
            SEDAN.spring_angle_limit_rad, SEDAN.active_coils) == (2.23, 2.04, 3.35, 0.34,
                                                                 18.8, 53.0)
    assert (SEDAN.wire_diameter_m * 1e3, SEDAN.coil_diameter_m * 1e3) == pytest.approx(
        (17.4, 202.0), rel=1e-12)
    shared = yaml.safe_load((ROOT / 'config' / 'sedan.yaml').read_text(encoding='utf-8'))
    both = shared['/**']['ros__parameters']
    assert both['ratio_a'] == SEDAN.ratio_a
    assert both['sprocket_ratios'] == SEDAN.sprocket_ratios
    assert both['spring_ratio'] == SEDAN.spring_ratio
    expected = {'spring_wire_diameter_m': SEDAN.wire_diameter_m,
                'spring_coil_diameter_m': SEDAN.coil_diameter_m,
                'spring_active_coils': SEDAN.active_coils,
                'spring_modulus_pa': SEDAN.modulus_pa,
                'spring_angle_limit_rad': SEDAN.spring_angle_limit_rad,
                'spring_stress_limit_pa': SEDAN.stress_limit_pa,
                'vehicle_mass_kg': SEDAN.mass_kg, 'wheel_radius_m': SEDAN.wheel_radius_m,
                'wheel_inertia_kg_m2': SEDAN.wheel_inertia_kg_m2,
                'carrier_inertia_kg_m2': SEDAN.carrier_inertia_kg_m2,
                'gear_a1_diameter_m': SEDAN.gear_a1_diameter_m,
                'gear_b1_diameter_m': SEDAN.gear_b1_diameter_m,
                'gear_s1_diameter_m': SEDAN.gear_s1_diameter_m,
                'gear_width_m': SEDAN.gear_width_m,
                'steel_density_kg_m3': SEDAN.steel_density_kg_m3}
    assert {k: both[k] for k in expected} == expected
    assert shared['mode_controller']['ros__parameters']['spring_angle_max_rad'] == \
        SEDAN.spring_angle_limit_rad
    table1 = yaml.safe_load((ROOT / 'config' / 'table1.yaml').read_text(encoding='utf-8'))
    assert table1['design'] == {'R_A': SEDAN.ratio_a, 'R_BL': SEDAN.ratio_b_launch,
                                'R_BB': SEDAN.ratio_b_brake, 'R_s': SEDAN.spring_ratio,
                                'theta_smax': SEDAN.spring_angle_limit_rad,
                                'N_a': SEDAN.active_coils,
                                'd_s': pytest.approx(SEDAN.wire_diameter_m * 1e3),
                                'D_s': pytest.approx(SEDAN.coil_diameter_m * 1e3)}
    assert table1['vehicle'] == {'mass_kg': SEDAN.mass_kg,
                                 'wheel_radius_m': SEDAN.wheel_radius_m,
                                 'eta0_mpg': SEDAN.eta0_mpg}
