"""Design studies: train one run and evaluate it in the same job (a Hydra multirun).

Each job of a sweep trains (method, model, seed) with its overrides and evaluates the
policy it just trained, writing ``<job>/models/<run>/`` and ``<job>/results/<run>/``;
``report.sweep_dir`` then tabulates the sweep, one row per configuration over its seeds
(``tables/ablations.{csv,md}``)::

    python -m movgrasp.ablate -m experiment=ablation seed=0,1,2 train.joint_input=measured,previous_command
    python -m movgrasp.report report.sweep_dir=sweeps/<date> report.pca.enabled=false

``experiment=ablation`` evaluates Table I only, 10 trials per lane and condition, at the
checkpoint the pipeline's ``evaluate`` stage would load: with ``eval.checkpoint=validated``
(its default) the job first runs the ``validate`` stage on the run it trained (every candidate
checkpoint on trial seeds 200000+), so a design is judged as the pipeline would ship it. Outside
a multirun the job writes to the usual ``paths.models`` and ``paths.results``.
"""

from __future__ import annotations

from typing import Any

import hydra
from omegaconf import DictConfig, open_dict

from movgrasp.stage import output_root, run_stage


def ablate_from_config(cfg: DictConfig) -> dict[str, Any]:
    from movgrasp.evaluate import evaluate_from_config
    from movgrasp.train import train_from_config
    from movgrasp.validate import validate_from_config

    train_from_config(cfg)
    with open_dict(cfg):
        cfg.paths.models = output_root(cfg.paths.models)  # validate and evaluate the checkpoints this job wrote
    if (cfg.get("eval") or {}).get("checkpoint") == "validated":
        validate_from_config(cfg)  # -> <models>/<run>/validated.ckpt, <results>/validation/<run>/
    return evaluate_from_config(cfg)


@hydra.main(version_base="1.3", config_path="../../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage("ablate", lambda: ablate_from_config(cfg))


if __name__ == "__main__":
    main()
