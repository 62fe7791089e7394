# @package _global_
# The paper's experiment trained as the paper trains it (design=paper): its LSTM for both
# methods over three training seeds, the GRU, feed-forward net and two-frame TDNN once;
# end to end, RGB input, the EIPL spatial-softmax temperature 1e-4, the predicted gripper
# command sent as is. It reproduces the results from before the design study of
# reports/ablations.md:
#   python -m movgrasp.compose experiment=end_to_end && dvc repro
defaults:
  - override /design: paper
runs:
  proposed-lstm-s0: {method: proposed, model: lstm, seed: 0}
  proposed-lstm-s1: {method: proposed, model: lstm, seed: 1}
  proposed-lstm-s2: {method: proposed, model: lstm, seed: 2}
  conventional-lstm-s0: {method: conventional, model: lstm, seed: 0}
  conventional-lstm-s1: {method: conventional, model: lstm, seed: 1}
  conventional-lstm-s2: {method: conventional, model: lstm, seed: 2}
  proposed-gru-s0: {method: proposed, model: gru, seed: 0}
  proposed-ffn-s0: {method: proposed, model: ffn, seed: 0}
  proposed-tdnn-s0: {method: proposed, model: tdnn, seed: 0}
