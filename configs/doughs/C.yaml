# Dough C: 50 g of Play-Doh kneaded with 1 g of water (paper Sec. V-C, Table I).
name: C
water_g: 1
mass_kg: 0.05
density_kg_m3: 1400.0       # student measurements of Play-Doh: 1250-1530 kg/m^3
material:                   # simulator only; sources in docs/simulator.md
  design_stiffness_n_per_mm: 1.23   # what palpation reads: Table I's value (configs/paper.yaml), fixed
  yield_strain: 0.0383292
  contact_factor: 2.0
  palpation_factor: 0.922133
  static_fraction: 0.556342
  flow_index: 0.487455
  rate_ref: 0.1
  table_friction: 0.5
  table_friction_factor: 0.933528
