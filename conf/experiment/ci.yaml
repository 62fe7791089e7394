# @package _global_
# The small config: every stage shrunk so the whole chain runs in a few minutes
# (`make smoke`, and the pipeline tests in `make test`). Only overrides of the paper config.
runs:
  proposed-lstm-s0: {method: proposed, model: lstm, seed: 0}
  conventional-lstm-s0: {method: conventional, model: lstm, seed: 0}
  proposed-ffn-s0: {method: proposed, model: ffn, seed: 0}
teach:
  manual_limit: 3          # 3 of the 27 manual demonstrations
train:
  max_epochs: 8
  pretrain:
    steps: 20              # the encoder pre-training path, briefly
  checkpoint_every_n_epochs: 1
  snapshot_every_n_epochs: 2   # candidates of the validate stage: best, epoch-0006, last
  per_method:
    conventional:
      batch_size: 0        # 3 manual demonstrations here: full batch
      max_epochs: 8
      snapshot_every_n_epochs: 2
validation:
  trials: 1
eval:
  workers: 0               # one process: the test machine runs other jobs beside it
  batch_size: 4
  record_images: true
  run_tasks: [table1, disturbance, untaught-objects, generalisation]
  tasks:
    table1:
      conditions: [fixed-50, fixed-100, step-50-100]
      lanes: [A, B]
      trials: 1
    disturbance:
      lanes: [C]
      trials: 2
      episode_steps: 160
    untaught-objects:
      lanes: [C]
      objects: [red_ball, silver_can]
      trials: 1
    generalisation:        # off-grid speeds (one past the paper's range) at 0.145 (B), 0.1575 (off-lane), 0.17 m (C)
      conditions: [fixed-65, fixed-130]
      lanes: {from: B, to: C, count: 3}
      trials: 1
replay:
  limit: 2                 # 2 sequences per dataset
report:
  probe:
    folds: 2
