"""The paper's closed-form design equations (3)-(18) and the effective inertia (32).

Notation follows the paper: ``ra``, ``rb`` and ``rs`` are R_A, R_B and R_s; ``k_theta`` is the
torsional stiffness [N·m/rad]; ``r_w`` the wheel radius [m]; ``m_c`` the vehicle mass [kg]; ``j``
the effective inertia J at the axle [kg·m^2].  Angles are in radians.

Where the printed paper is inconsistent with itself, this module follows the derivation from
Eqs. (1)-(6) and says so:

* Eq. (7) prints the forcing term as R_s (R_A - R_B) k theta_s0 / (4 r_w).  Substituting Eq. (3)
  into Eq. (6) gives / (2 r_w); only that value reproduces the amplitude A of Eq. (10).
* Eq. (10) prints the grade term as 2 r_w^2 W sin(psi) / (R_s^2 (R_A - R_B)^2 k).  The static
  balance of Eq. (7) gives 4 r_w^2 W sin(psi) / (R_s^2 (R_A - R_B)^2 k).
* Eqs. (14) and (15) print -A omega and -A omega^2; with phi = pi, Eq. (11) is
  A omega sin(omega t), so the peak speed and acceleration have magnitude A omega and
  A omega^2.  The functions return the (positive) magnitudes.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from rbla_ros.errors import check_number, ConfigError

#: Standard gravity [m/s^2].
GRAVITY = 9.80665


def displacement_from_spring(theta_s: float, theta_s0: float, ra: float, rb: float, rs: float,
                             r_w: float) -> float:
    """Eq. (3): vehicle displacement x_c [m] for a spring deflection change theta_s0 -> theta_s."""
    return 2.0 * r_w * (theta_s0 - theta_s) / (rs * (ra - rb))


def spring_from_displacement(x_c: float, theta_s0: float, ra: float, rb: float, rs: float,
                             r_w: float) -> float:
    """Eq. (3) solved for theta_s, the form used in Eqs. (22) and (25)."""
    return theta_s0 - rs * (ra - rb) * x_c / (2.0 * r_w)


def axle_spring_torque(theta_s: float, k_theta: float, ra: float, rb: float, rs: float) -> float:
    """Eq. (4): the spring's torque on the axle, R_s (R_A - R_B) k theta_s / 2 [N·m]."""
    return 0.5 * rs * (ra - rb) * k_theta * theta_s


def thrust_force(theta_s: float, x_c_ddot: float, *, k_theta: float, ra: float, rb: float,
                 rs: float, r_w: float, j: float) -> float:
    """Eq. (5): thrust F_T [N] at the tyre from the spring, less the inertia of J."""
    return rs * (ra - rb) * k_theta * theta_s / (2.0 * r_w) - j * x_c_ddot / (r_w * r_w)


@dataclass(frozen=True)
class LaunchResponse:
    """Eqs. (8)-(15): the undamped launch from rest of a spring wound to theta_s0.

    Attributes:
        ra, rb, rs: R_A, R_B (the launch ratio R_BL) and R_s.
        k_theta: torsional stiffness [N·m/rad].
        theta_s0: initial deflection [rad].
        m_c: vehicle mass [kg].
        r_w: wheel radius [m].
        j: effective inertia at the axle [kg·m^2].
        grade_rad: road grade psi [rad] (uphill positive).

    """

    ra: float
    rb: float
    rs: float
    k_theta: float
    theta_s0: float
    m_c: float
    r_w: float
    j: float = 0.0
    grade_rad: float = 0.0

    def __post_init__(self) -> None:
        """Reject a configuration with no spring coupling.

        Raises:
            ConfigError: if R_A equals R_B, or a mass, radius or stiffness is not positive.

        """
        if self.ra == self.rb:
            raise ConfigError('rb', 'R_B equals R_A: the spring is not coupled to the axle')
        for name in ('rs', 'k_theta', 'm_c', 'r_w'):
            check_number(name, getattr(self, name), minimum=0.0)
        check_number('j', self.j, minimum=0.0, strict=False)

    @property
    def delta_r(self) -> float:
        """R_A - R_B."""
        return self.ra - self.rb

    @property
    def omega(self) -> float:
        """Eq. (9): natural frequency [rad/s]."""
        return math.sqrt(self.rs ** 2 * self.delta_r ** 2 * self.k_theta
                         / (4.0 * (self.r_w ** 2 * self.m_c + self.j)))

    @property
    def amplitude(self) -> float:
        """Eq. (10), grade term corrected (module docstring): A [m]."""
        weight = self.m_c * GRAVITY
        return (2.0 * self.r_w * self.theta_s0 / (self.rs * self.delta_r)
                - 4.0 * self.r_w ** 2 * weight * math.sin(self.grade_rad)
                / (self.rs ** 2 * self.delta_r ** 2 * self.k_theta))

    @property
    def time_to_top_speed(self) -> float:
        """Eq. (13): t_s [s]."""
        return 0.5 * math.pi * math.sqrt(4.0 * (self.r_w ** 2 * self.m_c + self.j)
                                         / (self.rs ** 2 * self.delta_r ** 2 * self.k_theta))

    @property
    def top_speed(self) -> float:
        """Eq. (14), as a magnitude: A omega [m/s]."""
        return abs(self.amplitude * self.omega)

    @property
    def peak_acceleration(self) -> float:
        """Eq. (15), as a magnitude: A omega^2 [m/s^2]."""
        return abs(self.amplitude * self.omega ** 2)

    def position(self, t: float) -> float:
        """Eq. (8) with phi = pi: x_c(t) = A [cos(omega t + pi) + 1] [m]."""
        return self.amplitude * (math.cos(self.omega * t + math.pi) + 1.0)

    def velocity(self, t: float) -> float:
        """Eq. (11): -A omega sin(omega t - pi) [m/s]."""
        return -self.amplitude * self.omega * math.sin(self.omega * t - math.pi)

    def acceleration(self, t: float) -> float:
        """Eq. (12): -A omega^2 cos(omega t - pi) [m/s^2]."""
        return -self.amplitude * self.omega ** 2 * math.cos(self.omega * t - math.pi)


