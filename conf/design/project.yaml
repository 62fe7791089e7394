# @package _global_
# This project's departures from the paper's training, adopted after the design study in
# reports/ablations.md (3 training seeds x 10 trials per Table I cell), for both methods
# and every model kind. `design=paper` (or experiment=end_to_end) trains as the paper does.
train:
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
models:
  lstm: &project_model
    encoder:
      temperature: 0.05      # softer spatial softmax (EIPL SARNN: 1e-4, a hard arg-max: points stay where they start)
      colour: opponent       # colour without brightness (paper: rgb)
    gripper:
      mode: hysteresis       # gripper switched open/closed with hysteresis (paper: the predicted command as is)
  gru: *project_model
  ffn: *project_model
  tdnn: *project_model
