"""The §5 design evaluation: a design's spring, mass and fuel economy on a drive cycle.

Pure core (numpy, the standard library, and numba through :mod:`rbla_ros.jit` where it is
installed).  ``evaluate`` steps the cycle exactly as §5 does:

* each interval's acceleration and distance by the finite differences (20) and (21);
* the mode from the same policy kernel, :func:`~rbla_ros.control.policy.decide_step`, that
  ``mode_controller``'s :class:`~rbla_ros.control.policy.ModePolicy` runs (here compiled,
  inside the step loop :func:`cycle_steps`), configured with the paper's rule
  (:func:`paper_policy`): RB while decelerating with the spring short of theta_smax, LA
  while accelerating with the spring not empty, else idle;
* RB by (22), or by (24) where the spring alone would brake harder than the trace (23);
  clamped at theta_smax;
* LA by (25), or by (27) where the spring alone would launch harder than the trace (26);
  clamped at 0; the velocity attributed to the spring by (28);
* idle: the spring holds, and so does the attributed velocity.

Then E (19), E_L (29), eta (30), and with the mass penalty eta_obj (31).

Where the printed paper is ambiguous the reading taken is written at the place it is taken:
(24) and (27) as the deflection at which the spring's own acceleration equals the trace's, and
the attributed velocity (28) in RB as unchanged, as §5 says of idle (``rb_attributed``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from rbla_ros import jit
from rbla_ros.control.policy import (
    BRAKE,
    decide_step,
    IDLE,
    LAUNCH,
    ModePolicy,
    MODES,
    PolicyConfig,
)
from rbla_ros.errors import ConfigError
from rbla_ros.model.cycle import DriveCycle, FloatArray
from rbla_ros.model.design import (
    bending_stress,
    effective_inertia_kinetic,
    InertiaInputs,
    sheave_b2,
    spring_index,
    spring_length,
    spring_mass_paper,
    spring_wire_mass,
    stress_factor,
    torsion_spring_stiffness,
)
from rbla_ros.model.sedan import SEDAN

#: Litres per 100 km times miles per US gallon (100 km / 3.785411784 L per gal / 1.609344 km).
L100KM_MPG = 235.2145833
#: Reynolds and Kandlikar: about 0.7 L/100 km more per 100 kg of vehicle mass (§5).
L100KM_PER_KG = 0.7 / 100.0


@dataclass(frozen=True)
class Variable:
    """One design variable as Table 1 lists it."""

    name: str
    unit: str
    low: float
    high: float
    table1: float
    scale: float = 1.0  # Table 1 unit -> SI


#: The eight variables of §5 with Table 1's bounds and its sedan design, in Table 1 units.
VARIABLES = (
    Variable('R_A', '-', 0.3, 5.0, SEDAN.ratio_a),
    Variable('R_BL', '-', 0.4, 3.0, SEDAN.ratio_b_launch),
    Variable('R_BB', '-', 0.2, 7.0, SEDAN.ratio_b_brake),
    Variable('R_s', '-', 0.3, 4.0, SEDAN.spring_ratio),
    Variable('theta_smax', 'rad', 15.0, 100.0, SEDAN.spring_angle_limit_rad),
    Variable('N_a', '-', 20.0, 200.0, SEDAN.active_coils),
    Variable('d_s', 'mm', 2.0, 20.0, SEDAN.wire_diameter_m * 1e3, 1e-3),
    Variable('D_s', 'mm', 8.0, 202.0, SEDAN.coil_diameter_m * 1e3, 1e-3),
)
NAMES = tuple(v.name for v in VARIABLES)


@dataclass(frozen=True)
class Design:
    """The eight design variables, in SI (d_s and D_s in m, theta_smax in rad)."""

    ra: float
    rb_l: float
    rb_b: float
    rs: float
    theta_smax: float
    n_a: float
    d_s: float
    d_coil: float

    @classmethod
    def from_table_units(cls, values: dict[str, float]) -> Design:
        """From a mapping of Table 1 names to Table 1 units (mm for d_s and D_s)."""
        return cls(*(float(values[v.name]) * v.scale for v in VARIABLES))

    def table_units(self) -> dict[str, float]:
        """Table 1 names to Table 1 units."""
        return {v.name: getattr(self, f.name) / v.scale
                for v, f in zip(VARIABLES, fields(self), strict=True)}


#: The design of Table 1 ("Sedan").
TABLE1 = Design.from_table_units({v.name: v.table1 for v in VARIABLES})


@dataclass(frozen=True)
class Material:
    """A spring material: Young's modulus, density and the stress limit of the constraint."""

    name: str
    modulus_pa: float
    density_kg_m3: float
    stress_limit_pa: float


