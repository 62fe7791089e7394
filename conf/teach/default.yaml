# The teach stage (movgrasp.teleop.record.TeachConfig): raw teaching logs (paper Sec. IV-B).
slow_dir: ${paths.raw}/slow        # proposed method's source: 3 careful demos at 50 rpm
manual_dir: ${paths.raw}/manual    # conventional method's 27 demos taught at speed
object: red_cylinder               # the taught object
slow_lanes: [A, C, E]              # taught positions (paper Fig. 3(b))
slow_rpm: 50.0                     # the conveyor's slowest setting
manual_lanes: [A, C, E]            # same positions for the manual set
manual_rpms: [50.0, 75.0, 100.0]   # the speeds the augmentation ratios 1, 1.5, 2 stand for
manual_delays: [0, 10, 20]         # release delays (steps), the augmentation's phase shifts
manual_limit: null                 # keep only the first N manual demos (small configs); null = all 27
max_retries: 60                    # failed attempts are retaught; at 100 rpm, lane E the manual operator succeeds ~10-25 %
seed: ${seed}                      # teaching seeds count up from here (evaluation seeds start at 100000)
source: sim                        # sim: scripted operator in the twin; hardware: leader-follower teaching (robot=hardware)
dart_noise_rad: 0.0                # DART: std [rad] of noise on the executed j1..j4 commands (the log keeps the clean ones); 0 = none (the paper)
