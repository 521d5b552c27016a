# The paper's Table 1 sedan design (Table 1 units: d_s and D_s in mm), for rbla_design:
#   rbla_design cycle config/table1.yaml
design:
  R_A: 2.23
  R_BL: 2.04
  R_BB: 3.35
  R_s: 0.34
  theta_smax: 18.8      # rad
  N_a: 53
  d_s: 17.4             # mm
  D_s: 202              # mm
material: A228          # A228 (ASTM A228 music wire) or CNT
vehicle:
  mass_kg: 1150.0
  wheel_radius_m: 0.31
  eta0_mpg: 27.4
