"""The benchtop rig model: Fig. 10 torque line, strap limits, shifts and energy, by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rbla_ros.errors import ConfigError
from rbla_ros.model.drivetrain import Mode, Transmission
from rbla_ros.model.rig import Drive, OperatorProfile, RigConfig, RigModel
from rbla_ros.model.springs import StrapSpring

R_D = 0.184
STRAP = 0.9
DRAG = 0.73
DT = 1e-3


def rig(k_n_per_mm: float = 0.36, **kwargs: float) -> RigConfig:
    trans = Transmission(ratio_a=1.0, sprocket_ratios=(0.875, 1.0, 1.125), spring_ratio=1.0,
                         wind_direction=-1, brake_gear=0, idle_gear=1, launch_gear=2)
    return RigConfig(transmission=trans, spring=StrapSpring(k_n_per_mm * 1000.0, R_D, STRAP),
                     **kwargs)


@pytest.mark.parametrize('k_n_per_mm', [0.36, 0.72, 1.44])
def test_brake_torque_is_linear_with_eq5_slope(k_n_per_mm: float) -> None:
    """Handle torque in the brake gear at constant speed: 0.73 + k r_d^2 ((R_A - R_B)/2)^2 theta_w.

    The spool winds (R_A - R_B)/2 = 1/16 rad per axle radian, the spring pulls k r_d theta_D on
    the strap, giving k r_d^2 theta_D about the spool and, through the differential,
    k r_d^2 theta_D / 16 = k r_d^2 theta_w / 256 on the axle.  At constant speed the operator
    supplies that plus the 0.73 N·m drag.
    """
    model = RigModel(rig(k_n_per_mm), initial_gear=0)
    angles, torques = [], []
    for _ in range(6000):
        model.advance(DT, Drive.SPEED, 12.0)
        if model.axle_speed_rad_s == 12.0:
            angles.append(model.axle_angle_rad)
            torques.append(model.handle_torque_nm)
    slope, offset = np.polyfit(angles, torques, 1)
    expected = k_n_per_mm * 1000.0 * R_D ** 2 * (0.125 / 2) ** 2
    assert slope == pytest.approx(expected, rel=0.01)
    assert offset == pytest.approx(DRAG, rel=0.01)
    residual = np.array(torques) - (offset + slope * np.array(angles))
    assert np.max(np.abs(residual)) < 1e-6  # linear, not merely close to a line


def test_strap_limit_is_a_rigid_stop() -> None:
    """Cranking on in the brake gear stops at theta_D = L / r_d = 4.891 rad and locks the axle."""
    model = RigModel(rig(), initial_gear=0)
    limit = STRAP / R_D
    for _ in range(12000):  # 12 s at 8 rad/s = 96 rad of axle > 16 * 4.891 = 78.3 rad
        model.advance(DT, Drive.SPEED, 8.0)
        assert model.spring_angle_rad <= limit + 1e-12
    assert model.spring_angle_rad == pytest.approx(limit)
    assert model.limit_events >= 1
    assert model.axle_speed_rad_s == pytest.approx(0.0, abs=8.0 * DT * 40)
    assert model.spring_energy_j == pytest.approx(0.5 * 360.0 * STRAP ** 2)


def test_slack_strap_gives_no_torque() -> None:
    """From empty, the launch gear unwinds past zero: the strap goes slack, only drag remains."""
    model = RigModel(rig(), initial_gear=2)
    for _ in range(1000):
        model.advance(DT, Drive.SPEED, 5.0)
    assert model.spring_angle_rad < 0.0
    assert model.spring_torque_nm == 0.0
    assert model.spring_energy_j == 0.0
    assert model.axle_torque_nm == pytest.approx(-DRAG)


def test_idle_holds_the_spring_while_the_axle_turns() -> None:
    """R_B = R_A: theta_D = (theta_A - theta_B)/2 = 0, the differential's stasis (§2)."""
    model = RigModel(rig(), initial_gear=1)
    model.spring_angle_rad = 2.0
    for _ in range(2000):
        model.advance(DT, Drive.SPEED, 10.0)
    assert model.spring_angle_rad == 2.0
    assert model.axle_angle_rad > 10.0
    assert model.axle_torque_nm == pytest.approx(-DRAG)


