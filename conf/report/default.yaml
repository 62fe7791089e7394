# The report stage (paper V-A, V-B, V-F; Table I, Fig. 5, Fig. 7).
# Mirrors movgrasp.analysis.report_config.ReportConfig; paths come from `paths` and `runs`.
results_dir: null     # null = paths.results (evaluate outputs: <run>/trials.csv)
models_dir: null      # null = paths.models (train outputs: <run>/metrics.csv, checkpoints)
raw_dir: null         # null = paths.raw (teach outputs; PCA patterns)
out_dir: null         # null = paths.reports, or <sweep_dir>/report when sweep_dir is set
sweep_dir: null       # a folder of */trials.csv (e.g. a Hydra multirun) to summarise instead of results_dir
taught_lanes: [A, C, E]     # positions column must agree: these taught, the rest untaught
lanes: [A, B, C, D, E]      # rows of the success heatmap
fps: 10.0                   # control rate [Hz], for time axes
comparison_margin: 0.05     # the reading calls differences below this "about equal"
design_file: conf/design/project.yaml  # this project's departures from the paper config, listed in report.md (null: none)
tables:
  conditions: [fixed-50, fixed-68, fixed-75, fixed-88, fixed-100, step-50-100, step-100-50, random]  # Table I columns
  primary_model: lstm       # the paper's model: its proposed/conventional runs are rows (a)-(d)
  confidence: 0.95          # Wilson interval level
  table1_task: table1       # trials task that feeds Table I
  robustness_tasks: [disturbance, untaught-objects, rolling-ball, irregular]
pca:
  enabled: true             # false skips PCA, probes and their figures (placeholders are written)
  source: slow              # teach set the 9 patterns are augmented from
  speed_ratios: [1.0, 1.5, 2.0]  # 50, 75, 100 rpm
  delay_steps: 0            # phase of every pattern
  lanes: [A, C, E]          # taught lanes of the patterns
  base_rpm: 50.0            # belt speed of the slow demonstrations
  length: 140               # steps per pattern (end padded, masked)
  crop_delayed_tail: true   # as augment.crop_delayed_tail
  n_components: 3           # principal components
  include_padding: false    # also analyse the states at padded steps after a pattern ends
  checkpoint_names: [validated.ckpt, best.ckpt, last.ckpt]  # first found in models/<run>/ is used (validated: the one evaluate ran)
  recurrent_kinds: [lstm, gru]   # drawn in pca_lstm.png; at least one is required
  feedforward_kinds: [ffn, tdnn] # drawn in pca_ffn.png
probe:
  cv: grouped               # grouped: speed probe tested on a held-out lane (and vice versa); stratified: k-fold
  folds: 3                  # folds for cv=stratified
  classifier: logistic      # logistic (multinomial, L2) | ridge (one-vs-all; misses a middle class on a line)
  C: 1.0                    # inverse L2 strength, as scikit-learn's C (ridge alpha = 1 / C)
  max_iter: 50              # Newton steps (logistic)
  seed: 0                   # shuffling seed (stratified folds, silhouette subsample)
  max_silhouette_points: 5000  # subsample the silhouette above this many points
generalisation:           # the generalisation task's maps and curves (policies beside the ceiling stage)
  task: generalisation      # trials task that feeds them
  threshold: 0.5            # the reading: the rpm range over which success stays >= this
figures:
  dpi: 150                  # PNG resolution
  marker_every: 10          # PCA plots: a marker every this many steps
  filmstrip_frames: 8       # frames in the filmstrip
  filmstrip_condition: fixed-100  # preferred belt condition of the filmstrip trial (else another recorded successful one, named in its caption)
  fps: 10.0                 # control rate [Hz], for time labels
