# @package _global_
# The paper's experiment (Yamamoto et al., Table I, Fig. 5, Fig. 7) with this project's
# policy: Table I's rows (a)-(d) are proposed and conventional ten-frame TDNNs over three
# training seeds each (conf/design/project.yaml), the model that grasps where the paper's
# LSTM, trained as this project can train it, does not (reports/ablations.md). The LSTM
# of both methods stays for the internal states of Fig. 5, the feed-forward net for
# Fig. 7. experiment=end_to_end runs the paper's LSTMs as the paper trains them.
runs:
  proposed-tdnn-s0: {method: proposed, model: tdnn, seed: 0}
  proposed-tdnn-s1: {method: proposed, model: tdnn, seed: 1}
  proposed-tdnn-s2: {method: proposed, model: tdnn, seed: 2}
  conventional-tdnn-s0: {method: conventional, model: tdnn, seed: 0}
  conventional-tdnn-s1: {method: conventional, model: tdnn, seed: 1}
  conventional-tdnn-s2: {method: conventional, model: tdnn, seed: 2}
  proposed-lstm-s0: {method: proposed, model: lstm, seed: 0}
  conventional-lstm-s0: {method: conventional, model: lstm, seed: 0}
  proposed-ffn-s0: {method: proposed, model: ffn, seed: 0}
# The three seeds of each row's TDNN as one policy, a candidate of the report's selection beside
# each seed (reports/ablations.md, twentieth study). dvc.yaml lists three members per ensemble.
ensembles:
  proposed-tdnn: [proposed-tdnn-s0, proposed-tdnn-s1, proposed-tdnn-s2]
  conventional-tdnn: [conventional-tdnn-s0, conventional-tdnn-s1, conventional-tdnn-s2]
report:
  tables:
    primary_model: tdnn    # rows (a)-(d) of Table I
eval:
  tasks:
    generalisation:
      models: [tdnn]       # the speed x position map for the rows' runs
