"""Numerical integration of the vehicle equation of motion, Eq. (7), with drag and grade."""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from rbla_ros.errors import check_number
from rbla_ros.model.design import GRAVITY

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class LongitudinalModel:
    """The single-degree-of-freedom system of Eq. (7).

    The forcing is taken from the derivation (Eqs. 3-6), i.e. R_s (R_A - R_B) k theta_s0 /
    (2 r_w); see :mod:`rbla_ros.model.design` for the printed typo.

    Attributes:
        ra, rb, rs: R_A, the engaged R_B, and R_s [-].
        k_theta: spring stiffness [N·m/rad].
        m_c: vehicle mass [kg].
        r_w: wheel radius [m].
        j: effective inertia at the axle [kg·m^2].
        drag_area_cd: C_D * S [m^2]; 0 switches aerodynamic drag off.
        air_density: rho_a [kg/m^3].
        grade_rad: psi [rad], uphill positive.

    """

    ra: float
    rb: float
    rs: float
    k_theta: float
    m_c: float
    r_w: float
    j: float = 0.0
    drag_area_cd: float = 0.0
    air_density: float = 1.225
    grade_rad: float = 0.0

    def __post_init__(self) -> None:
        """Reject non-physical values.

        Raises:
            ConfigError: naming the parameter.

        """
        for name in ('rs', 'k_theta', 'm_c', 'r_w', 'air_density'):
            check_number(name, getattr(self, name), minimum=0.0)
        for name in ('j', 'drag_area_cd'):
            check_number(name, getattr(self, name), minimum=0.0, strict=False)

    @property
    def stiffness(self) -> float:
        """The x_c coefficient of Eq. (7), R_s^2 (R_A - R_B)^2 k / (4 r_w^2) [N/m]."""
        return self.rs ** 2 * (self.ra - self.rb) ** 2 * self.k_theta / (4.0 * self.r_w ** 2)

    @property
    def mass(self) -> float:
        """m_c + J / r_w^2 [kg]."""
        return self.m_c + self.j / self.r_w ** 2

    def forcing(self, theta_s0: float) -> float:
        """Spring force at x_c = 0, R_s (R_A - R_B) k theta_s0 / (2 r_w) [N]."""
        return self.rs * (self.ra - self.rb) * self.k_theta * theta_s0 / (2.0 * self.r_w)

    def spring_angle(self, x_c: float, theta_s0: float) -> float:
        """Eq. (3): theta_s after the vehicle moved x_c [rad]."""
        return theta_s0 - self.rs * (self.ra - self.rb) * x_c / (2.0 * self.r_w)

    def acceleration(self, x_c: float, v: float, theta_s0: float) -> float:
        """Eq. (7) solved for x_c'' [m/s^2]."""
        drag = 0.5 * self.drag_area_cd * self.air_density * v * abs(v)
        grade = self.m_c * GRAVITY * math.sin(self.grade_rad)
        return (self.forcing(theta_s0) - self.stiffness * x_c - drag - grade) / self.mass


@dataclass(frozen=True)
class Trajectory:
    """Sampled solution: time [s], position [m], velocity [m/s], acceleration [m/s^2]."""

    t: FloatArray
    x: FloatArray
    v: FloatArray
    a: FloatArray


def integrate(model: LongitudinalModel, theta_s0: float, *, t_end: float, dt: float,
              x0: float = 0.0, v0: float = 0.0, stop_when_empty: bool = False) -> Trajectory:
    """Integrate Eq. (7) with classical fourth-order Runge-Kutta at a fixed step.

    Args:
        model: the system.
        theta_s0: spring deflection at x_c = 0 [rad].
        t_end: end time [s].
        dt: step [s].
        x0: initial position [m].
        v0: initial velocity [m/s].
        stop_when_empty: stop at the first step where theta_s reaches 0, as the controller
            does by shifting to idle (§3, "control of the variable transmission will prohibit
            the vehicle response beyond the time where theta_s = 0").

    Returns:
        The sampled trajectory, including t = 0.

    Raises:
        ConfigError: if ``dt`` or ``t_end`` is not positive.

    """
    check_number('dt', dt, minimum=0.0)
    check_number('t_end', t_end, minimum=0.0)
    n = int(math.ceil(t_end / dt - 1e-9))
    t = np.zeros(n + 1)
    x = np.zeros(n + 1)
    v = np.zeros(n + 1)
    a = np.zeros(n + 1)
    x[0], v[0] = x0, v0
    a[0] = model.acceleration(x0, v0, theta_s0)
    xi, vi = x0, v0
    last = n
    for i in range(1, n + 1):
        k1x, k1v = vi, model.acceleration(xi, vi, theta_s0)
        k2x = vi + 0.5 * dt * k1v
        k2v = model.acceleration(xi + 0.5 * dt * k1x, k2x, theta_s0)
        k3x = vi + 0.5 * dt * k2v
        k3v = model.acceleration(xi + 0.5 * dt * k2x, k3x, theta_s0)
        k4x = vi + dt * k3v
        k4v = model.acceleration(xi + dt * k3x, k4x, theta_s0)
        xi += dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
        vi += dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        t[i], x[i], v[i] = i * dt, xi, vi
        a[i] = model.acceleration(xi, vi, theta_s0)
        if stop_when_empty and model.spring_angle(xi, theta_s0) <= 0.0:
            last = i
            break
    return Trajectory(t[:last + 1], x[:last + 1], v[:last + 1], a[:last + 1])
