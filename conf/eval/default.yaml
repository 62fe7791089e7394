# Closed-loop evaluation in the twin (paper section V): mirrors movgrasp.rollout.eval_config.EvalConfig.
# Trial seeds: seed_base + a stable integer of (task, condition, lane, object, trial),
# apart from the teaching seeds (0 upward) so no trial repeats a demonstration.
seed_base: 100000
# Which checkpoint of the run the stage loads from models/<method>-<model>-s<seed>/: best | last |
# validated (the validate stage's choice; dvc.yaml's evaluate stage loads it) | a saved epoch, epoch-<n>.
checkpoint: best
# Tasks to run, from `tasks` below (table1, disturbance, untaught-objects, rolling-ball, irregular, generalisation);
# a task with `models` runs only for the runs of those model kinds.
run_tasks: [table1, disturbance, untaught-objects, rolling-ball, irregular, generalisation]
# Object catalogue; its order fixes each object's index in the trial seed (append only).
objects: [red_cylinder, red_cylinder_large, red_ball, red_box, red_apple, blue_container, silver_can]
# Lanes demonstrated in teaching (paper: A, C, E); every other lane is untaught.
taught_lanes: [A, C, E]
# Worker processes (one torch thread each; 0 = run in this process).
workers: 2
# Trials per lock-step batch: one env each, one batched policy call per control step.
batch_size: 20
# Where the workers run: processes (a local pool) | ray (Ray actors of 1 CPU each; the same trials).
executor: processes
# executor=ray: local (a private Ray of `workers` CPUs) | auto | host:port (a running cluster).
ray_address: local
# Largest change of each command entry per 0.1 s step: j1..j4 [rad], gripper [m].
# 0.35 rad/step = 3.5 rad/s, under the XM430's 4.8 rad/s no-load speed; the gripper may
# open or close fully within one step.
max_step_change: [0.35, 0.35, 0.35, 0.35, 0.03]
# Record camera frames and write one success and one failure video per task (videos/),
# with their frames as npz (rollouts/) for the report's filmstrip.
record_images: true
video_format: gif     # gif | mp4 (mp4 needs the imageio-ffmpeg package)
video_fps: 10         # playback rate (10 = real time at the 10 Hz control rate)
# none | rerun: also write the videos' trials as Rerun recordings, recordings/<task>-*.rrd
# (frames, keypoints, joints, commands, object, belt, outcome; needs the rerun extra).
record: none
# Failure labels from the recorded state (movgrasp.rollout.labels.LabelConfig).
labels:
  reach_radius: 0.05      # m: fingertips this close to the object count as reaching it
  align_tolerance: 0.015  # m: along-belt offset at closing that is neither early nor late
  lift_height: 0.02       # m: object between the fingers and this high counts as held
  home_tolerance: 0.05    # rad: j1..j4 this close to the start posture count as "at home"
  home_wait_steps: 10     # steps at home, after leaving it, that count as returned-and-waiting
  leave_distance: 0.2     # rad: a joint this far from the start posture has left home
# Seeded range [s]: a disturbance happens this long before the object would reach the robot.
event_lead_s: [0.5, 1.0]
tasks:
  # Table I (section V-A): 8 belt conditions x 5 lanes; the paper ran 10 trials per cell.
  table1:
    conditions: [fixed-50, fixed-68, fixed-75, fixed-88, fixed-100, step-50-100, step-100-50, random]
    lanes: [A, B, C, D, E]
    objects: [red_cylinder]
    events: [none]
    trials: 20
    episode_steps: 140
  # Section V-C: pushed to another lane just before the robot, or taken off and put back
  # upstream (events alternate over trials); success = grasped before the longer episode ends.
  disturbance:
    conditions: [fixed-50]
    lanes: [A, B, C, D, E]
    objects: [red_cylinder]
    events: [lane_push, take_off_put_back]
    trials: 10
    episode_steps: 300
  # Section V-D: other objects at the untaught 88 rpm.
  untaught-objects:
    conditions: [fixed-88]
    lanes: [B, C]
    objects: [red_ball, red_box, red_apple, blue_container, silver_can, red_cylinder_large]
    events: [none]
    trials: 10
    episode_steps: 140
  # Section V-E: a ball rolled across the belt, bouncing off the far wall (paper: 5 of 6).
  rolling-ball:
    conditions: [fixed-50]
    lanes: [A]
    objects: [red_ball]
    events: [roll]
    trials: 20
    episode_steps: 140
  # Section V-F, first limitation: the apple's wobbling path.
  irregular:
    conditions: [fixed-50]
    lanes: [A, C, E]
    objects: [red_apple]
    events: [roll]
    trials: 10
    episode_steps: 140
  # Beyond the paper: success over continuous speed and position, past the taught 50-100 rpm
  # (within world.rpm_limits). 13 speeds x 9 positions evenly from lane A to lane E (in metres;
  # taught within 5 mm of A, C, E) x 2 trials = 234 episodes, for the lstm runs only (models) so the
  # repro stays affordable; the `ceiling` stage runs it with the ideal controller.
  generalisation:
    conditions: [fixed-30, fixed-40, fixed-50, fixed-60, fixed-70, fixed-80, fixed-90, fixed-100, fixed-110, fixed-120, fixed-130, fixed-140, fixed-150]
    lanes: {from: A, to: E, count: 9}
    objects: [red_cylinder]
    events: [none]
    trials: 2
    episode_steps: 140
    models: [lstm]
