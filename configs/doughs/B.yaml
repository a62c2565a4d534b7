# Dough B: 50 g of Play-Doh kneaded with 3 g of water (paper Sec. V-C, Table I).
name: B
water_g: 3
mass_kg: 0.05
density_kg_m3: 1400.0       # student measurements of Play-Doh: 1250-1530 kg/m^3
material:                   # simulator only; sources in docs/simulator.md
  design_stiffness_n_per_mm: 0.85   # what palpation reads: Table I's value (configs/paper.yaml), fixed
  yield_strain: 0.0422223
  contact_factor: 2.0
  palpation_factor: 0.933645
  static_fraction: 0.654668
  flow_index: 0.405873
  rate_ref: 0.1
  table_friction: 0.5
  table_friction_factor: 0.906581
