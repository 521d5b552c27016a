"""The §5 sedan with the Table 1 RBLA: its one definition.

The plant's and controller's parameter defaults (:mod:`rbla_ros.params.specs`), the design
tools (:mod:`rbla_ros.evaluation.epa`, ``rbla_design``) and the reproduction report take their
numbers from here, and ``test/core/test_config.py`` checks ``config/sedan.yaml`` and
``config/table1.yaml`` against it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SedanDefinition:
    """The car, Table 1's "Sedan" design, its spring material and the estimated running gear.

    Table 1 values are in SI here (d_s and D_s in m).  The running-gear sizes are estimates:
    Table 1 gives none.
    """

    # The car (§4, §5).
    mass_kg: float = 1150.0
    wheel_radius_m: float = 0.31          # a 62 cm wheel diameter
    eta0_mpg: float = 27.4                # the baseline city fuel economy of §5
    # Table 1, "Sedan".
    ratio_a: float = 2.23                 # R_A
    ratio_b_launch: float = 2.04          # R_BL
    ratio_b_brake: float = 3.35           # R_BB
    spring_ratio: float = 0.34            # R_s
    spring_angle_limit_rad: float = 18.8  # theta_smax
    active_coils: float = 53.0            # N_a
    wire_diameter_m: float = 0.0174       # d_s, 17.4 mm
    coil_diameter_m: float = 0.202        # D_s, 202 mm
    # The spring material: ASTM A228 music wire, d > 3 mm: E = 28.5 Mpsi (Shigley Table 10-5),
    # and the 1030 MPa endurance limit and 8050 kg/m^3 of §5.
    modulus_pa: float = 196.5e9
    stress_limit_pa: float = 1030e6
    steel_density_kg_m3: float = 8050.0
    # The running gear (estimates, except the gear width of §5).
    wheel_inertia_kg_m2: float = 3.6      # four wheels of 0.9 kg·m^2
    carrier_inertia_kg_m2: float = 0.05
    gear_a1_diameter_m: float = 0.1
    gear_b1_diameter_m: float = 0.1
    gear_s1_diameter_m: float = 0.1
    gear_width_m: float = 0.025

    @property
    def sprocket_ratios(self) -> list[float]:
        """R_B by gear: 0 = R_BL (launch), 1 = R_A (idle), 2 = R_BB (brake)."""
        return [self.ratio_b_launch, self.ratio_a, self.ratio_b_brake]


#: The sedan of §5.
SEDAN = SedanDefinition()
