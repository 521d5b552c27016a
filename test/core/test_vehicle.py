"""The vehicle core: the UDDS trace, Eq. (19), exact kinematics and the energy account."""

from __future__ import annotations

import math

from conftest import ROOT  # noqa: I001
import numpy as np
import pytest

from rbla_ros.errors import ConfigError
from rbla_ros.model.cycle import DriveCycle, load_cycle, MPH
from rbla_ros.model.vehicle import VehicleModel
from rbla_ros.params.specs import build_vehicle, load_params_file, plant_specs

SEDAN = str(ROOT / 'config' / 'sedan.yaml')


def sedan(cycle: DriveCycle | None = None, **over: object) -> VehicleModel:
    values = load_params_file(SEDAN, 'plant_emulator', plant_specs('sedan'))
    values.update(over)  # type: ignore[arg-type]
    return VehicleModel(build_vehicle(values, cycle=cycle))


def test_udds_matches_its_documented_shape() -> None:
    """ROS-ON-PIP.md: 1,370 rows at 1 Hz, top speed 56.7 mph, 11.99 km, 17 drops to zero."""
    c = load_cycle()
    assert c.t_s.size == 1370 and c.duration_s == 1369.0
    assert np.max(c.v_m_s) == pytest.approx(56.7 * MPH)
    assert c.distance_m() == pytest.approx(11990, abs=1)
    v = c.v_m_s
    assert int(np.sum((v[1:] == 0) & (v[:-1] > 0))) == 17


def test_stepping_reproduces_distance_and_eq19_exactly() -> None:
    """Linear speed between samples: 1 kHz steps sum to the trapezoid distance (21) and to E of
    Eq. (19) to rounding, because every step lies inside one segment."""
    model = sedan()
    while not model.finished:
        model.step(1e-3)
    c = model.cycle
    assert model.position_m == pytest.approx(c.distance_m(), rel=1e-12)
    assert model.cycle_positive_ke_j == pytest.approx(c.positive_kinetic_energy(1150.0),
                                                      rel=1e-12)


def test_one_brake_then_launch_by_hand() -> None:
    """10 m/s -> 0 in 5 s, stop 2 s, 0 -> 10 m/s in 5 s, brake gear then launch gear.

    Braking covers 25 m = 80.645 axle rad; in R_BB the spring winds
    R_s (R_BB - R_A) / 2 = 0.34 * 1.12 / 2 = 0.1904 rad per axle rad: 15.355 rad.  Launching
    unwinds 0.34 * 0.19 / 2 = 0.0323 rad per axle rad: 2.6048 rad over the same 25 m.
    """
    cycle = DriveCycle(np.array([0.0, 5.0, 7.0, 12.0]), np.array([10.0, 0.0, 0.0, 10.0]))
    model = sedan(cycle)
    model.request_gear(2)
    model.derailleur.engaged = 2
    for _ in range(5000):
        model.step(1e-3)
    assert model.spring_angle_rad == pytest.approx(0.1904 * 25.0 / 0.31, rel=1e-9)
    model.request_gear(0)
    for _ in range(7000):
        model.step(1e-3)
    wound = 0.1904 * 25.0 / 0.31
    assert model.spring_angle_rad == pytest.approx(wound - 0.0323 * 25.0 / 0.31, rel=1e-6)
    k = model.config.spring.stiffness_nm_per_rad
    assert model.spring_absorbed_j == pytest.approx(0.5 * k * wound ** 2, rel=1e-9)
    assert model.spring_absorbed_j - model.spring_delivered_j == pytest.approx(
        model.spring_energy_j, rel=1e-9)


def test_spring_acceleration_is_eq23() -> None:
    """|a| = R_s (R_BB - R_A) r_w k theta / (2 (J + m r_w^2)) in the brake gear."""
    cfg = sedan().config
    k, j = cfg.spring.stiffness_nm_per_rad, cfg.inertia_by_gear[2]
    expected = 0.34 * (3.35 - 2.23) * 0.31 * k * 10.0 / (2 * (j + 1150 * 0.31 ** 2))
    assert cfg.spring_acceleration(2, 10.0) == pytest.approx(expected, rel=1e-12)
    assert cfg.spring_acceleration(1, 10.0) == 0.0


def test_drag_adds_its_work_to_the_engine() -> None:
    """Constant 20 m/s for 10 s with C_D S = 0.66 m^2: drag 1/2 * 0.66 * 1.225 * 400 = 161.7 N
    over 200 m is 32.34 kJ, all from the engine."""
    cycle = DriveCycle(np.array([0.0, 10.0]), np.array([20.0, 20.0]))
    model = sedan(cycle, drag_enabled=True)
    while not model.finished:
        model.step(1e-3)
    assert model.engine_j == pytest.approx(0.5 * 0.66 * 1.225 * 400 * 200, rel=1e-9)
    assert model.brake_j == 0.0


def test_limit_is_clamped_and_counted() -> None:
    cycle = DriveCycle(np.array([0.0, 60.0]), np.array([20.0, 0.0]))
    model = sedan(cycle)
    model.request_gear(2)
    model.derailleur.engaged = 2
    while not model.finished:
        model.step(1e-3)
    assert model.spring_angle_rad == 18.8 and model.limit_events > 0


def test_bad_cycles(tmp_path: object) -> None:
    with pytest.raises(ConfigError, match='cycle_file'):
        load_cycle('/nonexistent/udds.csv')
    bad = tmp_path / 'bad.csv'  # type: ignore[operator]
    bad.write_text('time_s,speed_mph\n0,1\n0,2\n')
    with pytest.raises(ConfigError, match='strictly increase'):
        load_cycle(bad)
    bad.write_text('t,v\n0,1\n')
    with pytest.raises(ConfigError, match='needs columns'):
        load_cycle(bad)
    assert math.isfinite(load_cycle().positive_kinetic_energy(1.0))


def test_grade_adds_its_work_to_the_engine() -> None:
    """Constant 10 m/s for 10 s up psi = 0.02 rad: m g sin(psi) = 1150 * 9.80665 * 0.019999
    = 225.54 N over 100 m is 22.554 kJ, all from the engine (Eq. 1's W sin psi)."""
    cycle = DriveCycle(np.array([0.0, 10.0]), np.array([10.0, 10.0]))
    model = sedan(cycle, grade_rad=0.02)
    while not model.finished:
        model.step(1e-3)
    assert model.engine_j == pytest.approx(1150 * 9.80665 * math.sin(0.02) * 100.0, rel=1e-9)
