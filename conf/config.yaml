# The composition of this folder is params.yaml (`make params`), which `dvc repro` runs.
# Experiments (conf/experiment/) hold only overrides; `paper` is the default.
defaults:
  - _self_
  - world: default
  - operator@operator.careful: careful
  - operator@operator.manual: manual
  - teach: default
  - augment: default
  - models@models.lstm: lstm
  - models@models.gru: gru
  - models@models.ffn: ffn
  - models@models.tdnn: tdnn
  - train: default
  - trainer: cpu
  - eval: default
  - replay: default
  - ceiling: default
  - validation: default
  - report: default
  - robot: sim
  - design: project
  - experiment: paper
  - override hydra/launcher: joblib

# Global seed: teaching uses seeds from here upward; evaluation seeds live in eval.
seed: 0
# The run a single `train`/`evaluate` invocation works on (DVC's foreach sets these).
method: proposed    # proposed | conventional: selects data/datasets/<method>.npz
model: lstm         # a key of `models`
# Every policy the pipeline trains and evaluates: name -> {method, model, seed}.
# Set by the experiment; DVC's foreach stages iterate over it.
runs: {}
# Runs of one method and model stepped together as one policy (the `ensemble` stage,
# movgrasp.seed_ensemble): name -> [run names of `runs`]. Set by the experiment.
ensembles: {}
ensemble: null      # the key of `ensembles` a single `ensemble` invocation works on (DVC's foreach sets it)
# Where stages read and write. In a Hydra multirun each job writes its outputs under
# its own sweep folder instead (see movgrasp.stage.output_root).
paths:
  raw: data/raw
  datasets: data/datasets
  models: models
  results: results
  ensembles: ${.results}/ensembles   # the ensemble stage's: <name>/validation/, <name>/table1/
  reports: reports

hydra:
  job:
    chdir: false
  run:
    dir: outputs/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: sweeps/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  launcher:
    n_jobs: -1   # joblib: one job per core (-1 = every core); hydra.launcher.n_jobs=N to override
