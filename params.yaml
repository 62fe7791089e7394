seed: 0
method: proposed
model: lstm
runs:
  proposed-tdnn-s0:
    method: proposed
    model: tdnn
    seed: 0
  proposed-tdnn-s1:
    method: proposed
    model: tdnn
    seed: 1
  proposed-tdnn-s2:
    method: proposed
    model: tdnn
    seed: 2
  conventional-tdnn-s0:
    method: conventional
    model: tdnn
    seed: 0
  conventional-tdnn-s1:
    method: conventional
    model: tdnn
    seed: 1
  conventional-tdnn-s2:
    method: conventional
    model: tdnn
    seed: 2
  proposed-lstm-s0:
    method: proposed
    model: lstm
    seed: 0
  conventional-lstm-s0:
    method: conventional
    model: lstm
    seed: 0
  proposed-ffn-s0:
    method: proposed
    model: ffn
    seed: 0
ensembles:
  proposed-tdnn:
  - proposed-tdnn-s0
  - proposed-tdnn-s1
  - proposed-tdnn-s2
  conventional-tdnn:
  - conventional-tdnn-s0
  - conventional-tdnn-s1
  - conventional-tdnn-s2
ensemble: null
paths:
  raw: data/raw
  datasets: data/datasets
  models: models
  results: results
  ensembles: results/ensembles
  reports: reports
world:
  roller_radius_m: 0.02
  control_dt_s: 0.1
  physics_dt_s: 0.002
  substeps_per_update: 5
  episode_steps: 140
  image_height: 64
  image_width: 128
  camera: overhead
  lanes:
    A: 0.12
    B: 0.145
    C: 0.17
    D: 0.195
    E: 0.22
  object_start_x_m: -0.3
  reach_x_m: 0.0
  start_jitter_m: 0.004
  release_jitter_s: 0.1
  default_object: red_cylinder
  default_lane: C
  default_condition: fixed-50
  success_height_m: 0.03
  success_window_s: 1.0
  tipped_angle_deg: 45.0
  step_before_arrival_s:
  - 0.5
  - 1.5
  random_segment_s:
  - 1.0
  - 3.0
  rpm_range:
  - 50.0
  - 100.0
  rpm_limits:
  - 20.0
  - 160.0
  push_speed_m_s: 0.12
  push_force_n: 2.0
  carry_speed_m_s: 0.4
  carry_height_m: 0.1
  roll_speed_m_s: 0.6
operator:
  careful:
    name: careful
    reaction_delay_s: 0.2
    reaction_jitter_s: 0.03
    perception_noise_m: 0.001
    velocity_window_s: 0.5
    prediction_gain: 1.0
    reach_lead_s: 1.4
    reach_time_s: 0.9
    speed_cv: 0.08
    hover_height_m: 0.05
    meet_x_m: -0.03
    blend_distance_m: 0.06
    hand_time_constant_s: 0.08
    descend_tol_m: 0.012
    descend_step_m: 0.025
    close_tol_m: 0.01
    close_tol_z_m: 0.012
    descend_blend: 0.6
    grasp_timing_sd_s: 0.02
    posture_noise_m: 0.0015
    home_noise_rad: 0.01
    close_steps: 4
    lift_height_m: 0.08
    lift_inward_m: 0.05
    lift_steps: 6
    return_time_s: 1.6
    give_up_x_m: 0.14
    speed_error_gain: 0.0
    reference_rpm: 50.0
    gripper_open: 0.017
    gripper_close: -0.01
    min_grasp_z_m: 0.017
    control_dt_s: 0.1
  manual:
    name: manual
    reaction_delay_s: 0.25
    reaction_jitter_s: 0.05
    perception_noise_m: 0.0015
    velocity_window_s: 0.5
    prediction_gain: 0.85
    reach_lead_s: 2.0
    reach_time_s: 0.9
    speed_cv: 0.15
    hover_height_m: 0.05
    meet_x_m: -0.03
    blend_distance_m: 0.06
    hand_time_constant_s: 0.08
    descend_tol_m: 0.012
    descend_step_m: 0.025
    close_tol_m: 0.012
    close_tol_z_m: 0.015
    descend_blend: 0.6
    grasp_timing_sd_s: 0.03
    posture_noise_m: 0.003
    home_noise_rad: 0.02
    close_steps: 4
    lift_height_m: 0.08
    lift_inward_m: 0.05
    lift_steps: 6
    return_time_s: 1.6
    give_up_x_m: 0.14
    speed_error_gain: 1.0
    reference_rpm: 50.0
    gripper_open: 0.017
    gripper_close: -0.01
    min_grasp_z_m: 0.017
    control_dt_s: 0.1
teach:
  slow_dir: data/raw/slow
  manual_dir: data/raw/manual
  object: red_cylinder
  slow_lanes:
  - A
  - C
  - E
  slow_rpm: 50.0
  manual_lanes:
  - A
  - C
  - E
  manual_rpms:
  - 50.0
  - 75.0
  - 100.0
  manual_delays:
  - 0
  - 10
  - 20
  manual_limit: null
  max_retries: 60
  seed: 0
  source: sim
  dart_noise_rad: 0.0
