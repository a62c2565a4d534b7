dough:
  name: A
  water_g: 5.0
  mass_kg: 0.05
  density_kg_m3: 1400.0
  material: {design_stiffness_n_per_mm: 0.49, yield_strain: 0.0461153, contact_factor: 2.0,
    palpation_factor: 0.945157, static_fraction: 0.752995, flow_index: 0.324292, rate_ref: 0.1,
    table_friction: 0.5, table_friction_factor: 0.879635}
bounds: {ell_max: 0.08, delta_min: 0.005, tip_clearance: 0.005}
workspace:
  table_z: 0.0
  center: [0.45, 0.0]
  size: [0.3048, 0.3048]
  z_clearance: 0.15
backend:
  kind: sim
  band: {stiffness_n_per_m: 258.6, rest_length: 0.03, width: 0.02, friction: 1.2,
    edge_radius: 0.005}
  numerics: {n_slices: 96, n_angles: 96, max_rotation_per_substep_deg: 7.5, heightmap_resolution: 0.0007,
    balance_tol: 1.0e-09, balance_steps: 100, plastic_min: 1.0e-07, flat_tol: 0.0003,
    min_squeeze: 0.02, radius_cap: 10.0, wall_slope: 1000.0, min_span: 0.001, max_cut_share: 0.5,
    min_radius: 2.0e-05, remesh_ratio: 1.6, settle_step_deg: 3.0}
  variation: {flow_stress_log_std: 0.05, placement_std: 0.001, yaw_std_deg: 2.0, initial_shape_std: 0.03,
    initial_offset: 0.02}
  camera:
    width: 640
    height: 480
    fx: 474.3
    fy: 471.0
    cx: 319.5
    cy: 239.5
    position: [0.45, -0.15, 0.55]
    look_at: [0.45, 0.0, 0.0]
    depth_scale: 0.000125
    min_range: 0.2
    max_range: 1.5
    noise_std: 0.0004
    invalid_fraction: 0.005
    edge_invalid_slope: 5.0
  press_speed: 0.01
  roll_speed: 0.03
  indenter_radius: 0.015
  force_sensor_noise: 0.02
seed: 0
protocol:
  initialisations: 4
  rolls_per_init: 150
  restart: {max_length: 0.3048, progress: null}
frames: {every: 1, crop: true, margin_px: 24}
