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

Each job also records what it cost in ``<results>/ablate.json``: its start and end (Unix time)
and the seconds spent training, validating and evaluating. ``benchmarks.study_wall`` reads
these records (``make bench-study``: the wall time of one configuration over three seeds).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, open_dict

from movgrasp.stage import output_root, run_stage


def ablate_from_config(cfg: DictConfig) -> dict[str, Any]:
    from movgrasp.evaluate import evaluate_from_config
    from movgrasp.io import write_json
    from movgrasp.train import train_from_config
    from movgrasp.validate import validate_from_config

    timing: dict[str, float] = {"started": time.time()}
    clock = time.perf_counter()

    def lap(phase: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        timing[f"{phase}_s"] = round(now - clock, 3)
        clock = now

    train_from_config(cfg)
    lap("train")
    with open_dict(cfg):
        cfg.paths.models = output_root(cfg.paths.models)  # validate and evaluate the checkpoints this job wrote
    if (cfg.get("eval") or {}).get("checkpoint") == "validated":
        validate_from_config(cfg)  # -> <models>/<run>/validated.ckpt, <results>/validation/<run>/
    lap("validate")
    metrics = evaluate_from_config(cfg)
    lap("evaluate")
    timing["finished"] = time.time()
    timing["total_s"] = round(timing["finished"] - timing["started"], 3)
    write_json(Path(output_root(cfg.paths.results)) / "ablate.json", timing)
    return metrics


@hydra.main(version_base="1.3", config_path="../../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage("ablate", lambda: ablate_from_config(cfg))


if __name__ == "__main__":
    main()
