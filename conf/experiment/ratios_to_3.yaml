# @package _global_
# Past the paper's 2x: the proposed method's speed augmentation with ratios up to 3
# (50 rpm demonstrations shown as 50 ... 150 rpm), trained like the paper config and
# evaluated on Table I (10 trials per cell) and on the generalisation map, beside the
# paper's ratios [1, 1.5, 2] in reports/report.md. Its own datasets folder, so the
# pipeline's data/datasets stay as dvc repro made them:
#   python -m movgrasp.augment experiment=ratios_to_3
#   python -m movgrasp.ablate -m experiment=ratios_to_3 seed=0,1,2
#   python -m movgrasp.report report.sweep_dir=<sweep> report.pca.enabled=false
defaults:
  - ablation
paths:
  datasets: data/datasets-ratios-to-3
augment:
  figure: null                              # keep the paper's Fig. 2 in reports/figures
  proposed:
    speed_ratios: [1.0, 1.5, 2.0, 2.5, 3.0]
eval:
  run_tasks: [table1, generalisation]
