# @package _global_
# Design studies (`python -m movgrasp.ablate -m experiment=ablation seed=0,1,2 ...`):
# the paper's proposed-lstm training, evaluated on the Table I grid only, 10 trials per
# lane and condition (400 episodes per seed), without videos, at the checkpoint the
# validate stage chooses (as the pipeline's evaluate stage loads it; checkpoint=best skips it).
runs:
  proposed-lstm-s0: {method: proposed, model: lstm, seed: 0}
  proposed-lstm-s1: {method: proposed, model: lstm, seed: 1}
  proposed-lstm-s2: {method: proposed, model: lstm, seed: 2}
eval:
  checkpoint: validated    # the job validates the run it trained first (conf/validation), as the pipeline does
  workers: 0               # the joblib launcher already runs one job per core
  record_images: false
  run_tasks: [table1]
  tasks:
    table1:
      trials: 10