#: ASTM A228 music wire above 3 mm: E = 28.5 Mpsi (Shigley Table 10-5); 8050 kg/m^3 and the
#: 1030 MPa endurance limit of §5.
A228 = Material('ASTM A228 steel', SEDAN.modulus_pa, SEDAN.steel_density_kg_m3,
                SEDAN.stress_limit_pa)
#: The carbon-nanotube spring of §5 (Hill et al.): E = 1100 GPa, 1.4 g/cm^3, sigma_max 32 GPa.
CNT = Material('carbon nanotube', 1100e9, 1400.0, 32e9)
MATERIALS = {'A228': A228, 'CNT': CNT}


@dataclass(frozen=True)
class Vehicle:
    """The sedan of §5 and the component sizes Table 1 does not give (config/sedan.yaml)."""

    mass_kg: float = SEDAN.mass_kg
    wheel_radius_m: float = SEDAN.wheel_radius_m
    eta0_mpg: float = SEDAN.eta0_mpg
    inertia: InertiaInputs = field(default_factory=lambda: InertiaInputs(
        j_w=SEDAN.wheel_inertia_kg_m2, j_d=SEDAN.carrier_inertia_kg_m2,
        d_a1=SEDAN.gear_a1_diameter_m, d_b1=SEDAN.gear_b1_diameter_m,
        d_s1=SEDAN.gear_s1_diameter_m, width=SEDAN.gear_width_m,
        density=SEDAN.steel_density_kg_m3))
    #: fuel-economy penalty per kg of RBLA [mpg/kg]; None: Reynolds and Kandlikar at eta0.
    epsilon_mpg_per_kg: float | None = None
    #: How the variable pair's output sheave is sized for J and the mass
    #: (:data:`~rbla_ros.model.design.INERTIA_MODELS`).
    inertia_model: str = 'printed'

    def inertia_at(self, design: Design, rb: float) -> float:
        """J of Eq. (32), parts reflected by kinetic energy, at variable ratio ``rb``."""
        return effective_inertia_kinetic(self.inertia, design.ra, rb, design.rs,
                                         self.inertia_model)

    @property
    def epsilon(self) -> float:
        """Eps of Eq. (31) [mpg/kg]: 0.7 L/100 km per 100 kg, converted at eta0.

        At eta0 the consumption is L0 = 235.215 / eta0 L/100 km; one kg more makes it
        L0 + 0.007, so eta falls by 235.215 (1/L0 - 1/(L0 + 0.007)).
        """
        if self.epsilon_mpg_per_kg is not None:
            return self.epsilon_mpg_per_kg
        l0 = L100KM_MPG / self.eta0_mpg
        return L100KM_MPG * (1.0 / l0 - 1.0 / (l0 + L100KM_PER_KG))


@dataclass(frozen=True)
class SpringSizing:
    """Eqs. (16)-(18) and the spring's size [SI]."""

    k_theta: float
    index: float
    k_i: float
    stress_pa: float
    mass_paper_kg: float
    mass_wire_kg: float
    length_m: float
    outer_diameter_m: float


def size_spring(design: Design, material: Material = A228) -> SpringSizing:
    """The torsion spring of ``design`` in ``material``.

    k_theta, C, K_i, sigma at theta_smax, the mass by the paper's formula and by the wire's
    volume, the length N_a d_s and the OD D_s + d_s.
    """
    k = torsion_spring_stiffness(design.d_s, design.d_coil, design.n_a, material.modulus_pa)
    c = spring_index(design.d_s, design.d_coil)
    rho = material.density_kg_m3
    return SpringSizing(
        k_theta=k, index=c, k_i=stress_factor(c),
        stress_pa=bending_stress(k, design.theta_smax, design.d_s, c),
        mass_paper_kg=spring_mass_paper(design.n_a, design.d_coil, design.d_s, rho),
        mass_wire_kg=spring_wire_mass(design.n_a, design.d_coil, design.d_s, rho),
        length_m=spring_length(design.n_a, design.d_s),
        outer_diameter_m=design.d_coil + design.d_s)