augment:
  proposed:
    source: slow
    speed_ratios:
    - 1.0
    - 1.5
    - 2.0
    delay_steps:
    - 0
    - 10
    - 20
    speed_changes:
    - - 1.0
      - 2.0
    change_leads_s:
    - 0.5
    - 1.0
    - 1.5
  conventional:
    source: manual
    speed_ratios:
    - 1.0
    delay_steps:
    - 0
  test:
    source: slow
    speed_ratios:
    - 1.25
    - 1.75
    delay_steps:
    - 5
    - 15
  length: 140
  crop_delayed_tail: true
  joint_timing: after_previous_command
  fps: 10.0
  input_dir: data/raw
  output_dir: data/datasets
  figure: reports/figures/augmentation.png
  figure_joint: 1
models:
  lstm:
    kind: lstm
    encoder:
      kind: keypoint
      channels:
      - 8
      - 16
      - 16
      strides:
      - 2
      - 2
      - 1
      kernel_size: 3
      negative_slope: 0.01
      num_keypoints: 1
      temperature: 0.05
      feature_dim: 10
      colour: opponent
    hidden_dim: 50
    mlp_dims:
    - 100
    negative_slope: 0.01
    joint_dim: 5
    image_height: 64
    image_width: 128
    image_channels: 3
    predict_image: false
    image_scale: 4
    gripper:
      mode: hysteresis
      close_above: 0.7
      open_below: 0.3
    feature_velocity: 0.0
    action_space: tool
    memory_steps: 0
    frames: 2
    chunk: 1
    chunk_decay: 0.0
  gru:
    kind: gru
    encoder:
      kind: keypoint
      channels:
      - 8
      - 16
      - 16
      strides:
      - 2
      - 2
      - 1
      kernel_size: 3
      negative_slope: 0.01
      num_keypoints: 1
      temperature: 0.05
      feature_dim: 10
      colour: opponent
    hidden_dim: 50
    mlp_dims:
    - 100
    negative_slope: 0.01
    joint_dim: 5
    image_height: 64
    image_width: 128
    image_channels: 3
    predict_image: false
    image_scale: 4
    gripper:
      mode: hysteresis
      close_above: 0.7
      open_below: 0.3
    feature_velocity: 0.0
    action_space: tool
    memory_steps: 0
    frames: 2
    chunk: 1
    chunk_decay: 0.0
  ffn:
    kind: ffn
    encoder:
      kind: keypoint
      channels:
      - 8
      - 16
      - 16
      strides:
      - 2
      - 2
      - 1
      kernel_size: 3
      negative_slope: 0.01
      num_keypoints: 1
      temperature: 0.05
      feature_dim: 10
      colour: opponent
    hidden_dim: 50
    mlp_dims:
    - 100
    negative_slope: 0.01
    joint_dim: 5
    image_height: 64
    image_width: 128
    image_channels: 3
    predict_image: false
    image_scale: 4
    gripper:
      mode: hysteresis
      close_above: 0.7
      open_below: 0.3
    feature_velocity: 0.0
    action_space: tool
    memory_steps: 0
    frames: 2
    chunk: 1
    chunk_decay: 0.0
  tdnn:
    kind: tdnn
    encoder:
      kind: keypoint
      channels:
      - 8
      - 16
      - 16
      strides:
      - 2
      - 2
      - 1
      kernel_size: 3
      negative_slope: 0.01
      num_keypoints: 1
      temperature: 0.05
      feature_dim: 10
      colour: opponent
    hidden_dim: 50
    mlp_dims:
    - 100
    negative_slope: 0.01
    joint_dim: 5
    image_height: 64
    image_width: 128
    image_channels: 3
    predict_image: false
    image_scale: 4
    gripper:
      mode: hysteresis
      close_above: 0.7
      open_below: 0.3
    feature_velocity: 0.0
    action_space: tool
    memory_steps: 0
    frames: 10
    chunk: 5
    chunk_decay: 0.0
train:
  max_epochs: 1000
  lr: 0.001
  weight_decay: 0.0
  batch_size: 0
  gradient_clip_val: 0.0
  joint_noise_std: 0.3
  image_noise_std: 0.02
  image_noise_bank: 256
  input_mixing: 0.5
  input_mixing_mode: blend
  joint_input: measured
  norm_low: 0.0
  norm_high: 1.0
  joint_loss_weight: 1.0
  image_loss_weight: 0.1
  key_step_weight: 0.0
  key_step_quantile: 0.9
  closing_weight: 0.0
  closing_window:
  - 8
  - 2
  object_keypoint_weight: 1.0
  speed_change_loss: after_change
  speed_change_skip_steps: 2
  speed_change_carry: false
  val_dataset: test
  num_workers: 0
  num_threads: 1
  pretrain:
    steps: 300
    batch_size: 64
    lr: 0.001
    shift_px: 4
    motion_weight: 20.0
    motion_threshold: 0.1
    freeze: false
  resume: true
  checkpoint_every_n_epochs: 10
  snapshot_every_n_epochs: 100
  per_method:
    conventional:
      batch_size: 3
      max_epochs: 111
      snapshot_every_n_epochs: 10
