# The paper's pipeline: teach -> augment -> train (one per run) -> evaluate (one per run) -> report.
# Every stage is a Hydra app reading the committed params.yaml (the composition of conf/;
# `make params`). `dvc exp run -S key=value` recomposes conf/ first.
vars:
  - hydra: >-
      --config-dir . --config-name params hydra.run.dir=. hydra.output_subdir=null
      hydra/job_logging=disabled hydra/hydra_logging=disabled

stages:
  teach:
    cmd: python -m movgrasp.teach ${hydra}
    deps:
      - src/movgrasp/teach.py
      - src/movgrasp/world
      - src/movgrasp/teleop/ideal.py
      - src/movgrasp/teleop/operator.py
      - src/movgrasp/teleop/record.py
      - src/movgrasp/robot/base.py
      - src/movgrasp/robot/mujoco_robot.py
      - src/movgrasp/data/episode.py
    params:
      - seed
      - world
      - operator
      - teach
      - paths.raw
    outs:
      - data/raw
      - reports/figures/teach_demo.png:
          cache: false

  augment:
    cmd: python -m movgrasp.augment ${hydra}
    deps:
      - src/movgrasp/augment.py
      - src/movgrasp/data
      - src/movgrasp/analysis/augmentation_figure.py
      - data/raw
    params:
      - augment
      - paths.raw
      - paths.datasets
    outs:
      - data/datasets
      - reports/figures/augmentation.png:
          cache: false

  train:
    foreach: ${runs}
    do:
      cmd: python -m movgrasp.train ${hydra} method=${item.method} model=${item.model} seed=${item.seed}
      deps:
        - src/movgrasp/train.py
        - src/movgrasp/models
        - data/datasets/${item.method}.npz
        - data/datasets/test.npz
      params:
        - models.${item.model}
        - train
        - trainer
      outs:
        - models/${key}/best.ckpt
        - models/${key}/last.ckpt
      metrics:
        - models/${key}/metrics.json:
            cache: false
      plots:
        - models/${key}/metrics.csv:
            cache: false
            x: epoch
            y: val_loss

  evaluate:
    foreach: ${runs}
    do:
      cmd: python -m movgrasp.evaluate ${hydra} method=${item.method} model=${item.model} seed=${item.seed}
      deps:
        - src/movgrasp/evaluate.py
        - src/movgrasp/rollout
        - src/movgrasp/world
        - src/movgrasp/models
        - models/${key}/best.ckpt
        - models/${key}/last.ckpt
      params:
        - eval
        - world
      outs:
        - results/${key}/trials.csv
        - results/${key}/videos
        - results/${key}/rollouts
      metrics:
        - results/${key}/metrics.json:
            cache: false

  report:
    cmd: python -m movgrasp.report ${hydra}
    deps:
      - src/movgrasp/report.py
      - src/movgrasp/analysis
      - src/movgrasp/models
      - src/movgrasp/data/augmentation.py
      - results
      - models
      - data/raw/slow
    params:
      - report
      - runs
    outs:
      - reports/report.md:
          cache: false
      - reports/tables:
          cache: false
      - reports/figures/pca_lstm.png:
          cache: false
      - reports/figures/pca_ffn.png:
          cache: false
      - reports/figures/probe_accuracy.png:
          cache: false
      - reports/figures/success_heatmap.png:
          cache: false
      - reports/figures/training_curves.png:
          cache: false
      - reports/figures/filmstrip_100rpm.png:
          cache: false
    metrics:
      - reports/metrics.json:
          cache: false