@dataclass(frozen=True)
class TubeSizing:
    """A hollow tube as a torsion spring (§5's CNT spring) [SI]."""

    length_m: float
    outer_diameter_m: float
    inner_diameter_m: float
    shear_modulus_pa: float
    k_theta: float
    max_angle_rad: float
    energy_j: float
    mass_kg: float


#: §5's optimal CNT spring: a hollow tube 1.49 m long, 0.019 m outside and 0.012 m inside.
CNT_TUBE = (1.49, 0.019, 0.012)


def size_tube(length_m: float, od_m: float, id_m: float, material: Material = CNT, *,
              poisson: float = 0.3) -> TubeSizing:
    """A hollow tube in torsion: k = G J_p / L with J_p = pi (OD^4 - ID^4) / 32.

    §5 gives the CNT's E but not its shear modulus, so G = E / (2 (1 + nu)) with
    ``poisson`` nu (an assumption, stated wherever the result is shown), and the largest
    shear stress, at the outer fibre, is taken as half the tensile limit (Tresca):
    tau = G theta OD / (2 L) <= sigma_max / 2, so theta_max = sigma_max L / (G OD).
    """
    g = material.modulus_pa / (2.0 * (1.0 + poisson))
    j_p = math.pi * (od_m ** 4 - id_m ** 4) / 32.0
    k = g * j_p / length_m
    theta = material.stress_limit_pa * length_m / (g * od_m)
    mass = material.density_kg_m3 * math.pi / 4.0 * (od_m ** 2 - id_m ** 2) * length_m
    return TubeSizing(length_m, od_m, id_m, g, k, theta, 0.5 * k * theta * theta, mass)


def gear_masses(design: Design, vehicle: Vehicle) -> dict[str, float]:
    """The six gears and sheaves as solid steel discs 25 mm wide (§5) [kg].

    A1, A2 = A1/R_A, B1, B2 by the vehicle's inertia model (B1 R_B as printed, B1 / R_B by the
    kinematics) at whichever of R_BB and R_BL makes it larger (the sheave must fit both), s1
    and s2 = s1/R_s.
    """
    inp = vehicle.inertia
    b2 = max(sheave_b2(inp.d_b1, rb, vehicle.inertia_model) for rb in (design.rb_b, design.rb_l))
    diameters = {'A1': inp.d_a1, 'A2': inp.d_a1 / design.ra, 'B1': inp.d_b1,
                 'B2': b2, 's1': inp.d_s1,
                 's2': inp.d_s1 / design.rs}
    return {k: inp.density * inp.width * math.pi * d * d / 4.0 for k, d in diameters.items()}


def paper_policy(theta_smax: float) -> ModePolicy:
    """The core policy with §5's rule: no margins, hysteresis, dwell or demand matching.

    RB for any deceleration while theta < theta_smax, LA for any acceleration while theta > 0,
    idle otherwise (and at rest: the policy's minimum braking speed is 0 here).
    """
    return ModePolicy(PolicyConfig(
        spring_angle_max_rad=theta_smax, spring_angle_empty_rad=0.0,
        refill_hysteresis_rad=0.0, empty_hysteresis_rad=0.0, demand_enter=1e-12,
        demand_exit=0.0, min_dwell_s=0.0, min_brake_speed_rad_s=0.0, stale_timeout_s=1e9))


