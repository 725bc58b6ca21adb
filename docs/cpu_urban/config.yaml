command: python -m uavjax.reproduce --scene urban --out /work/cpu_study/study_urban
study:
  scenes:
  - urban
  seeds: 1
  budget: 1.0
  episodes: 1500
  groups: 2000
  trials: 100
  out: /work/cpu_study/study_urban
  labels: []
  config: null
  overrides: []
  collect: {}
  classifier: {}
  label: {}
  collect_from: both
  stop_after: null
  num_envs: null
config_file: null
runs:
  urban/s0/train_ddpg_sensors:
    train:
      num_envs: 64
      total_episodes: 1500
      seed: 0
      updates_per_iter: 16
      warmup_steps: 5000
      buffer_capacity: 200000
      chunk_iters: 50
      checkpoint_every: 10
      ma_alpha: 0.05
      eval_trials: 100
      eval_seed: 12345
      select_every: 10
      select_seed: 54321
      max_env_steps: 0
      devices: all
    agent:
      algo: ddpg
      actor_lr: 0.001
      critic_lr: 0.0001
      gamma: 0.98
      tau: 0.02
      batch_size: 256
      policy_delay: 1
      target_noise: 0.0
      target_noise_clip: 0.5
      explore_noise: 0.25
      num_critics: 1
      actor_hidden:
      - 256
      - 256
      - 256
      - 256
      critic_hidden:
      - 256
      - 256
      - 256
      - 128
      max_grad_norm: null
    env:
      obs: sensors
      max_steps: 600
      arrival_radius: 10.0
      uav_radius: 0.5
      random_scene: false
      obs_target_height: false
      scene:
        name: urban
        arena_half: 600.0
        ceiling: 120.0
        start:
        - 0.0
        - 0.0
        - 10.0
        start_clear_radius: 30.0
        target_distance:
        - 150.0
        - 550.0
        target_height:
        - 5.0
        - 40.0
        target_clearance: 2.0
        grid:
          block_pitch: 80.0
          street_width: 20.0
          lots_per_side: 2
          fill_probability: 0.9
          footprint:
          - 0.6
          - 0.95
          low_fraction: 0.25
          low_height:
          - 8.0
          - 18.0
          tall_height:
          - 18.0
          - 90.0
        cluster:
          count: 0
          radius: 150.0
          size:
          - 6.0
          - 20.0
          height:
          - 4.0
          - 15.0
        trees:
          count: 120
          radius:
          - 1.0
          - 2.5
          height:
          - 6.0
          - 12.0
          inner_radius: 0.0
          on_streets: true
          clearings: 0
          clearing_radius:
          - 25.0
          - 60.0
      sensors:
        range: 30.0
        depth_width: 48
        depth_height: 48
        depth_fov_deg: 90.0
        depth_max: 20.0
        range_noise_std: 0.0
        dropout_prob: 0.0
        max_boxes: 16
        max_cylinders: 16
        broad_phase: true
      dynamics:
        model: point_mass
        control_dt: 0.5
        physics_dt: 0.05
        quad_physics_dt: 0.005
        accel_max: 1.0
        v_max_horizontal: 10.0
        v_max_vertical: 3.0
        mass: 1.0
        gravity: 9.81
        velocity_gain: 10.0
        geom_radius: 0.1
        heading_min_speed: 0.1
        quad_arm_length: 0.17
        quad_inertia:
        - 0.0049
        - 0.0049
        - 0.0088
        quad_thrust_to_weight: 2.5
        quad_yaw_moment_coef: 0.016
        quad_velocity_gain: 4.0
        quad_max_tilt_deg: 35.0
        quad_accel_max_vertical: 5.0
        quad_attitude_gain: 200.0
        quad_rate_gain: 24.0
        quad_yaw_gain: 9.0
        quad_yaw_rate_gain: 6.0
        quad_yaw_error_max: 0.5
      rewards:
        kind: paper
        arrival: 8.0
        collision: -12.0
        out_of_range: -12.0
        yaw_threshold_deg: 15.0
        yaw_coef: 0.4
        wander_coef: 0.02
        wander_lambda: 100.0
        height_beta1: 10.0
        height_beta2: 20.0
        height_alpha1: 0.1
        height_alpha2: 0.2
        sec_xi1_deg: 10.0
        sec_xi2_deg: 30.0
        sec_mu1: 0.05
        sec_mu2: 0.15
        progress_scale: 10.0
        progress_gamma: 1.0
      avoidance:
        source: none
        beta_sec: 25.0
        sec_distance: 30.0
        sec_reached_radius: 5.0
        leave_range: 30.0
        latch: true
        history: 5
        threshold: 0.5
        expert_lookahead: 40.0
        expert_climb: 5.0
    scene: urban
    avoidance: none
    encoder:
      features: 40
      conv1_channels: 16
      conv1_kernel: 3
      conv2_channels: 32
      conv2_stride: 4
      pool: 2
      hidden: 256
      normalize: true
      path: ''
      cache_dir: ~/.cache/uavjax/encoders
      end_to_end: false
      pretrain:
        rasters: 12000
        epochs: 8
        batch_size: 64
        learning_rate: 0.001
        holdout: 0.1
        num_envs: 64
        record_every: 2
        goal_fraction: 0.5
        action_noise: 0.3
        redraw_prob: 0.1
        seed: 0
  urban/s0/train_ddpg_depth:
    train:
      num_envs: 64
      total_episodes: 1500
      seed: 0
      updates_per_iter: 16
      warmup_steps: 5000
      buffer_capacity: 200000
      chunk_iters: 50
      checkpoint_every: 10
      ma_alpha: 0.05
      eval_trials: 100
      eval_seed: 12345
      select_every: 10
      select_seed: 54321
      max_env_steps: 0
      devices: all
    agent:
      algo: ddpg
      actor_lr: 0.001
      critic_lr: 0.0001
      gamma: 0.98
      tau: 0.02
      batch_size: 256
      policy_delay: 1
      target_noise: 0.0
      target_noise_clip: 0.5
      explore_noise: 0.25
      num_critics: 1
      actor_hidden:
      - 256
      - 256
      - 256
      - 256
      critic_hidden:
      - 256
      - 256
      - 256
      - 128
      max_grad_norm: null
    env:
      obs: depth
      max_steps: 600
      arrival_radius: 10.0
      uav_radius: 0.5
      random_scene: false
      obs_target_height: false
      scene:
        name: urban
        arena_half: 600.0
        ceiling: 120.0
        start:
        - 0.0
        - 0.0
        - 10.0
        start_clear_radius: 30.0
        target_distance:
        - 150.0
        - 550.0
        target_height:
        - 5.0
        - 40.0
        target_clearance: 2.0
        grid:
          block_pitch: 80.0
          street_width: 20.0
          lots_per_side: 2
          fill_probability: 0.9
          footprint:
          - 0.6
          - 0.95
          low_fraction: 0.25
          low_height:
          - 8.0
          - 18.0
          tall_height:
          - 18.0
          - 90.0
        cluster:
          count: 0
          radius: 150.0
          size:
          - 6.0
          - 20.0
          height:
          - 4.0
          - 15.0
        trees:
          count: 120
          radius:
          - 1.0
          - 2.5
          height:
          - 6.0
          - 12.0
          inner_radius: 0.0
          on_streets: true
          clearings: 0
          clearing_radius:
          - 25.0
          - 60.0
      sensors:
        range: 30.0
        depth_width: 48
        depth_height: 48
        depth_fov_deg: 90.0
        depth_max: 20.0
        range_noise_std: 0.0
        dropout_prob: 0.0
        max_boxes: 16
        max_cylinders: 16
        broad_phase: true
      dynamics:
        model: point_mass
        control_dt: 0.5
        physics_dt: 0.05
        quad_physics_dt: 0.005
        accel_max: 1.0
        v_max_horizontal: 10.0
        v_max_vertical: 3.0
        mass: 1.0
        gravity: 9.81
        velocity_gain: 10.0
        geom_radius: 0.1
        heading_min_speed: 0.1
        quad_arm_length: 0.17
        quad_inertia:
        - 0.0049
        - 0.0049
        - 0.0088
        quad_thrust_to_weight: 2.5
        quad_yaw_moment_coef: 0.016
        quad_velocity_gain: 4.0
        quad_max_tilt_deg: 35.0
        quad_accel_max_vertical: 5.0
        quad_attitude_gain: 200.0
        quad_rate_gain: 24.0
        quad_yaw_gain: 9.0
        quad_yaw_rate_gain: 6.0
        quad_yaw_error_max: 0.5
      rewards:
        kind: paper
        arrival: 8.0
        collision: -12.0
        out_of_range: -12.0
        yaw_threshold_deg: 15.0
        yaw_coef: 0.4
        wander_coef: 0.02
        wander_lambda: 100.0
        height_beta1: 10.0
        height_beta2: 20.0
        height_alpha1: 0.1
        height_alpha2: 0.2
        sec_xi1_deg: 10.0
        sec_xi2_deg: 30.0
        sec_mu1: 0.05
        sec_mu2: 0.15
        progress_scale: 10.0
        progress_gamma: 1.0
      avoidance:
        source: none
        beta_sec: 25.0
        sec_distance: 30.0
        sec_reached_radius: 5.0
        leave_range: 30.0
        latch: true
        history: 5
        threshold: 0.5
        expert_lookahead: 40.0
        expert_climb: 5.0
    scene: urban
    avoidance: none
    encoder:
      features: 40
      conv1_channels: 16
      conv1_kernel: 3
      conv2_channels: 32
      conv2_stride: 4
      pool: 2
      hidden: 256
      normalize: true
      path: /work/cpu_study/study_urban/stages/urban/s0/train_ddpg_depth/run/encoder
      cache_dir: ~/.cache/uavjax/encoders
      end_to_end: false
      pretrain:
        rasters: 12000
        epochs: 8
        batch_size: 64
        learning_rate: 0.001
        holdout: 0.1
        num_envs: 64
        record_every: 2
        goal_fraction: 0.5
        action_noise: 0.3
        redraw_prob: 0.1
        seed: 0
  urban/s0/train_td3_depth:
    train:
      num_envs: 64
      total_episodes: 1500
      seed: 0
      updates_per_iter: 16
      warmup_steps: 5000
      buffer_capacity: 200000
      chunk_iters: 50
      checkpoint_every: 10
      ma_alpha: 0.05
      eval_trials: 100
      eval_seed: 12345
      select_every: 10
      select_seed: 54321
      max_env_steps: 0
      devices: all
    agent:
      algo: td3
      actor_lr: 0.001
      critic_lr: 0.0001
      gamma: 0.98
      tau: 0.02
      batch_size: 256
      policy_delay: 2
      target_noise: 0.2
      target_noise_clip: 0.5
      explore_noise: 0.25
      num_critics: 2
      actor_hidden:
      - 256
      - 256
      - 256
      - 256
      critic_hidden:
      - 256
      - 256
      - 256
      - 128
      max_grad_norm: null
    env:
      obs: depth
      max_steps: 600
      arrival_radius: 10.0
      uav_radius: 0.5
      random_scene: false
      obs_target_height: false
      scene:
        name: urban
        arena_half: 600.0
        ceiling: 120.0
        start:
        - 0.0
        - 0.0
        - 10.0
        start_clear_radius: 30.0
        target_distance:
        - 150.0
        - 550.0
        target_height:
        - 5.0
        - 40.0
        target_clearance: 2.0
        grid:
          block_pitch: 80.0
          street_width: 20.0
          lots_per_side: 2
          fill_probability: 0.9
          footprint:
          - 0.6
          - 0.95
          low_fraction: 0.25
          low_height:
          - 8.0
          - 18.0
          tall_height:
          - 18.0
          - 90.0
        cluster:
          count: 0
          radius: 150.0
          size:
          - 6.0
          - 20.0
          height:
          - 4.0
          - 15.0
        trees:
          count: 120
          radius:
          - 1.0
          - 2.5
          height:
          - 6.0
          - 12.0
          inner_radius: 0.0
          on_streets: true
          clearings: 0
          clearing_radius:
          - 25.0
          - 60.0
      sensors:
        range: 30.0
        depth_width: 48
        depth_height: 48
        depth_fov_deg: 90.0
        depth_max: 20.0
        range_noise_std: 0.0
        dropout_prob: 0.0
        max_boxes: 16
        max_cylinders: 16
        broad_phase: true
      dynamics:
        model: point_mass
        control_dt: 0.5
        physics_dt: 0.05
        quad_physics_dt: 0.005
        accel_max: 1.0
        v_max_horizontal: 10.0
        v_max_vertical: 3.0
        mass: 1.0
        gravity: 9.81
        velocity_gain: 10.0
        geom_radius: 0.1
        heading_min_speed: 0.1
        quad_arm_length: 0.17
        quad_inertia:
        - 0.0049
        - 0.0049
        - 0.0088
        quad_thrust_to_weight: 2.5
        quad_yaw_moment_coef: 0.016
        quad_velocity_gain: 4.0
        quad_max_tilt_deg: 35.0
        quad_accel_max_vertical: 5.0
        quad_attitude_gain: 200.0
        quad_rate_gain: 24.0
        quad_yaw_gain: 9.0
        quad_yaw_rate_gain: 6.0
        quad_yaw_error_max: 0.5
      rewards:
        kind: paper
        arrival: 8.0
        collision: -12.0
        out_of_range: -12.0
        yaw_threshold_deg: 15.0
        yaw_coef: 0.4
        wander_coef: 0.02
        wander_lambda: 100.0
        height_beta1: 10.0
        height_beta2: 20.0
        height_alpha1: 0.1
        height_alpha2: 0.2
        sec_xi1_deg: 10.0
        sec_xi2_deg: 30.0
        sec_mu1: 0.05
        sec_mu2: 0.15
        progress_scale: 10.0
        progress_gamma: 1.0
      avoidance:
        source: none
        beta_sec: 25.0
        sec_distance: 30.0
        sec_reached_radius: 5.0
        leave_range: 30.0
        latch: true
        history: 5
        threshold: 0.5
        expert_lookahead: 40.0
        expert_climb: 5.0
    scene: urban
    avoidance: none
    encoder:
      features: 40
      conv1_channels: 16
      conv1_kernel: 3
      conv2_channels: 32
      conv2_stride: 4
      pool: 2
      hidden: 256
      normalize: true
      path: /work/cpu_study/study_urban/stages/urban/s0/train_td3_depth/run/encoder
      cache_dir: ~/.cache/uavjax/encoders
      end_to_end: false
      pretrain:
        rasters: 12000
        epochs: 8
        batch_size: 64
        learning_rate: 0.001
        holdout: 0.1
        num_envs: 64
        record_every: 2
        goal_fraction: 0.5
        action_noise: 0.3
        redraw_prob: 0.1
        seed: 0
  urban/s0/train_ddpg_h_depth:
    train:
      num_envs: 64
      total_episodes: 1500
      seed: 0
      updates_per_iter: 16
      warmup_steps: 5000
      buffer_capacity: 200000
      chunk_iters: 50
      checkpoint_every: 10
      ma_alpha: 0.05
      eval_trials: 100
      eval_seed: 12345
      select_every: 10
      select_seed: 54321
      max_env_steps: 0
      devices: all
    agent:
      algo: ddpg
      actor_lr: 0.001
      critic_lr: 0.0001
      gamma: 0.98
      tau: 0.02
      batch_size: 256
      policy_delay: 1
      target_noise: 0.0
      target_noise_clip: 0.5
      explore_noise: 0.25
      num_critics: 1
      actor_hidden:
      - 256
      - 256
      - 256
      - 256
      critic_hidden:
      - 256
      - 256
      - 256
      - 128
      max_grad_norm: null
    env:
      obs: depth
      max_steps: 600
      arrival_radius: 10.0
      uav_radius: 0.5
      random_scene: false
      obs_target_height: false
      scene:
        name: urban
        arena_half: 600.0
        ceiling: 120.0
        start:
        - 0.0
        - 0.0
        - 10.0
        start_clear_radius: 30.0
        target_distance:
        - 150.0
        - 550.0
        target_height:
        - 5.0
        - 40.0
        target_clearance: 2.0
        grid:
          block_pitch: 80.0
          street_width: 20.0
          lots_per_side: 2
          fill_probability: 0.9
          footprint:
          - 0.6
          - 0.95
          low_fraction: 0.25
          low_height:
          - 8.0
          - 18.0
          tall_height:
          - 18.0
          - 90.0
        cluster:
          count: 0
          radius: 150.0
          size:
          - 6.0
          - 20.0
          height:
          - 4.0
          - 15.0
        trees:
          count: 120
          radius:
          - 1.0
          - 2.5
          height:
          - 6.0
          - 12.0
          inner_radius: 0.0
          on_streets: true
          clearings: 0
          clearing_radius:
          - 25.0
          - 60.0
      sensors:
        range: 30.0
        depth_width: 48
        depth_height: 48
        depth_fov_deg: 90.0
        depth_max: 20.0
        range_noise_std: 0.0
        dropout_prob: 0.0
        max_boxes: 16
        max_cylinders: 16
        broad_phase: true
      dynamics:
        model: point_mass
        control_dt: 0.5
        physics_dt: 0.05
        quad_physics_dt: 0.005
        accel_max: 1.0
        v_max_horizontal: 10.0
        v_max_vertical: 3.0
        mass: 1.0
        gravity: 9.81
        velocity_gain: 10.0
        geom_radius: 0.1
        heading_min_speed: 0.1
        quad_arm_length: 0.17
        quad_inertia:
        - 0.0049
        - 0.0049
        - 0.0088
        quad_thrust_to_weight: 2.5
        quad_yaw_moment_coef: 0.016
        quad_velocity_gain: 4.0
        quad_max_tilt_deg: 35.0
        quad_accel_max_vertical: 5.0
        quad_attitude_gain: 200.0
        quad_rate_gain: 24.0
        quad_yaw_gain: 9.0
        quad_yaw_rate_gain: 6.0
        quad_yaw_error_max: 0.5
      rewards:
        kind: paper
        arrival: 8.0
        collision: -12.0
        out_of_range: -12.0
        yaw_threshold_deg: 15.0
        yaw_coef: 0.4
        wander_coef: 0.02
        wander_lambda: 100.0
        height_beta1: 10.0
        height_beta2: 20.0
        height_alpha1: 0.1
        height_alpha2: 0.2
        sec_xi1_deg: 10.0
        sec_xi2_deg: 30.0
        sec_mu1: 0.05
        sec_mu2: 0.15
        progress_scale: 10.0
        progress_gamma: 1.0
      avoidance:
        source: classifier
        beta_sec: 25.0
        sec_distance: 30.0
        sec_reached_radius: 5.0
        leave_range: 30.0
        latch: true
        history: 5
        threshold: 0.5
        expert_lookahead: 40.0
        expert_climb: 5.0
    scene: urban
    avoidance: classifier:/work/cpu_study/study_urban/stages/urban/s0/classifier/classifier
    encoder:
      features: 40
      conv1_channels: 16
      conv1_kernel: 3
      conv2_channels: 32
      conv2_stride: 4
      pool: 2
      hidden: 256
      normalize: true
      path: /work/cpu_study/study_urban/stages/urban/s0/train_ddpg_h_depth/run/encoder
      cache_dir: ~/.cache/uavjax/encoders
      end_to_end: false
      pretrain:
        rasters: 12000
        epochs: 8
        batch_size: 64
        learning_rate: 0.001
        holdout: 0.1
        num_envs: 64
        record_every: 2
        goal_fraction: 0.5
        action_noise: 0.3
        redraw_prob: 0.1
        seed: 0
  urban/s0/train_td3_h_depth:
    train:
      num_envs: 64
      total_episodes: 1500
      seed: 0
      updates_per_iter: 16
      warmup_steps: 5000
      buffer_capacity: 200000
      chunk_iters: 50
      checkpoint_every: 10
      ma_alpha: 0.05
      eval_trials: 100
      eval_seed: 12345
      select_every: 10
      select_seed: 54321
      max_env_steps: 0
      devices: all
    agent:
      algo: td3
      actor_lr: 0.001
      critic_lr: 0.0001
      gamma: 0.98
      tau: 0.02
      batch_size: 256
      policy_delay: 2
      target_noise: 0.2
      target_noise_clip: 0.5
      explore_noise: 0.25
      num_critics: 2
      actor_hidden:
      - 256
      - 256
      - 256
      - 256
      critic_hidden:
      - 256
      - 256
      - 256
      - 128
      max_grad_norm: null
    env:
      obs: depth
      max_steps: 600
      arrival_radius: 10.0
      uav_radius: 0.5
      random_scene: false
      obs_target_height: false
      scene:
        name: urban
        arena_half: 600.0
        ceiling: 120.0
        start:
        - 0.0
        - 0.0
        - 10.0
        start_clear_radius: 30.0
        target_distance:
        - 150.0
        - 550.0
        target_height:
        - 5.0
        - 40.0
        target_clearance: 2.0
        grid:
          block_pitch: 80.0
          street_width: 20.0
          lots_per_side: 2
          fill_probability: 0.9
          footprint:
          - 0.6
          - 0.95
          low_fraction: 0.25
          low_height:
          - 8.0
          - 18.0
          tall_height:
          - 18.0
          - 90.0
        cluster:
          count: 0
          radius: 150.0
          size:
          - 6.0
          - 20.0
          height:
          - 4.0
          - 15.0
        trees:
          count: 120
          radius:
          - 1.0
          - 2.5
          height:
          - 6.0
          - 12.0
          inner_radius: 0.0
          on_streets: true
          clearings: 0
          clearing_radius:
          - 25.0
          - 60.0
      sensors:
        range: 30.0
        depth_width: 48
        depth_height: 48
        depth_fov_deg: 90.0
        depth_max: 20.0
        range_noise_std: 0.0
        dropout_prob: 0.0
        max_boxes: 16
        max_cylinders: 16
        broad_phase: true
      dynamics:
        model: point_mass
        control_dt: 0.5
        physics_dt: 0.05
        quad_physics_dt: 0.005
        accel_max: 1.0
        v_max_horizontal: 10.0
        v_max_vertical: 3.0
        mass: 1.0
        gravity: 9.81
        velocity_gain: 10.0
        geom_radius: 0.1
        heading_min_speed: 0.1
        quad_arm_length: 0.17
        quad_inertia:
        - 0.0049
        - 0.0049
        - 0.0088
        quad_thrust_to_weight: 2.5
        quad_yaw_moment_coef: 0.016
        quad_velocity_gain: 4.0
        quad_max_tilt_deg: 35.0
        quad_accel_max_vertical: 5.0
        quad_attitude_gain: 200.0
        quad_rate_gain: 24.0
        quad_yaw_gain: 9.0
        quad_yaw_rate_gain: 6.0
        quad_yaw_error_max: 0.5
      rewards:
        kind: paper
        arrival: 8.0
        collision: -12.0
        out_of_range: -12.0
        yaw_threshold_deg: 15.0
        yaw_coef: 0.4
        wander_coef: 0.02
        wander_lambda: 100.0
        height_beta1: 10.0
        height_beta2: 20.0
        height_alpha1: 0.1
        height_alpha2: 0.2
        sec_xi1_deg: 10.0
        sec_xi2_deg: 30.0
        sec_mu1: 0.05
        sec_mu2: 0.15
        progress_scale: 10.0
        progress_gamma: 1.0
      avoidance:
        source: classifier
        beta_sec: 25.0
        sec_distance: 30.0
        sec_reached_radius: 5.0
        leave_range: 30.0
        latch: true
        history: 5
        threshold: 0.5
        expert_lookahead: 40.0
        expert_climb: 5.0
    scene: urban
    avoidance: classifier:/work/cpu_study/study_urban/stages/urban/s0/classifier/classifier
    encoder:
      features: 40
      conv1_channels: 16
      conv1_kernel: 3
      conv2_channels: 32
      conv2_stride: 4
      pool: 2
      hidden: 256
      normalize: true
      path: /work/cpu_study/study_urban/stages/urban/s0/train_td3_h_depth/run/encoder
      cache_dir: ~/.cache/uavjax/encoders
      end_to_end: false
      pretrain:
        rasters: 12000
        epochs: 8
        batch_size: 64
        learning_rate: 0.001
        holdout: 0.1
        num_envs: 64
        record_every: 2
        goal_fraction: 0.5
        action_noise: 0.3
        redraw_prob: 0.1
        seed: 0
