# @package _global_
# The paper's experiment trained as the paper trains it (design=paper): end to end, RGB
# input, the EIPL spatial-softmax temperature 1e-4, the predicted gripper command sent as
# is. It reproduces the results from before the design study of reports/ablations.md:
#   python -m movgrasp.compose experiment=end_to_end && dvc repro
defaults:
  - paper
  - override /design: paper