@dataclass
class CycleResult:
    """What ``evaluate`` found; per-step arrays have one entry per sample of the cycle."""

    e_j: float  # (19)
    e_l_j: float  # (29)
    spring_released_j: float  # sum of 1/2 k (theta_i-1^2 - theta_i^2) over LA steps
    spring_absorbed_j: float
    spring_delivered_j: float  # released, capped each step at the KE the vehicle gains
    eta0_mpg: float
    eta_mpg: float  # (30)
    m_d_kg: float
    epsilon_mpg_per_kg: float
    eta_obj_mpg: float  # (31), as a fuel economy (the objective is its negative)
    m_build_kg: float  # m_d with the spring's true wire mass (the paper's formula is 4/pi more)
    theta: FloatArray
    mode_codes: npt.NDArray[np.int8]  # rbla_ros.control.policy.MODES by index
    x_c_dot: FloatArray
    spring: SpringSizing
    masses: dict[str, float]

    @property
    def gain(self) -> float:
        """Eta / eta0 - 1 of Eq. (30)."""
        return self.eta_mpg / self.eta0_mpg - 1.0

    @property
    def released_gain(self) -> float:
        """Eq. (30)'s gain with E_L the spring energy delivered to the car: delivered / E.

        Delivered is the released energy, capped in each step at the kinetic energy the
        vehicle gains; for Table 1's steel spring on the UDDS the two agree to 1e-8.
        """
        return self.spring_delivered_j / self.e_j if self.e_j > 0 else 0.0

    @property
    def eta_released_mpg(self) -> float:
        """The physical Eq. (31): E_L the spring energy delivered, m_d the true mass [mpg]."""
        return (self.eta0_mpg * (1.0 + self.released_gain)
                - self.epsilon_mpg_per_kg * self.m_build_kg)

    @property
    def releases(self) -> int:
        """Launch episodes: the spring's load cycles on one run of the cycle."""
        return int(self.launch_angles().size)

    def launch_angles(self) -> FloatArray:
        """The spring angle at the start of each launch episode [rad]: its load cycles."""
        codes = self.mode_codes
        starts = np.flatnonzero((codes[1:] == LAUNCH) & (codes[:-1] != LAUNCH)) + 1
        return self.theta[starts - 1]

    @property
    def mode(self) -> list[str]:
        """The mode of each step, by name."""
        return [MODES[c].value for c in self.mode_codes.tolist()]


def cycle_steps(cfg: Any, st: Any, t: Any, v: Any, r: float, gain_b: float, gain_l: float,
                acc_b: float, acc_l: float, theta_smax: float, m: float, k: float,
                zero_rb: bool, theta: Any, xc: Any,
                modes: Any) -> tuple[float, float, float, float, float]:
    """Steps (20)-(29) over the trace ``t``, ``v``, with the policy kernel for the mode.

    The mode comes from :func:`rbla_ros.control.policy.decide_step` (compiled with this loop,
    or not: ``jit.compiled(cycle_steps, decide_step=decide_step)``), with its ``cfg`` and
    state ``st``; ``theta``, ``xc`` and ``modes`` are filled in, one entry per sample.
    Written on plain numbers so that :mod:`rbla_ros.jit` can compile it.  Returns
    (E, E_L, released, absorbed, delivered); delivered is the released
    energy capped, step by step, at the kinetic energy the vehicle gains (a spring cannot do
    more work on the car than the trace takes; (27) can drop its angle further in one step).
    """
    e = 0.0
    delivered = 0.0
    e_l = 0.0
    released = 0.0
    absorbed = 0.0
    theta[0] = 0.0
    xc[0] = 0.0
    modes[0] = IDLE
    for i in range(1, len(t)):
        dt = t[i] - t[i - 1]
        a_r = (v[i] - v[i - 1]) / dt  # (20)
        dx = 0.5 * (v[i] + v[i - 1]) * dt  # (21)
        ke = 0.5 * m * (v[i] * v[i] - v[i - 1] * v[i - 1])  # the step's change of 1/2 m v^2
        th0 = theta[i - 1]
        x0 = xc[i - 1]
        now = int(round(t[i - 1] * 1e9))
        mode = decide_step(cfg, st, now, a_r, th0, v[i - 1] / r, True, now, True, False,
                           math.nan, math.nan, False)[0]
        th = th0
        x = x0
        if mode == BRAKE:
            th = th0 - gain_b * dx  # (22); R_A - R_BB < 0, so theta grows
            if abs(acc_b * th) > abs(a_r):  # (23): the spring alone brakes harder
                # (24), read as the deflection at which (23) equals the trace's deceleration
                # (printed: theta_i-1 + ..., which need not even exceed theta_i-1).
                th = max(th0, a_r / acc_b)
            th = min(th, theta_smax)
            if zero_rb:
                x = 0.0
            absorbed += 0.5 * k * (th * th - th0 * th0)
        elif mode == LAUNCH:
            th = th0 - gain_l * dx  # (25)
            if acc_l * th > a_r:  # (26): the spring alone launches harder
                th = min(th0, a_r / acc_l)  # (27), read as (24) is
            th = max(th, 0.0)
            x = (th0 - th) / (gain_l * dt)  # (28)
            step = 0.5 * k * (th0 * th0 - th * th)
            released += step
            delivered += min(step, max(0.0, ke))
        if v[i] > v[i - 1]:
            e += ke  # (19)
            e_l += 0.5 * m * (x * x - x0 * x0)  # (29)
        theta[i] = th
        xc[i] = x
        modes[i] = mode
    return e, e_l, released, absorbed, delivered