def test_shift_needs_chain_motion_and_time() -> None:
    """A request at rest waits; moving, it engages after shift_travel_rad of axle rotation."""
    model = RigModel(rig(shift_travel_rad=math.pi, shift_time_s=0.05))
    model.request_gear(0)
    for _ in range(500):
        model.advance(DT, Drive.TORQUE, 0.0)  # at rest, no torque: nothing moves
    assert model.engaged_gear == 1 and model.derailleur.shifting
    model.axle_speed_rad_s = 0.0
    turned_at_engage = None
    for _ in range(2000):
        model.advance(DT, Drive.SPEED, 20.0)
        if model.engaged_gear == 0:
            turned_at_engage = model.axle_angle_rad
            break
    assert turned_at_engage is not None
    assert math.pi <= turned_at_engage < math.pi + 20.0 * DT + 1e-9


def test_zero_travel_shift_engages_after_shift_time() -> None:
    model = RigModel(rig(shift_travel_rad=0.0, shift_time_s=0.0))
    model.request_gear(2)
    model.advance(DT, Drive.TORQUE, 0.0)
    assert model.engaged_gear == 2


def test_invalid_gear_is_refused_by_name() -> None:
    model = RigModel(rig())
    with pytest.raises(ConfigError, match='gear: 3 is not a gear index'):
        model.request_gear(3)


def test_release_energy_balance() -> None:
    """Let go in the launch gear: spring energy released = axle KE gained + drag work.

    Released 1/2 k r_d^2 (theta_0^2 - theta_1^2); KE 1/2 J omega^2 from rest; drag work
    0.73 N·m times the axle angle turned.  RK4 at 1 ms keeps this within 1e-4.
    """
    cfg = rig(1.44)
    model = RigModel(cfg, initial_gear=2)
    model.spring_angle_rad = 4.5
    e0 = cfg.spring.energy(4.5)
    while model.spring_angle_rad > 0.0:
        model.advance(DT, Drive.TORQUE, 0.0)
    released = e0 - model.spring_energy_j
    balance = model.kinetic_energy_j + DRAG * model.axle_angle_rad
    assert released == pytest.approx(balance, rel=1e-4)
    assert model.drag_work_j == pytest.approx(DRAG * model.axle_angle_rad, rel=1e-9)


def test_static_friction_holds_a_weak_spring() -> None:
    """At rest in the launch gear with spring torque on the axle below 0.73 N·m nothing moves."""
    model = RigModel(rig(0.36), initial_gear=2)
    model.spring_angle_rad = 0.5  # axle torque = 12.19 * 0.5 / 16 = 0.38 N·m < 0.73 N·m
    for _ in range(100):
        model.advance(DT, Drive.TORQUE, 0.0)
    assert model.axle_angle_rad == 0.0 and model.axle_speed_rad_s == 0.0


def test_profile_phases_and_release() -> None:
    prof = OperatorProfile.from_lists(names=['a', 'b'], drives=['speed', 'torque'],
                                      values=[1.0, 0.0], demands=[-1.0, 1.0],
                                      durations=[1.0, 2.0])
    assert prof.duration_s == 3.0
    assert prof.phase_at(0.5)[1].name == 'a'
    assert prof.phase_at(1.5)[1].drive is Drive.TORQUE
    assert prof.phase_at(3.5)[1].name == 'released'
    looped = OperatorProfile(prof.phases, loop=True)
    assert looped.phase_at(3.5)[1].name == 'a'


@pytest.mark.parametrize(('kwargs', 'name'), [
    ({'drives': ['speed', 'walk']}, 'profile.drive'),
    ({'values': [1.0]}, 'profile.value'),
    ({'durations': [1.0, 0.0]}, 'profile.duration_s'),
    ({'demands': [math.nan, 1.0]}, 'profile.demand'),
])
def test_profile_rejects(kwargs: dict[str, list[object]], name: str) -> None:
    args: dict[str, list[object]] = dict(names=['a', 'b'], drives=['speed', 'torque'],
                                         values=[1.0, 0.0], demands=[-1.0, 1.0],
                                         durations=[1.0, 2.0])
    args.update(kwargs)
    with pytest.raises(ConfigError, match=name):
        OperatorProfile.from_lists(**args)  # type: ignore[arg-type]


def test_mode_of_each_gear() -> None:
    trans = rig().transmission
    assert [trans.mode_of(g) for g in range(3)] == [Mode.BRAKE, Mode.IDLE, Mode.LAUNCH]


@pytest.mark.parametrize(('name', 'kwargs'), [
    ('inertia_kg_m2', {'inertia_kg_m2': 0.0}),
    ('drag_torque_nm', {'drag_torque_nm': -0.1}),
    ('shift_time_s', {'shift_time_s': math.inf}),
])
def test_rig_config_rejects(name: str, kwargs: dict[str, float]) -> None:
    with pytest.raises(ConfigError, match=name):
        rig(**kwargs)
