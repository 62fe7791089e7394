# The paper's pipeline: teach -> augment -> train (one per run) -> evaluate (one per run) -> report.
# Every stage is a Hydra app reading the committed params.yaml (the composition of conf/;
# `make params`). `dvc exp run -S key=value` recomposes conf/ first.
# Code deps are each stage's import closure (lazy, function-level imports included), per file
# unless the stage reaches the whole package; tests/pipeline/test_dvc_deps.py checks them.
vars:
  - hydra: >-
      --config-dir . --config-name params hydra.run.dir=. hydra.output_subdir=null
      hydra/job_logging=disabled hydra/hydra_logging=disabled

stages:
  teach:
    cmd: python -m movgrasp.teach ${hydra}
    deps:
      - src/movgrasp/teach.py
      - src/movgrasp/__init__.py
      - src/movgrasp/cpu.py
      - src/movgrasp/stage.py
      - src/movgrasp/errors.py
      - src/movgrasp/configs.py
      - src/movgrasp/io.py
      - src/movgrasp/vocabulary.py
      - src/movgrasp/world/__init__.py
      - src/movgrasp/world/config.py
      - src/movgrasp/world/env.py
      - src/movgrasp/robot/kinematics.py
      - src/movgrasp/world/objects.py
      - src/movgrasp/world/profiles.py
      - src/movgrasp/world/assets
      - src/movgrasp/teleop
      - src/movgrasp/robot/__init__.py
      - src/movgrasp/robot/base.py
      - src/movgrasp/robot/mujoco_robot.py
      - src/movgrasp/robot/camera.py
      - src/movgrasp/robot/hardware.py
      - src/movgrasp/robot/hardware_env.py
      - src/movgrasp/robot/realtime.py
      - src/movgrasp/robot/dynamixel/__init__.py
      - src/movgrasp/robot/dynamixel/bus.py
      - src/movgrasp/robot/dynamixel/calibration.py
      - src/movgrasp/robot/dynamixel/follower.py
      - src/movgrasp/robot/dynamixel/leader.py
      - src/movgrasp/robot/dynamixel/tables.py
      - src/movgrasp/data/__init__.py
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
      - src/movgrasp/__init__.py
      - src/movgrasp/cpu.py
      - src/movgrasp/stage.py
      - src/movgrasp/errors.py
      - src/movgrasp/configs.py
      - src/movgrasp/io.py
      - src/movgrasp/vocabulary.py
      - src/movgrasp/data
      - src/movgrasp/analysis/__init__.py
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

  replay:
    cmd: python -m movgrasp.replay ${hydra}
    deps:
      - src/movgrasp/replay.py
      - src/movgrasp/__init__.py
      - src/movgrasp/cpu.py
      - src/movgrasp/stage.py
      - src/movgrasp/errors.py
      - src/movgrasp/configs.py
      - src/movgrasp/io.py
      - src/movgrasp/vocabulary.py
      - src/movgrasp/data
      - src/movgrasp/rollout
      - src/movgrasp/world/__init__.py
      - src/movgrasp/world/config.py
      - src/movgrasp/world/env.py
      - src/movgrasp/robot/kinematics.py
      - src/movgrasp/world/objects.py
      - src/movgrasp/world/profiles.py
      - src/movgrasp/world/assets
      - src/movgrasp/robot/__init__.py
      - src/movgrasp/robot/base.py
      - src/movgrasp/robot/mujoco_robot.py
      - data/datasets/proposed.npz
      - data/datasets/conventional.npz
    params:
      - replay
      - world
    outs:
      - results/replay/replay.csv

  train:
    foreach: ${runs}
    do:
      cmd: python -m movgrasp.train ${hydra} method=${item.method} model=${item.model} seed=${item.seed}
      deps:
        - src/movgrasp/train.py
        - src/movgrasp/__init__.py
        - src/movgrasp/cpu.py
        - src/movgrasp/stage.py
        - src/movgrasp/errors.py
        - src/movgrasp/configs.py
        - src/movgrasp/io.py
        - src/movgrasp/vocabulary.py
        - src/movgrasp/models
        - src/movgrasp/robot/__init__.py
        - src/movgrasp/robot/kinematics.py
        - src/movgrasp/data
        - src/movgrasp/analysis/__init__.py
        - src/movgrasp/analysis/attention.py
        - data/datasets/${item.method}.npz
        - data/datasets/test.npz
        - data/raw/slow
      params:
        - models.${item.model}
        - train
        - trainer
        - teach.slow_dir
      outs:
        - models/${key}/best.ckpt
        - models/${key}/last.ckpt
        - models/${key}/epochs            # the saved epochs (train.snapshot_every_n_epochs) the validate stage chooses among
      metrics:
        - models/${key}/metrics.json:
            cache: false
      plots:
        - models/${key}/metrics.csv:
            cache: false
            x: epoch
            y: val_loss

  validate:
    # Each run's checkpoint chosen among its saved epochs by closed loop, on trial seeds apart
    # from Table I's (conf/validation): models/<run>/validated.ckpt, which evaluate loads.
    foreach: ${runs}
    do:
      cmd: python -m movgrasp.validate ${hydra} method=${item.method} model=${item.model} seed=${item.seed}
      deps:
        - src/movgrasp/validate.py
        - src/movgrasp/evaluate.py
        - src/movgrasp/__init__.py
        - src/movgrasp/cpu.py
        - src/movgrasp/stage.py
        - src/movgrasp/errors.py
        - src/movgrasp/configs.py
        - src/movgrasp/io.py
        - src/movgrasp/vocabulary.py
        - src/movgrasp/extras.py
        - src/movgrasp/rollout
        - src/movgrasp/analysis/__init__.py
        - src/movgrasp/analysis/attention.py
        - src/movgrasp/analysis/rerun.py
        - src/movgrasp/world/__init__.py
        - src/movgrasp/world/config.py
        - src/movgrasp/world/env.py
        - src/movgrasp/robot/kinematics.py
        - src/movgrasp/world/objects.py
        - src/movgrasp/world/profiles.py
        - src/movgrasp/world/assets
        - src/movgrasp/models
        - src/movgrasp/data
        - src/movgrasp/teleop/__init__.py
        - src/movgrasp/teleop/ideal.py
        - src/movgrasp/teleop/operator.py
        - src/movgrasp/robot/__init__.py
        - src/movgrasp/robot/base.py
        - src/movgrasp/robot/mujoco_robot.py
        - src/movgrasp/robot/camera.py
        - src/movgrasp/robot/hardware.py
        - src/movgrasp/robot/hardware_env.py
        - src/movgrasp/robot/realtime.py
        - src/movgrasp/robot/dynamixel/__init__.py
        - src/movgrasp/robot/dynamixel/bus.py
        - src/movgrasp/robot/dynamixel/calibration.py
        - src/movgrasp/robot/dynamixel/follower.py
        - src/movgrasp/robot/dynamixel/leader.py
        - src/movgrasp/robot/dynamixel/tables.py
        - models/${key}/best.ckpt
        - models/${key}/last.ckpt
        - models/${key}/epochs
      params:
        - eval
        - world
        - validation
      outs:
        - models/${key}/validated.ckpt
        - results/validation/${key}/trials.csv
        - results/validation/${key}/checkpoints.csv
        - results/validation/${key}/candidates
      metrics:
        - results/validation/${key}/metrics.json:
            cache: false

  evaluate:
    foreach: ${runs}
    do:
      cmd: python -m movgrasp.evaluate ${hydra} method=${item.method} model=${item.model} seed=${item.seed} eval.checkpoint=validated
      deps:
        - src/movgrasp/evaluate.py
        - src/movgrasp/__init__.py
        - src/movgrasp/cpu.py
        - src/movgrasp/stage.py
        - src/movgrasp/errors.py
        - src/movgrasp/configs.py
        - src/movgrasp/io.py
        - src/movgrasp/vocabulary.py
        - src/movgrasp/extras.py
        - src/movgrasp/rollout
        - src/movgrasp/analysis/__init__.py
        - src/movgrasp/analysis/attention.py
        - src/movgrasp/analysis/rerun.py
        - src/movgrasp/world/__init__.py
        - src/movgrasp/world/config.py
        - src/movgrasp/world/env.py
        - src/movgrasp/robot/kinematics.py
        - src/movgrasp/world/objects.py
        - src/movgrasp/world/profiles.py
        - src/movgrasp/world/assets
        - src/movgrasp/models
        - src/movgrasp/data
        - src/movgrasp/teleop/__init__.py
        - src/movgrasp/teleop/ideal.py
        - src/movgrasp/teleop/operator.py
        - src/movgrasp/robot/__init__.py
        - src/movgrasp/robot/base.py
        - src/movgrasp/robot/mujoco_robot.py
        - src/movgrasp/robot/camera.py
        - src/movgrasp/robot/hardware.py
        - src/movgrasp/robot/hardware_env.py
        - src/movgrasp/robot/realtime.py
        - src/movgrasp/robot/dynamixel/__init__.py
        - src/movgrasp/robot/dynamixel/bus.py
        - src/movgrasp/robot/dynamixel/calibration.py
        - src/movgrasp/robot/dynamixel/follower.py
        - src/movgrasp/robot/dynamixel/leader.py
        - src/movgrasp/robot/dynamixel/tables.py
        - models/${key}/validated.ckpt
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

  ensemble:
    # Runs of one method and model stepped together as one policy (conf/experiment/paper.yaml:
    # ensembles), on the validation trials and on Table I's: results/ensembles/<name>/. The
    # report's selection chooses among the seeds and the ensemble by validation successes.
    foreach: ${ensembles}
    do:
      cmd: python -m movgrasp.ensemble ${hydra} ensemble=${key}
      deps:
        - src/movgrasp/ensemble.py
        - src/movgrasp/seed_ensemble
        - src/movgrasp/validate.py
        - src/movgrasp/evaluate.py
        - src/movgrasp/__init__.py
        - src/movgrasp/cpu.py
        - src/movgrasp/stage.py
        - src/movgrasp/errors.py
        - src/movgrasp/configs.py
        - src/movgrasp/io.py
        - src/movgrasp/vocabulary.py
        - src/movgrasp/extras.py
        - src/movgrasp/rollout
        - src/movgrasp/analysis/__init__.py
        - src/movgrasp/analysis/attention.py
        - src/movgrasp/analysis/rerun.py
        - src/movgrasp/world/__init__.py
        - src/movgrasp/world/config.py
        - src/movgrasp/world/env.py
        - src/movgrasp/robot/kinematics.py
        - src/movgrasp/world/objects.py
        - src/movgrasp/world/profiles.py
        - src/movgrasp/world/assets
        - src/movgrasp/models
        - src/movgrasp/data
        - src/movgrasp/teleop/__init__.py
        - src/movgrasp/teleop/ideal.py
        - src/movgrasp/teleop/operator.py
        - src/movgrasp/robot/__init__.py
        - src/movgrasp/robot/base.py
        - src/movgrasp/robot/mujoco_robot.py
        - src/movgrasp/robot/camera.py
        - src/movgrasp/robot/hardware.py
        - src/movgrasp/robot/hardware_env.py
        - src/movgrasp/robot/realtime.py
        - src/movgrasp/robot/dynamixel/__init__.py
        - src/movgrasp/robot/dynamixel/bus.py
        - src/movgrasp/robot/dynamixel/calibration.py
        - src/movgrasp/robot/dynamixel/follower.py
        - src/movgrasp/robot/dynamixel/leader.py
        - src/movgrasp/robot/dynamixel/tables.py
        - models/${item[0]}/validated.ckpt   # three members (tests/pipeline/test_dvc_deps.py checks params.yaml's)
        - models/${item[1]}/validated.ckpt
        - models/${item[2]}/validated.ckpt
      params:
        - eval
        - world
        - validation
        - ensembles.${key}
        - runs.${item[0]}
        - runs.${item[1]}
        - runs.${item[2]}
      outs:
        - results/ensembles/${key}

  ceiling:
    # The ideal controller over the generalisation grid: where the twin itself stops being graspable.
    cmd: python -m movgrasp.ceiling ${hydra}
    deps:
      - src/movgrasp/ceiling.py
      - src/movgrasp/__init__.py
      - src/movgrasp/cpu.py
      - src/movgrasp/stage.py
      - src/movgrasp/errors.py
      - src/movgrasp/configs.py
      - src/movgrasp/io.py
      - src/movgrasp/vocabulary.py
      - src/movgrasp/extras.py
      - src/movgrasp/rollout
      - src/movgrasp/analysis/__init__.py
      - src/movgrasp/analysis/attention.py
      - src/movgrasp/analysis/rerun.py
      - src/movgrasp/world/__init__.py
      - src/movgrasp/world/config.py
      - src/movgrasp/world/env.py
      - src/movgrasp/robot/kinematics.py
      - src/movgrasp/world/objects.py
      - src/movgrasp/world/profiles.py
      - src/movgrasp/world/assets
      - src/movgrasp/models
      - src/movgrasp/data
      - src/movgrasp/teleop/__init__.py
      - src/movgrasp/teleop/ideal.py
      - src/movgrasp/teleop/operator.py
      - src/movgrasp/robot/__init__.py
      - src/movgrasp/robot/base.py
      - src/movgrasp/robot/mujoco_robot.py
    params:
      - ceiling
      - eval
      - world
    outs:
      - results/ceiling/trials.csv
      - results/ceiling/videos
      - results/ceiling/rollouts
    metrics:
      - results/ceiling/metrics.json:
          cache: false

  report:
    cmd: python -m movgrasp.report ${hydra}
    deps:
      - src/movgrasp/report.py
      - src/movgrasp/__init__.py
      - src/movgrasp/cpu.py
      - src/movgrasp/stage.py
      - src/movgrasp/errors.py
      - src/movgrasp/configs.py
      - src/movgrasp/io.py
      - src/movgrasp/vocabulary.py
      - src/movgrasp/analysis/__init__.py
      - src/movgrasp/analysis/ablations.py
      - src/movgrasp/analysis/fidelity.py
      - src/movgrasp/analysis/generalisation.py
      - src/movgrasp/analysis/selection.py
      - src/movgrasp/analysis/figures.py
      - src/movgrasp/analysis/pca.py
      - src/movgrasp/analysis/reading.py
      - src/movgrasp/analysis/report_config.py
      - src/movgrasp/analysis/reporting.py
      - src/movgrasp/analysis/states.py
      - src/movgrasp/analysis/stats.py
      - src/movgrasp/analysis/tables.py
      - src/movgrasp/analysis/trials.py
      - src/movgrasp/models
      - src/movgrasp/robot/__init__.py
      - src/movgrasp/robot/kinematics.py
      - src/movgrasp/data
      - src/movgrasp/analysis/choices.py
      - results
      - models
      - data/raw/slow
      - conf/design/project.yaml
      - conf/train/default.yaml
      - conf/augment/default.yaml
      - conf/models
    params:
      - report
      - runs
      - world.lanes                     # positions in metres of the generalisation maps
      - teach.slow_rpm                  # x augment.proposed.speed_ratios: the taught speeds marked on them
      - augment.proposed.speed_ratios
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
      - reports/figures/filmstrip.png:
          cache: false
      - reports/figures/generalisation_maps.png:
          cache: false
      - reports/figures/generalisation_curves.png:
          cache: false
    metrics:
      - reports/metrics.json:
          cache: false
