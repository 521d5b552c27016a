# rbla_design sweep config/sweeps/vehicle_classes.yaml
# The RBLA sized for three vehicle classes (a compact, the paper's 1150 kg sedan, a large
# SUV), on the city and the highway cycle, in the paper's steel and its carbon-nanotube
# material, with Table 1's bounds and with the spring held to a compact envelope:
# 3 x 2 x 2 x 2 = 24 optimizations, physical objective, the builder's constraints.
mode: optimize
measure: released
grid:
  mass_kg: [900, 1150, 2000]
  cycle: [udds, hwfet]
  material: [A228, CNT]
  bounds:
    table1: {}
    compact: {D_s: [8, 120], N_a: [20, 80]}
optimizer: {maxiter: 100, popsize: 15, seed: 1}
