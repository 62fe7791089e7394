# @package _global_
# This project's departures from the paper's training, adopted after the design study in
# reports/ablations.md (3 training seeds x 10 trials per Table I cell), for both methods
# and every model kind. `design=paper` (or experiment=end_to_end) trains as the paper does.
train:
  pretrain:
    steps: 300               # encoder first learned as a motion-weighted autoencoder, then fine-tuned (paper: 0, end to end)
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
