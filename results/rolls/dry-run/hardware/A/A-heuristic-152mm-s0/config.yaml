dough:
  name: A
  water_g: 5.0
  stiffness_n_per_mm: 0.49
  mass_kg: 0.05
  density_kg_m3: 1400.0
  material:
    yield_strain: 0.03
    contact_factor: 2.0
    palpation_factor: 0.645
    static_fraction: 0.3
    flow_index: 0.3
    rate_ref: 0.1
    table_friction: 0.5
    table_friction_factor: 0.7
bounds:
  ell_max: 0.08
  delta_min: 0.005
  tip_clearance: 0.005
workspace:
  table_z: 0.0
  center:
  - 0.45
  - 0.0
  size:
  - 0.3048
  - 0.3048
  z_clearance: 0.15
backend:
  kind: hardware
  arm:
    host: 192.168.1.10
    connect_timeout: 3.0
    rtde_frequency: 125.0
    tcp:
    - 0.0
    - 0.0
    - 0.19
    - 0.0
    - 0.0
    - 0.0
    payload_kg: 1.0
    payload_cog:
    - 0.0
    - 0.0
    - 0.06
    tool_orientation:
    - 3.14159265
    - 0.0
    - 0.0
    approach_speed: 0.1
    approach_acceleration: 0.5
    press_speed: 0.01
    press_acceleration: 0.2
    roll_speed: 0.03
    roll_acceleration: 0.3
    stop_deceleration: 2.0
    safe_height: 0.04
    park:
    - 0.45
    - -0.28
    - 0.35
    move_timeout_margin: 3.0
    position_tolerance: 0.002
    settle_time: 0.3
    axis_min_aspect: 1.3
  gripper:
    host: 192.168.1.10
    port: 63352
    timeout: 1.0
    activation_timeout: 10.0
    move_timeout: 4.0
    speed: 64
    force: 50
    position_tolerance: 3
    activate: true
    table:
    - - 0.015
      - 228
    - - 0.03
      - 186
    - - 0.045
      - 143
    - - 0.06
      - 98
    - - 0.07
      - 66
    - - 0.08
      - 33
  camera:
    serial: null
    width: 640
    height: 480
    fps: 30
    frame_timeout: 2.0
    warmup_frames: 30
    frames_per_observation: 5
    filters:
      threshold_min: 0.2
      threshold_max: 1.2
      spatial: true
      temporal: true
      hole_filling: false
    world_from_camera:
    - - 1.0
      - 0.0
      - 0.0
      - 0.45
    - - 0.0
      - -0.964764
      - 0.263117
      - -0.15
    - - 0.0
      - -0.263117
      - -0.964764
      - 0.55
    - - 0.0
      - 0.0
      - 0.0
      - 1.0
    record: null
    playback: null
  force:
    host: 192.168.1.1
    rdt_port: 49152
    http_port: 80
    timeout: 0.5
    samples: 50
    counts_per_force: null
    counts_per_torque: null
    axis: z
    sign: -1
    max_force: 30.0
    indenter_top:
    - 0.3
    - 0.2
    - 0.05
  envelope:
    x:
    - 0.25
    - 0.65
    y:
    - -0.32
    - 0.25
    z:
    - 0.0
    - 0.4
    table_tolerance: 0.004
  camera_calibration:
    spots: 6
    tolerance: 0.003
  operator:
    reset: prompt
  dry_run: true
  dry_run_sim:
    kind: sim
    band:
      stiffness_n_per_m: 232.5
      rest_length: 0.03
      width: 0.02
      friction: 1.2
      edge_radius: 0.005
    numerics:
      n_slices: 96
      n_angles: 48
      max_rotation_per_substep_deg: 30.0
      heightmap_resolution: 0.0007
    variation:
      flow_stress_log_std: 0.05
      placement_std: 0.001
      yaw_std_deg: 2.0
      initial_shape_std: 0.03
      initial_offset: 0.02
    camera:
      width: 640
      height: 480
      fx: 474.3
      fy: 471.0
      cx: 319.5
      cy: 239.5
      position:
      - 0.45
      - -0.15
      - 0.55
      look_at:
      - 0.45
      - 0.0
      - 0.0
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
roll:
  planner:
    kind: heuristic
    ell_fraction: 0.8
    goal_height_fraction: 0.5
  epsilon: 0.005
  horizon: 10
  refit_every: 10
  gamma: 0.9
  max_steps: 150
  on_policy_weight: 10.0
  refit: true
  stop_on_overshoot: true
goal_length_m: 0.15239999999999998
model: none
seed: 0