# --- Torsion-spring sizing, Eqs. (16)-(18) -------------------------------------------------


def torsion_spring_stiffness(d_s: float, d_coil: float, n_a: float, modulus_pa: float) -> float:
    """Eq. (16): k_theta = d_s^4 E / (64 D_s N_a) [N·m/rad].

    Args:
        d_s: wire diameter [m].
        d_coil: mean coil diameter D_s [m].
        n_a: number of active coils [-].
        modulus_pa: Young's modulus E of the wire [Pa].

    Raises:
        ConfigError: if any argument is not positive.

    """
    for name, value in (('d_s', d_s), ('D_s', d_coil), ('N_a', n_a), ('E', modulus_pa)):
        check_number(name, value, minimum=0.0)
    return d_s ** 4 * modulus_pa / (64.0 * d_coil * n_a)


def spring_index(d_s: float, d_coil: float) -> float:
    """C = D_s / d_s [-]."""
    return d_coil / d_s


def stress_factor(c: float) -> float:
    """Eq. (18): K_i = (4C^2 - C - 1) / (4C (C - 1)) [-].

    Raises:
        ConfigError: if C <= 1, where the formula has no meaning.

    """
    if not c > 1.0:
        raise ConfigError('C', f'spring index must be > 1, got {c}')
    return (4.0 * c * c - c - 1.0) / (4.0 * c * (c - 1.0))


def bending_stress(k_theta: float, theta_max: float, d_s: float, c: float) -> float:
    """Eq. (17): sigma = 32 K_i k_theta theta_smax / (pi d_s^3) [Pa]."""
    return 32.0 * stress_factor(c) * k_theta * theta_max / (math.pi * d_s ** 3)


def spring_length(n_a: float, d_s: float) -> float:
    """L_s = N_a d_s [m] (§3, close-wound body)."""
    return n_a * d_s


def spring_mass_paper(n_a: float, d_coil: float, d_s: float, density: float = 8050.0) -> float:
    """The paper's §5 spring mass, pi rho N_a D_s d_s^2 [kg], exactly as printed.

    A coil of N_a turns has a wire length pi D_s N_a and a section pi d_s^2 / 4, so its true
    mass is (pi^2 / 4) rho N_a D_s d_s^2 (:func:`spring_wire_mass`); the printed formula is 4/pi
    times that.
    """
    return math.pi * density * n_a * d_coil * d_s ** 2


def spring_wire_mass(n_a: float, d_coil: float, d_s: float, density: float = 8050.0) -> float:
    """Mass of the coiled wire, (pi^2 / 4) rho N_a D_s d_s^2 [kg]."""
    return 0.25 * math.pi ** 2 * density * n_a * d_coil * d_s ** 2


# --- Effective inertia, Eq. (32) -------------------------------------------------------------


