# @package _global_
# The paper config as the paper trains it, end to end: RGB input, the EIPL spatial-softmax
# temperature 1e-4, no encoder pre-training and the predicted gripper command sent as it
# is. The project's defaults depart from these after the design study in
# reports/ablations.md; this experiment reproduces the earlier results
# (`python -m movgrasp.compose experiment=end_to_end && dvc repro`).
defaults:
  - paper
train:
  pretrain:
    steps: 0
models:
  lstm: &paper_model
    encoder: {temperature: 0.0001, colour: rgb}
    gripper: {mode: continuous}
  gru: *paper_model
  ffn: *paper_model
  tdnn: *paper_model
