# The conveyor-grasp twin (movgrasp.world.WorldConfig). Derivations: src/movgrasp/world/README.md
roller_radius_m: 0.020        # drive-roller radius; belt speed = rpm * 2*pi/60 * r (50-100 rpm = 0.105-0.209 m/s)
control_dt_s: 0.1             # one env step = one 10 Hz control period (paper: 10 Hz)
physics_dt_s: 0.002           # MuJoCo timestep; grasps hold without slip at <= 2 ms
substeps_per_update: 5        # physics steps between belt-speed / event updates (10 ms)
episode_steps: 140            # 14 s per episode, the paper's demonstration length
image_height: 64              # must equal the scene camera's frame (paper: 64x128)
image_width: 128
camera: overhead              # training camera in assets/scene.xml
lanes:                        # across-belt position (m from the joint-1 axis); A nearest the robot
  A: 0.12
  B: 0.145
  C: 0.17
  D: 0.195
  E: 0.22
object_start_x_m: -0.30       # where the object is put on the belt (upstream, left edge of the image)
reach_x_m: 0.0                # the object "reaches the robot" when it crosses x = 0 (joint-1 axis)
start_jitter_m: 0.004         # per-trial uniform start-position jitter per axis (hand placement)
release_jitter_s: 0.1         # per-trial release-time jitter, uniform in [0, this]
default_object: red_cylinder  # the taught object
default_lane: C
default_condition: fixed-50
success_height_m: 0.03        # success: held >= 3 cm above its resting height ...
success_window_s: 1.0         # ... and between the fingers for the last 1 s of the episode
tipped_angle_deg: 45.0        # an upright object tilted more than this (and not held) is tipped
step_before_arrival_s: [0.5, 1.5]  # step changes happen a seeded time in this range before arrival
random_segment_s: [1.0, 3.0]  # random profile: seeded segment durations
rpm_range: [50.0, 100.0]      # the paper's conveyor speed range (random profiles draw from it)
rpm_limits: [20.0, 160.0]     # the twin's extrapolation range: speeds evaluation may ask of the belt (contains rpm_range)
push_speed_m_s: 0.12          # lane-change push: speed cap of the reaching tool (keeps a can upright)
push_force_n: 2.0             # lane-change push: force limit, applied at the object's base
carry_speed_m_s: 0.4          # take-off event: speed of the hand carrying the object
carry_height_m: 0.10          # take-off event: lift above the belt
roll_speed_m_s: 0.6           # rolling-ball event: across-belt launch speed (rolling resistance slows it ~0.7 m/s^2)