@dataclass(frozen=True)
class InertiaInputs:
    """The component sizes that enter Eq. (32).

    Attributes:
        j_w: wheel inertia J_w [kg·m^2].
        j_d: differential carrier inertia J_D [kg·m^2].
        d_a1: fixed-ratio input gear diameter [m]; d_A2 = d_A1 / R_A.
        d_b1: variable-ratio input sheave diameter [m]; d_B2 = d_B1 R_B.
        d_s1: carrier storage-gear diameter [m]; d_s2 = d_s1 / R_s.
        width: gear and sheave width w_g [m] (25 mm in the paper).
        density: steel density rho [kg/m^3] (8050 in the paper).

    """

    j_w: float
    j_d: float
    d_a1: float
    d_b1: float
    d_s1: float
    width: float = 0.025
    density: float = 8050.0


def effective_inertia_paper(inp: InertiaInputs, ra: float, rb: float, rs: float) -> float:
    """Eq. (32) exactly as printed [kg·m^2].

    The printed equation divides each reflected term by the square of its speed ratio
    (d_A2^4 / R_A^2, 2 J_D / (R_A - R_B)^2, ...).  A part turning at n times the axle speed
    stores 1/2 J n^2 omega_w^2, so reflecting it to the axle multiplies by n^2 instead; see
    :func:`effective_inertia_kinetic`.  The printed form is kept for reproducing the paper.

    Raises:
        ConfigError: if R_B equals R_A, where the printed form is singular.

    """
    if ra == rb:
        raise ConfigError('rb', 'Eq. (32) is singular at R_B = R_A (idle)')
    d_a2 = inp.d_a1 / ra
    d_b2 = inp.d_b1 * rb
    d_s2 = inp.d_s1 / rs
    dr2 = (ra - rb) ** 2
    gears = (inp.d_a1 ** 4 + inp.d_b1 ** 4 + d_a2 ** 4 / ra ** 2 + d_b2 ** 4 / rb ** 2
             + 2.0 * d_s2 ** 4 / (rs ** 2 * dr2))
    return inp.j_w + 2.0 * inp.j_d / dr2 + math.pi / 32.0 * inp.density * inp.width * gears


#: How the variable pair's output sheave is sized (``rbla_design --inertia``):
#: ``printed``, d_B2 = d_B1 R_B as §5 prints it (reproduces Table 1, the default);
#: ``kinematic``, d_B2 = d_B1 / R_B, what a belt turning B2 at R_B times the axle needs.
INERTIA_MODELS = ('printed', 'kinematic')


def sheave_b2(d_b1: float, rb: float, model: str = 'printed') -> float:
    """The variable pair's output sheave diameter d_B2 at ratio ``rb`` [m]; see INERTIA_MODELS.

    A belt turns the output at d_B1 / d_B2 times the input, and B2 turns at R_B = theta_B /
    theta_w, so the kinematics ask for d_B2 = d_B1 / R_B, as for the fixed pair
    (d_A2 = d_A1 / R_A); §5 prints d_B2 = d_B1 R_B.

    Raises:
        ConfigError: for a model not in INERTIA_MODELS.

    """
    if model == 'printed':
        return d_b1 * rb
    if model == 'kinematic':
        return d_b1 / rb
    raise ConfigError('inertia', f'{model!r} is not one of {", ".join(INERTIA_MODELS)}')


def effective_inertia_kinetic(inp: InertiaInputs, ra: float, rb: float, rs: float,
                              model: str = 'printed') -> float:
    """Eq. (32)'s components reflected to the axle by kinetic energy [kg·m^2].

    Solid discs of diameter d and width w have J = pi rho w d^4 / 32; a part turning at n times
    the axle stores 1/2 J n^2 omega_w^2, so it adds J n^2.  Speeds relative to the axle: A1 and
    B1 turn with the axle, A2 at R_A, B2 at R_B, the carrier (with its gear s1) at
    (R_A - R_B) / 2 and the spring gear s2 at R_s (R_A - R_B) / 2.  The sizes: d_A2 = d_A1 / R_A,
    d_s2 = d_s1 / R_s, and d_B2 by ``model`` (:func:`sheave_b2`).
    """
    disc = math.pi / 32.0 * inp.density * inp.width
    d_a2 = inp.d_a1 / ra
    d_b2 = sheave_b2(inp.d_b1, rb, model)
    d_s2 = inp.d_s1 / rs
    carrier = 0.5 * (ra - rb)
    return (inp.j_w + inp.j_d * carrier ** 2
            + disc * (inp.d_a1 ** 4 + inp.d_b1 ** 4 + d_a2 ** 4 * ra ** 2 + d_b2 ** 4 * rb ** 2
                      + inp.d_s1 ** 4 * carrier ** 2 + d_s2 ** 4 * (rs * carrier) ** 2))
