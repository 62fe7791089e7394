# Speed and phase augmentation (paper III-A; values of IV-B).
# Mirrors movgrasp.data.augmentation.AugmentConfig / DatasetSpec.
# Each dataset: raw logs of `source` (a folder of input_dir) × speed_ratios × delay_steps.
proposed:            # the proposed method's training data: 3 slow demos -> 27 sequences
  source: slow       # teach set taught at 50 rpm
  speed_ratios: [1.0, 1.5, 2.0]   # >= 1: keep source steps floor(k * ratio)
  delay_steps: [0, 10, 20]        # > 0 pads the start (later arrival), < 0 trims it
  speed_changes: []               # this project's extension: [[1.0, 2.0], [2.0, 1.0]] adds sequences whose rate switches (belt steps)
  change_leads_s: [0.5, 1.0, 1.5] # ... this many belt seconds before the demonstration's grasp (the twin's step_before_arrival_s)
conventional:        # the conventional method: the manually taught logs, unchanged
  source: manual
  speed_ratios: [1.0]
  delay_steps: [0]
test:                # offline evaluation data at untaught ratios and delays
  source: slow
  speed_ratios: [1.25, 1.75]
  delay_steps: [5, 15]
length: 140          # steps per sequence (end padded by repeating the last step); null = source length
crop_delayed_tail: true  # a delay shifts the demo inside the `length` window: drop the steps it pushes past the end
joint_timing: kept_step  # measured joints of each kept step (the paper) | after_previous_command: one source step after the previous kept step, as an arm running the sped-up sequence reads them
fps: 10.0            # control rate of the logs and of the output time grid [Hz]
input_dir: ${paths.raw}        # raw logs: <input_dir>/<source>/*.npz (teach stage)
output_dir: ${paths.datasets}  # <name>.npz per dataset + summary.json
figure: ${paths.reports}/figures/augmentation.png  # the paper's Fig. 2; null skips it
figure_joint: 1      # joint drawn in the figure (0-based: 0..3 = j1..j4, 4 = gripper)