def evaluate(design: Design, cycle: DriveCycle, vehicle: Vehicle | None = None,
             material: Material = A228, *, policy: ModePolicy | None = None,
             rb_attributed: str = 'hold', k_theta: float | None = None) -> CycleResult:
    """Eqs. (19)-(31) for ``design`` on ``cycle`` (see the module docstring).

    ``rb_attributed``: what the velocity attributed to the spring (28) is in an RB step, which
    §5 does not say.  'hold' (the default) keeps it, as §5 says of idle; 'zero' sets it to 0
    (the spring is not driving).  (29) depends on it a great deal; ``rbla_design report`` shows
    both.  ``k_theta`` replaces the stiffness of Eq. (16) (a spring that is not a wire coil,
    or a hand-worked example).  ``policy`` (default :func:`paper_policy`) is stepped from its
    current state and left in its final one.
    """
    if rb_attributed not in ('hold', 'zero'):
        raise ConfigError('rb_attributed', f"{rb_attributed!r} is not 'hold' or 'zero'")
    vehicle = vehicle or Vehicle()
    spring = size_spring(design, material)
    k = float(spring.k_theta if k_theta is None else k_theta)
    m, r = vehicle.mass_kg, vehicle.wheel_radius_m
    policy = policy or paper_policy(design.theta_smax)
    # The spring's speed per unit of vehicle travel, R_s (R_A - R_B) / (2 r_w) [rad/m], and the
    # acceleration per rad of deflection, R_s (R_A - R_B) r_w k / (2 (J + m r_w^2)), by gear.
    gain_b = design.rs * (design.ra - design.rb_b) / (2.0 * r)
    gain_l = design.rs * (design.ra - design.rb_l) / (2.0 * r)
    j_b = vehicle.inertia_at(design, design.rb_b)
    j_l = vehicle.inertia_at(design, design.rb_l)
    acc_b = design.rs * (design.ra - design.rb_b) * r * k / (2.0 * (j_b + m * r * r))
    acc_l = design.rs * (design.ra - design.rb_l) * r * k / (2.0 * (j_l + m * r * r))
    n = cycle.t_s.size
    theta, xc = np.empty(n), np.empty(n)
    modes = np.empty(n, dtype=np.int8)
    cfg: Any
    st: Any
    if jit.enabled():
        cfg, st = np.asarray(policy.kernel), np.asarray(policy.state, dtype=np.int64)
        t, v = cycle.t_s, cycle.v_m_s
    else:  # interpreted: Python lists index faster than numpy arrays
        cfg, st, t, v = policy.kernel, policy.state, cycle.t_s.tolist(), cycle.v_m_s.tolist()
    steps = jit.compiled(cycle_steps, decide_step=decide_step)
    e, e_l, released, absorbed, delivered = (float(x) for x in steps(
        cfg, st, t, v, r, gain_b, gain_l, acc_b, acc_l, design.theta_smax, m, k,
        rb_attributed == 'zero', theta, xc, modes))
    policy.state = [int(x) for x in st]
    eta = vehicle.eta0_mpg * (1.0 + e_l / e) if e > 0 else vehicle.eta0_mpg  # (30)
    masses = gear_masses(design, vehicle) | {'spring': spring.mass_paper_kg}
    m_d = sum(masses.values())
    eps = vehicle.epsilon
    return CycleResult(e_j=e, e_l_j=e_l, spring_released_j=released,
                       spring_absorbed_j=absorbed, spring_delivered_j=delivered,
                       eta0_mpg=vehicle.eta0_mpg, eta_mpg=eta,
                       m_d_kg=m_d, epsilon_mpg_per_kg=eps, eta_obj_mpg=eta - eps * m_d,
                       m_build_kg=m_d - spring.mass_paper_kg + spring.mass_wire_kg,
                       theta=theta, mode_codes=modes, x_c_dot=xc, spring=spring,
                       masses=masses)
