# @package _global_
# This project's departures from the paper's training, adopted after the design study in
# reports/ablations.md (3 training seeds x 10 trials per Table I cell), for both methods
# and every model kind. `design=paper` (or experiment=end_to_end) trains as the paper does.
train:
  # Keypoint 1 pulled toward the red pixels' centroid (paper: no such loss): every seed
  # attends to the object (reports/ablations.md, fourteenth study).
  object_keypoint_weight: 1.0
  pretrain:
    steps: 300               # encoder first learned as a motion-weighted autoencoder, then fine-tuned (paper: 0, end to end)
  # Longer training (the paper gives no epoch count; conf/train: 600). With the pre-trained
  # encoder, closed-loop success rose with every 200 epochs from 400 to 1000 for both seeds
  # measured (reports/ablations.md, third study); end to end, 2000 epochs had done worse.
  max_epochs: 1000
  # Saved epochs, among which the validate stage chooses each run's checkpoint by closed loop
  # (conf/validation; paper: the lowest validation loss). Seeds peak at different epochs and
  # the validation loss cannot see it (reports/ablations.md, ninth study).
  snapshot_every_n_epochs: 100
  per_method:
    conventional:
      max_epochs: 111        # 111 x 9 mini-batches = 999 steps, as proposed's 1000 full-batch steps
      snapshot_every_n_epochs: 10  # 90 steps, against proposed's 100
  # Speed-up sequences (augment.proposed.speed_changes below) scored only where the window
  # shows the change, from two steps after it, and not over the carry home (paper: no such
  # sequences). Over nine seeds paired with constant-speed data the Table I total was the
  # same (334 +- 50 against 333 +- 43 of 400), step-50-100 rose on 8 seeds (31 against 24
  # of 50) and each seed's worst cell on 8 (54 % against 42 %; reports/ablations.md,
  # twenty-fifth study). Conventional's data hold no speed change: its loss is as before.
  speed_change_loss: after_change
  speed_change_skip_steps: 2
  speed_change_carry: false
augment:
  proposed:
    speed_changes: [[1.0, 2.0]]  # sequences sped up from 1x to 2x, change_leads_s before the grasp (Table I's belt steps)
  # Each down-sampled step gets the joints an arm running the sped-up sequence reads, one
  # source step after the previous kept step (paper: the kept step's own, which at ratio 2
  # lie half-way to the next command; reports/ablations.md, thirteenth and fourteenth studies).
  joint_timing: after_previous_command
models:
  lstm: &project_model
    encoder:
      temperature: 0.05      # softer spatial softmax (EIPL SARNN: 1e-4, a hard arg-max: points stay where they start)
      colour: opponent       # colour without brightness (paper: rgb)
      num_keypoints: 1       # one attention point, pulled onto the object by train.object_keypoint_weight (paper: 8 here)
    gripper:
      mode: hysteresis       # gripper switched open/closed with hysteresis (paper: the predicted command as is)
    action_space: tool       # the tool point (x, y, z, pitch) in and out, joints by inverse kinematics (paper: joints; fifteenth study)
  gru: *project_model
  ffn: *project_model
  tdnn:
    <<: *project_model
    # The model of Table I's rows (conf/experiment/paper.yaml), the paper's own fix for a
    # feed-forward policy (section VI) read over ten frames instead of two, sending the mean
    # of five overlapping action chunks (ACT). Over five seeds 344 +- 22 of 400 Table I
    # trials, against 276 +- 72 without chunks and 288 +- 19 for the LSTM of the same
    # design (reports/ablations.md, seventeenth and eighteenth studies).
    frames: 10
    chunk: 5
