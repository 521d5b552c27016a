"""Closed forms (3)-(18), (32) and the Eq. (7) integrator, against hand derivations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rbla_ros.errors import ConfigError
from rbla_ros.model import design
from rbla_ros.model.longitudinal import integrate, LongitudinalModel

# The paper's Fig. 4 case (§4): R_A = 1, R_BL = 0.4, R_s = 1, k = 4.5 N·m/deg, theta_s0 = 240 deg,
# m_c = 1150 kg, a 62 cm wheel *diameter* (r_w = 0.31 m), J = 0.
RA, RB, RS = 1.0, 0.4, 1.0
K = 4.5 * 180.0 / math.pi          # N·m/rad
THETA0 = math.radians(240.0)
M, RW = 1150.0, 0.31


def fig4() -> design.LaunchResponse:
    return design.LaunchResponse(ra=RA, rb=RB, rs=RS, k_theta=K, theta_s0=THETA0, m_c=M, r_w=RW)


def test_fig4_closed_forms() -> None:
    """Eqs. (9), (10), (13)-(15) by hand.

    omega^2 = R_s^2 (R_A-R_B)^2 k / (4 r_w^2 m_c) = 0.36 * 257.831 / (4 * 0.0961 * 1150)
            = 92.819 / 442.06 = 0.209970  ->  omega = 0.458224 rad/s.
    A = 2 r_w theta_s0 / (R_s (R_A - R_B)) = 0.62 * 4.188790 / 0.6 = 4.328417 m.
    t_s = pi / (2 omega) = 3.428007 s;  top speed A omega = 1.983386 m/s;
    peak acceleration A omega^2 = 0.908836 m/s^2.
    """
    lr = fig4()
    assert lr.omega == pytest.approx(0.458224, rel=1e-5)
    assert lr.amplitude == pytest.approx(4.328417, rel=1e-6)
    assert lr.time_to_top_speed == pytest.approx(3.428007, rel=1e-6)
    assert lr.top_speed == pytest.approx(1.983386, rel=1e-5)
    assert lr.peak_acceleration == pytest.approx(0.908836, rel=1e-5)
    # The spring is empty exactly at t_s: x(t_s) = A, and Eq. (3) gives theta_s = 0 there.
    x_ts = lr.position(lr.time_to_top_speed)
    assert x_ts == pytest.approx(lr.amplitude, rel=1e-12)
    assert design.spring_from_displacement(x_ts, THETA0, RA, RB, RS, RW) == pytest.approx(
        0.0, abs=1e-12)


def test_integrator_matches_eqs_8_11_12() -> None:
    """RK4 on Eq. (7), drag and grade off, against (8), (11), (12) within 0.1% of their peaks."""
    lr = fig4()
    model = LongitudinalModel(ra=RA, rb=RB, rs=RS, k_theta=K, m_c=M, r_w=RW)
    traj = integrate(model, THETA0, t_end=lr.time_to_top_speed, dt=1e-3)
    x = np.array([lr.position(t) for t in traj.t])
    v = np.array([lr.velocity(t) for t in traj.t])
    a = np.array([lr.acceleration(t) for t in traj.t])
    assert np.max(np.abs(traj.x - x)) / lr.amplitude < 1e-3
    assert np.max(np.abs(traj.v - v)) / lr.top_speed < 1e-3
    assert np.max(np.abs(traj.a - a)) / lr.peak_acceleration < 1e-3
    assert traj.v[-1] == pytest.approx(lr.top_speed, rel=1e-3)


def test_integrator_with_grade_matches_corrected_eq_10() -> None:
    """Uphill at psi = 1 deg: x = A_psi (1 - cos omega t) with the statically balanced amplitude.

    Eq. (7) has the constant force F0 - W sin(psi) with F0 = R_s dR k theta_s0 / (2 r_w) and the
    stiffness K = R_s^2 dR^2 k / (4 r_w^2), so A_psi = (F0 - W sin psi) / K
    = 2 r_w theta_s0 / (R_s dR) - 4 r_w^2 W sin(psi) / (R_s^2 dR^2 k).
    """
    psi = math.radians(1.0)
    dr = RA - RB
    weight = M * design.GRAVITY
    a_psi = 2 * RW * THETA0 / (RS * dr) - 4 * RW ** 2 * weight * math.sin(psi) / (
        RS ** 2 * dr ** 2 * K)
    lr = design.LaunchResponse(ra=RA, rb=RB, rs=RS, k_theta=K, theta_s0=THETA0, m_c=M, r_w=RW,
                               grade_rad=psi)
    assert lr.amplitude == pytest.approx(a_psi, rel=1e-12)
    model = LongitudinalModel(ra=RA, rb=RB, rs=RS, k_theta=K, m_c=M, r_w=RW, grade_rad=psi)
    traj = integrate(model, THETA0, t_end=3.0, dt=1e-3)
    expected = a_psi * (1 - np.cos(lr.omega * traj.t))
    assert np.max(np.abs(traj.x - expected)) / a_psi < 1e-3


def test_integrator_with_drag_conserves_energy() -> None:
    """With drag on, spring energy released = kinetic energy + drag work, within 0.1%.

    Released spring energy 1/2 k (theta_s0^2 - theta_s^2), kinetic 1/2 m v^2 and drag work the
    integral of 1/2 C_D S rho v^2 dx (trapezoid over the fine step).
    """
    cds = 0.7 * 2.2
    model = LongitudinalModel(ra=RA, rb=RB, rs=RS, k_theta=K, m_c=M, r_w=RW, drag_area_cd=cds)
    traj = integrate(model, THETA0, t_end=4.0, dt=1e-3, stop_when_empty=True)
    theta = np.array([model.spring_angle(x, THETA0) for x in traj.x])
    released = 0.5 * K * (THETA0 ** 2 - theta[-1] ** 2)
    kinetic = 0.5 * M * traj.v[-1] ** 2
    drag_force = 0.5 * cds * 1.225 * traj.v ** 2
    drag_work = float(np.sum(0.5 * (drag_force[1:] + drag_force[:-1]) * np.diff(traj.x)))
    assert drag_work > 0.0
    assert kinetic + drag_work == pytest.approx(released, rel=1e-3)
    assert theta[-1] <= 0.0  # stopped at the first step past empty


def test_eq3_and_eq4_and_eq5() -> None:
    """Eq. (3) both ways; (4) and (5) at a static point (x'' = 0 gives F_T r_w = axle torque)."""
    x = design.displacement_from_spring(1.0, 3.0, RA, RB, RS, RW)
    assert x == pytest.approx(2 * RW * 2.0 / (RS * 0.6))
    assert design.spring_from_displacement(x, 3.0, RA, RB, RS, RW) == pytest.approx(1.0)
    torque = design.axle_spring_torque(2.0, K, RA, RB, RS)
    assert torque == pytest.approx(0.5 * 0.6 * K * 2.0)
    force = design.thrust_force(2.0, 0.0, k_theta=K, ra=RA, rb=RB, rs=RS, r_w=RW, j=1.0)
    assert force * RW == pytest.approx(torque)
    assert design.thrust_force(2.0, 1.0, k_theta=K, ra=RA, rb=RB, rs=RS, r_w=RW,
                               j=2.0) == pytest.approx(force - 2.0 / RW ** 2)


def test_spring_sizing_16_to_18() -> None:
    """Table 1's spring (d = 17.4 mm, D = 202 mm, N_a = 53) with E = 200 GPa, by hand.

    k = d^4 E / (64 D N) = (0.0174^4 * 200e9) / (64 * 0.202 * 53) = 18333.6 / 685.18 = 26.757.
    C = 202 / 17.4 = 11.609;  K_i = (4C^2 - C - 1) / (4C(C - 1)) = 526.48 / 492.64 = 1.06870.
    sigma = 32 K_i k theta / (pi d^3) at theta = 18.8 rad.
    """
    k = design.torsion_spring_stiffness(0.0174, 0.202, 53, 200e9)
    assert k == pytest.approx(0.0174 ** 4 * 200e9 / (64 * 0.202 * 53), rel=1e-12)
    assert k == pytest.approx(26.757, rel=1e-4)
    c = design.spring_index(0.0174, 0.202)
    ki = design.stress_factor(c)
    assert ki == pytest.approx((4 * c * c - c - 1) / (4 * c * (c - 1)), rel=1e-12)
    assert ki == pytest.approx(1.06870, rel=1e-4)
    sigma = design.bending_stress(k, 18.8, 0.0174, c)
    assert sigma == pytest.approx(32 * ki * k * 18.8 / (math.pi * 0.0174 ** 3), rel=1e-12)
    assert design.spring_length(53, 0.0174) == pytest.approx(0.9222)
    # Mass: the printed formula and the coil's wire volume differ by exactly 4/pi.
    paper = design.spring_mass_paper(53, 0.202, 0.0174)
    wire = design.spring_wire_mass(53, 0.202, 0.0174)
    assert paper == pytest.approx(math.pi * 8050 * 53 * 0.202 * 0.0174 ** 2)
    assert paper / wire == pytest.approx(4 / math.pi)
    assert design.stress_factor(4.0) == pytest.approx(59 / 48)


def test_effective_inertia_32() -> None:
    """Eq. (32) as printed, and reflected by kinetic energy, worked by hand for round numbers.

    R_A = 2, R_B = 1, R_s = 0.5; J_w = 1, J_D = 0.02 kg·m^2; d_A1 = 0.2, d_B1 = 0.1,
    d_s1 = 0.1 m, so d_A2 = d_A1/R_A = 0.1, d_B2 = d_B1 R_B = 0.1, d_s2 = d_s1/R_s = 0.2 m;
    rho w_g = 32/pi, so that pi/32 rho w_g = 1.

    Printed: 2 J_D/(R_A - R_B)^2 = 0.04; the bracket is
    0.2^4 + 0.1^4 + 0.1^4/2^2 + 0.1^4/1^2 + 2 * 0.2^4/(0.5^2 * 1^2)
    = 0.0016 + 0.0001 + 0.000025 + 0.0001 + 0.0128 = 0.014625, so J = 1.054625.

    Kinetic (each part at its speed n relative to the axle, J n^2): A1, B1 at 1, A2 at R_A = 2,
    B2 at R_B = 1, the carrier and s1 at (R_A - R_B)/2 = 0.5, s2 at R_s * 0.5 = 0.25:
    J_D n^2 = 0.005; discs 0.0016 + 0.0001 + 0.0001 * 4 + 0.0001 * 1 + 0.0001 * 0.25
    + 0.0016 * 0.0625 = 0.002325, so J = 1.007325.
    """
    inp = design.InertiaInputs(j_w=1.0, j_d=0.02, d_a1=0.2, d_b1=0.1, d_s1=0.1, width=0.025,
                               density=32.0 / (math.pi * 0.025))
    ra, rb, rs = 2.0, 1.0, 0.5
    assert design.effective_inertia_paper(inp, ra, rb, rs) == pytest.approx(1.054625, rel=1e-12)
    assert design.effective_inertia_kinetic(inp, ra, rb, rs) == pytest.approx(1.007325,
                                                                              rel=1e-12)
    with pytest.raises(ConfigError, match='rb'):
        design.effective_inertia_paper(inp, ra, ra, rs)


def test_the_kinematic_inertia_sizes_the_output_sheave_by_the_belt() -> None:
    """Eq. (32) both ways, by hand, at R_B = 0.5 (where the two sizings differ).  Units chosen
    so that pi/32 rho w_g = 1 (a disc of diameter d is d^4).  R_A = 2, R_s = 0.5, J_w = 1,
    J_D = 0.02, d_A1 = 0.2, d_B1 = d_s1 = 0.1.

    Speeds relative to the axle: A1, B1 at 1; A2 at R_A = 2 (d_A2 = d_A1 / R_A = 0.1); B2 at
    R_B = 0.5; the carrier and s1 at (R_A - R_B)/2 = 0.75; s2 at R_s * 0.75 = 0.375
    (d_s2 = d_s1 / R_s = 0.2).  Common part: J_w + J_D 0.75^2 = 1.01125, and the discs other
    than B2, 0.2^4 + 0.1^4 + 0.1^4 * 4 + 0.1^4 * 0.5625 + 0.2^4 * 0.140625
    = 0.0016 + 0.0001 + 0.0004 + 0.00005625 + 0.000225 = 0.00238125.

    Kinematic, d_B2 = d_B1 / R_B = 0.2: B2 adds 0.2^4 * 0.25 = 0.0004, J = 1.01403125.
    Printed, d_B2 = d_B1 R_B = 0.05: B2 adds 0.05^4 * 0.25 = 0.0000015625, J = 1.0136328125.
    """
    inp = design.InertiaInputs(j_w=1.0, j_d=0.02, d_a1=0.2, d_b1=0.1, d_s1=0.1, width=0.025,
                               density=32.0 / (math.pi * 0.025))
    ra, rb, rs = 2.0, 0.5, 0.5
    assert design.effective_inertia_kinetic(inp, ra, rb, rs, 'kinematic') == pytest.approx(
        1.01403125, rel=1e-12)
    assert design.effective_inertia_kinetic(inp, ra, rb, rs, 'printed') == pytest.approx(
        1.0136328125, rel=1e-12)
    assert design.sheave_b2(0.1, 0.5, 'kinematic') == pytest.approx(0.2)
    with pytest.raises(ConfigError, match='inertia'):
        design.effective_inertia_kinetic(inp, ra, rb, rs, 'divided')


def test_rbla_design_shows_eq32_both_ways_for_table1() -> None:
    """`rbla_design cycle --inertia kinematic` evaluates with the belt's sizing, and the report's
    lines give both models for each design.  Table 1 at R_BB = 3.35 with §5's estimates
    (d_B1 = 0.1 m, 25 mm steel discs, pi/32 rho w_g = 19.757 kg/m^3): B2 printed
    (d_B2 = 0.335 m) adds 19.757 * 0.335^4 * 3.35^2 = 2.792 kg·m^2, kinematic
    (d_B2 = 0.02985 m) 19.757 * 0.02985^4 * 3.35^2 = 0.000176 kg·m^2: the printed J at R_BB is
    2.792 kg·m^2 larger: the issue's "about 2.8"."""
    from rbla_ros.evaluation.cli import inertia_lines
    from rbla_ros.evaluation.epa import TABLE1, Vehicle
    from rbla_ros.model.cycle import DriveCycle, load_cycle

    disc = math.pi / 32.0 * 8050.0 * 0.025
    b2_printed = disc * (0.1 * 3.35) ** 4 * 3.35 ** 2
    b2_kinematic = disc * (0.1 / 3.35) ** 4 * 3.35 ** 2
    printed, kinematic = (Vehicle(inertia_model=m).inertia_at(TABLE1, TABLE1.rb_b)
                          for m in ('printed', 'kinematic'))
    assert printed - kinematic == pytest.approx(b2_printed - b2_kinematic, rel=1e-9)
    assert printed - kinematic == pytest.approx(2.792, abs=0.001)
    udds = load_cycle('udds')
    first_minute = DriveCycle(udds.t_s[:61], udds.v_m_s[:61])  # the lines' form, not the cycle
    lines = inertia_lines([('Table 1', TABLE1)], first_minute, Vehicle())
    assert len(lines) == 3 and 'printed' in lines[1] and 'kinematic' in lines[2]
    assert f'J {printed:6.3f}' in lines[1] and f'J {kinematic:6.3f}' in lines[2]


@pytest.mark.parametrize(('kwargs', 'name'), [
    ({'rb': 1.0}, 'rb'), ({'k_theta': -1.0}, 'k_theta'), ({'m_c': 0.0}, 'm_c'),
])
def test_launch_response_rejects(kwargs: dict[str, float], name: str) -> None:
    args = dict(ra=RA, rb=RB, rs=RS, k_theta=K, theta_s0=THETA0, m_c=M, r_w=RW)
    args.update(kwargs)
    with pytest.raises(ConfigError, match=name):
        design.LaunchResponse(**args)
