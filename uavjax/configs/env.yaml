# Every environment constant with its default (SPEC §2–§6). A scene preset
# (configs/urban.yaml, …) is merged over this file, then --config, then overrides.
obs: sensors              # sensors (20 values) | depth (49 with the encoder)
max_steps: 600            # time-out (truncation, not terminal)
arrival_radius: 10.0      # arrival within this distance of the target (m)
uav_radius: 0.5           # the UAV is a sphere of this radius for collisions (m)
random_scene: false       # true: a fresh scene (from the same preset) every episode
obs_target_height: false # beyond the paper: append Δz / ceiling to ζ (21 values)
obs_bearing_reading: false # beyond the paper: append the range along the target's bearing
num_uavs: 1               # UAVs per world (--uavs); above 1 uavjax.multi flies them together
multi:                    # several UAVs per world (uavjax.multi, uavjax.fleet)
  task: random            # random (the single-UAV draws) | swap (a circle to antipodes)
  separation: 5.0         # starts, and targets, at least this far apart (m)
  start_radius: 20.0      # random task: starts in this disc around the scene's start (m)
  swap_radius: 100.0      # swap task: circle radius (m)
  swap_altitude: 10.0     # swap task: altitude of starts and targets (m)
  swap_jitter: 15.0       # swap task: a blocked point moves up to this far to be clear (m)
  neighbours: 0           # observe the K nearest UAVs' relative position and velocity
  neighbour_range: 60.0   # ... within this distance (m)
  mutual_sensing: true    # the other UAVs are spheres to range sensors and depth camera
  mutual_collision: true  # UAV-UAV swept-sphere collisions
sensors:
  range: 30.0             # range sensors read at most this (m)
  depth_width: 48
  depth_height: 48
  depth_fov_deg: 90.0     # horizontal field of view of the pinhole depth camera
  depth_max: 20.0         # depth clipped here and scaled to [0, 1]
  range_noise_std: 0.0    # Gaussian noise on range readings (m)
  dropout_prob: 0.0       # chance a reading drops out (reads max range)
  depth_noise_k: 0.0      # stereo depth noise std k·d² (1/m) (docs/quadrotor.md)
  depth_invalid_prob: 0.0 # chance a depth pixel is invalid ...
  depth_invalid_value: max  # ... and then reads max (1) | zero (0)
  max_boxes: 16           # broad phase: nearest obstacles kept per position
  max_cylinders: 16
  depth_tile: 0           # depth: tile side (pixels) with per-tile obstacle lists; 0 off
  depth_tile_capacity: 8  # depth tiles: boxes and cylinders kept per tile (each)
dynamics:
  model: point_mass       # point_mass | quadrotor
  action: velocity_increment  # velocity_increment (paper) | velocity_setpoint | ctbr (quadrotor)
  control_dt: 0.5         # control period (s)
  physics_dt: 0.05        # point-mass MJX sub-step (s)
  quad_physics_dt: 0.05   # quadrotor MJX and attitude-loop sub-step (s); 0.005 = fine
  # Quadrotor rotors and drag (docs/quadrotor.md gives the sources):
  quad_motor_time_constant: 0.0125  # rotor thrust lag (s): PX4 SITL timeConstantUp
  quad_drag: [0.17, 0.17, 0.0]      # linear drag x, y, z (N s/m): RotorS rotor drag at hover
  accel_max: 1.0          # commanded-velocity change per step per unit action (m/s)
  v_max_horizontal: 10.0  # (m/s)
  v_max_vertical: 3.0     # (m/s)
  mass: 1.0               # (kg)
  velocity_gain: 10.0     # point-mass velocity servo gain kv / m (1/s)
rewards:
  kind: paper             # paper (eq. 3–9 exactly) | progress (adds potential shaping)
  arrival: 8.0            # σ
  collision: -12.0        # η
  out_of_range: -12.0     # η
  yaw_threshold_deg: 15.0 # ψ
  yaw_coef: 0.4           # ξ
  wander_coef: 0.02       # δ
  wander_lambda: 100.0    # λ (m)
  height_beta1: 10.0      # β₁ (m)
  height_beta2: 20.0      # β₂ (m)
  height_alpha1: 0.1      # α₁
  height_alpha2: 0.2      # α₂
  sec_xi1_deg: 10.0       # ξ₁ of r_sec (the paper gives no numbers)
  sec_xi2_deg: 30.0       # ξ₂
  sec_mu1: 0.05           # μ₁
  sec_mu2: 0.15           # μ₂
  progress_scale: 10.0    # Φ = −distance / scale (kind: progress)
  progress_gamma: 1.0     # γ_s of the shaping term: 1 = distance gained (see uavjax.rewards)
  sec_kind: paper         # r_sec: paper (μ₂ / μ₁ a step) | progress (distance gained, issue 24)
  sec_progress_scale: 30.0  # sec_kind progress: metres gained per unit reward (m)
  sec_yaw_factor: 0.0     # share of the yaw penalty kept in the avoidance state (0: paper)
avoidance:
  source: none            # none | expert | classifier (set by --avoidance)
  beta_sec: 25.0          # free-sensor threshold β (urban 25 m, rural/forest 10 m)
  sec_distance: 30.0      # secondary target this far along the chosen sensor (m)
  sec_reached_radius: 5.0 # a new secondary target once within this (m)
  leave_range: 30.0       # f returns to 0 when no horizontal reading is below this
  latch: true             # false: f is each step's verdict, held by no leave rule
  leave: latch            # latch (no obstacle within leave_range) | clear_path (issue 24)
  clear_lookahead: 25.0   # clear_path: the way to the target clear this far (m; ≤ range)
  clear_steps: 3          # ... on this many consecutive steps (hysteresis)
  max_steps: 0            # the avoidance state lasts at most this many steps; 0 no limit
  history: 5              # feature vectors the classifier sees
  threshold: 0.5          # P(avoidance) threshold
  expert_lookahead: 25.0  # expert rule: blocked within this distance ahead (m; ≤ sensor range)
  expert_climb: 5.0       # ... and still blocked this much higher (m)
  bearing_reading: true   # classifier inputs end with the range along the target's bearing
