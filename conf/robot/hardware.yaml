# Real OpenManipulator-X (five Dynamixel XM430-W350), a leader arm and a camera over the
# belt. Select with `robot=hardware`; mirrors movgrasp.robot.hardware.HardwareConfig.
backend: hardware       # sim | hardware
period_s: 0.1           # control period in s (10 Hz, paper); also the servos' profile time
dry_run: false          # true: read servos and camera, never write to a servo (torque untouched)

follower:               # movgrasp.robot.dynamixel.follower.FollowerConfig (+ bus.BusConfig)
  port: /dev/ttyUSB0    # U2D2 of the follower; prefer a /dev/serial/by-id/... path
  baudrate: 1000000     # must match every servo's Baud Rate register (3 = 1 Mbps)
  ids: [11, 12, 13, 14, 15]   # joint1, joint2, joint3, joint4, gripper (ROBOTIS OM-X defaults)
  model_number: 1020    # XM430-W350; every servo is pinged and checked at connect
  retries: 1            # extra attempts of a failed per-step sync read before stopping
  calibration: calibration/follower.json   # written by python -m movgrasp.robot.dynamixel.calibrate
  operating_modes: [3, 3, 3, 3, 5]   # 3 position (arm), 5 current-based position (gripper)
  goal_current_ma: 300.0             # gripper squeeze current (current-based position)
  profile_acceleration_ms: 20        # ramp at each end of the one-period move (<= period/2)
  max_step: [0.25, 0.25, 0.25, 0.25, 0.01]   # largest command change per step (rad x4, m)
  range_tolerance: [0.2, 0.2, 0.2, 0.2, 0.01]   # allowed distance outside the limits at connect
  write_servo_limits: true           # also store limits in Min/Max Position Limit (EEPROM)

leader:                 # movgrasp.robot.dynamixel.leader.LeaderConfig; torque off, read only
  port: /dev/ttyUSB1
  baudrate: 1000000
  ids: [1, 2, 3, 4, 5]
  model_number: 1020
  retries: 1
  calibration: calibration/leader.json

camera:                 # movgrasp.robot.camera.CameraConfig
  source: 0             # device index, /dev/videoN, video file or stream URL
  crop: null            # [top, left, height, width] in source pixels; null = centred 1:2 window
  height: 64            # training image size (paper: 64 x 128 RGB)
  width: 128
  timeout_s: 2.0        # no frame for this long -> HardwareError
  warmup_frames: 5      # dropped after opening while auto exposure settles
  background: null      # newest-frame reader thread; null = on for live sources, off for files
  loop_file: false      # a video file restarts at its end

env:                    # movgrasp.robot.hardware_env.HardwareEnvConfig (evaluate robot=hardware)
  max_steps: 140        # 14 s trials, as the twin (the evaluate stage uses each task's episode_steps)
  watchdog_s: 0.1       # an action later than this after its observation is not sent: hold
  home: [0.0, -1.05, 0.35, 0.70, 0.017]   # twin's home keyframe (ROBOTIS init, gripper open)
  home_tolerance: 0.03  # reset waits until every joint is this close to home
  home_timeout_s: 10.0

calibrate:              # movgrasp.robot.dynamixel.calibration.CalibrateConfig
  directions: [1, 1, 1, 1]    # +1 where servo ticks grow with the twin's joint angle
  gripper_closed_m: -0.010    # finger travel at the closed end (twin's gripper range)
  gripper_open_m: 0.0175      # finger travel at the open end
  limit_margin_rad: 0.05      # the sweep's extremes are shrunk by this much
  min_sweep_rad: 0.2          # a joint swept less than this is reported
  sample_period_s: 0.02

record:                 # movgrasp.robot.hardware.RecordConfig (teach.source=hardware)
  # The teach stage takes the sets, folders, lanes, belt conditions and object from teach
  # (out_dir, lanes, condition(s), object, file_pattern, start_index: record_episodes only).
  out_dir: data/raw/hardware
  episode_steps: 140    # 14 s at 10 Hz; augment needs all sources of one length
  watchdog_s: 0.1
  lanes: [A, C, E]      # one episode per entry (the taught lanes)
  condition: fixed-50   # the belt condition the operator runs (slowest speed, paper)
  conditions: []        # one condition per lanes entry; empty = condition for all
  object: red_cylinder
  operator: leader-follower
  sync_tolerance: 0.05  # follower brought within this of the leader before recording
  sync_timeout_s: 10.0
  file_pattern: "hardware_{index:03d}_lane{lane}.npz"
  start_index: 0
