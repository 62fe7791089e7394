# @package _global_
# The paper's experiment (Yamamoto et al., Table I, Fig. 5, Fig. 7): proposed and
# conventional LSTMs over three training seeds each, and the other model kinds once.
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