trainer:
  accelerator: cpu
  devices: 1
  strategy: auto
  num_nodes: 1
  precision: 32-true
  deterministic: true
  check_val_every_n_epoch: 1
  log_every_n_steps: 1
  enable_progress_bar: false
eval:
  seed_base: 100000
  checkpoint: best
  run_tasks:
  - table1
  - disturbance
  - untaught-objects
  - rolling-ball
  - irregular
  - generalisation
  objects:
  - red_cylinder
  - red_cylinder_large
  - red_ball
  - red_box
  - red_apple
  - blue_container
  - silver_can
  taught_lanes:
  - A
  - C
  - E
  workers: 2
  batch_size: 20
  executor: processes
  ray_address: local
  max_step_change:
  - 0.35
  - 0.35
  - 0.35
  - 0.35
  - 0.03
  record_images: true
  video_format: gif
  video_fps: 10
  record: none
  labels:
    reach_radius: 0.05
    align_tolerance: 0.015
    lift_height: 0.02
    home_tolerance: 0.05
    home_wait_steps: 10
    leave_distance: 0.2
  event_lead_s:
  - 0.5
  - 1.0
  tasks:
    table1:
      conditions:
      - fixed-50
      - fixed-68
      - fixed-75
      - fixed-88
      - fixed-100
      - step-50-100
      - step-100-50
      - random
      lanes:
      - A
      - B
      - C
      - D
      - E
      objects:
      - red_cylinder
      events:
      - none
      trials: 20
      episode_steps: 140
    disturbance:
      conditions:
      - fixed-50
      lanes:
      - A
      - B
      - C
      - D
      - E
      objects:
      - red_cylinder
      events:
      - lane_push
      - take_off_put_back
      trials: 10
      episode_steps: 300
    untaught-objects:
      conditions:
      - fixed-88
      lanes:
      - B
      - C
      objects:
      - red_ball
      - red_box
      - red_apple
      - blue_container
      - silver_can
      - red_cylinder_large
      events:
      - none
      trials: 10
      episode_steps: 140
    rolling-ball:
      conditions:
      - fixed-50
      lanes:
      - A
      objects:
      - red_ball
      events:
      - roll
      trials: 20
      episode_steps: 140
    irregular:
      conditions:
      - fixed-50
      lanes:
      - A
      - C
      - E
      objects:
      - red_apple
      events:
      - roll
      trials: 10
      episode_steps: 140
    generalisation:
      conditions:
      - fixed-30
      - fixed-40
      - fixed-50
      - fixed-60
      - fixed-70
      - fixed-80
      - fixed-90
      - fixed-100
      - fixed-110
      - fixed-120
      - fixed-130
      - fixed-140
      - fixed-150
      lanes:
        from: A
        to: E
        count: 9
      objects:
      - red_cylinder
      events:
      - none
      trials: 2
      episode_steps: 140
      models:
      - tdnn
replay:
  datasets:
  - proposed
  - conventional
  seed_base: 300000
  limit: null
ceiling:
  tasks:
  - generalisation
validation:
  seed_base: 200000
  trials: 2
  from_fraction: 0.6
  chunk_decays:
  - -0.25
  - -0.5
report:
  results_dir: null
  models_dir: null
  raw_dir: null
  out_dir: null
  sweep_dir: null
  taught_lanes:
  - A
  - C
  - E
  lanes:
  - A
  - B
  - C
  - D
  - E
  fps: 10.0
  comparison_margin: 0.05
  design_file: conf/design/project.yaml
  tables:
    conditions:
    - fixed-50
    - fixed-68
    - fixed-75
    - fixed-88
    - fixed-100
    - step-50-100
    - step-100-50
    - random
    primary_model: tdnn
    confidence: 0.95
    table1_task: table1
    robustness_tasks:
    - disturbance
    - untaught-objects
    - rolling-ball
    - irregular
  pca:
    enabled: true
    source: slow
    speed_ratios:
    - 1.0
    - 1.5
    - 2.0
    delay_steps: 0
    lanes:
    - A
    - C
    - E
    base_rpm: 50.0
    length: 140
    crop_delayed_tail: true
    n_components: 3
    include_padding: false
    checkpoint_names:
    - validated.ckpt
    - best.ckpt
    - last.ckpt
    recurrent_kinds:
    - lstm
    - gru
    feedforward_kinds:
    - ffn
    - tdnn
  probe:
    cv: grouped
    folds: 3
    classifier: logistic
    C: 1.0
    max_iter: 50
    seed: 0
    max_silhouette_points: 5000
  generalisation:
    task: generalisation
    threshold: 0.5
  figures:
    dpi: 150
    marker_every: 10
    filmstrip_frames: 8
    filmstrip_condition: fixed-100
    fps: 10.0
robot:
  backend: sim
  period_s: 0.1
  dry_run: false
