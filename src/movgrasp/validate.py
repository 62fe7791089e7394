"""Stage ``validate``: choose one run's checkpoint by closed loop (robomimic selects by rollouts).

Every candidate checkpoint of ``<paths.models>/<method>-<model>-s<seed>/`` (``best``, the
saved epochs from ``validation.from_fraction`` of training on, ``last``; see
:mod:`movgrasp.rollout.checkpoint_choice`) runs the Table I grid with
``validation.trials`` trials per (condition, lane) and trial seeds from
``validation.seed_base`` (200000+, apart from Table I's 100000+), so the choice never sees a
Table I trial. The one with the most successes is copied to ``validated.ckpt``, which the
``evaluate`` stage loads (``eval.checkpoint=validated``). Writes
``<paths.results>/validation/<run>/``: ``checkpoints.csv`` (every candidate's score),
``trials.csv`` and ``metrics.json`` (the chosen candidate's, from which the report chooses
among seeds), and ``candidates/<checkpoint>/``::

    python -m movgrasp.validate --config-dir . --config-name params hydra.run.dir=. \\
        hydra.output_subdir=null hydra/job_logging=disabled hydra/hydra_logging=disabled \\
        method=proposed model=lstm seed=0

An interrupted stage continues where it stopped when started again (its evaluations resume).
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from movgrasp.stage import output_root, run_identity, run_stage


@dataclasses.dataclass(frozen=True)
class ValidationSettings:
    """``validation.*`` (conf/validation/default.yaml)."""

    seed_base: int
    trials: int
    from_fraction: float = 1.0


def _validation_settings(c: dict[str, Any]) -> ValidationSettings:
    from movgrasp.configs import config_from_mapping
    from movgrasp.errors import ConfigError

    v = config_from_mapping(ValidationSettings, c.get("validation") or {}, "validation")
    if v.seed_base < 0:
        raise ConfigError(f"validation.seed_base: {v.seed_base} must be >= 0")
    if v.trials < 1:
        raise ConfigError(f"validation.trials: {v.trials} must be >= 1")
    if not 0.0 <= v.from_fraction <= 1.0:
        raise ConfigError(f"validation.from_fraction: {v.from_fraction} must lie in [0, 1]")
    return v


def validate_from_config(cfg: DictConfig) -> dict[str, Any]:
    """Evaluate every candidate checkpoint of the configured run, keep the best as ``validated.ckpt``."""
    import pandas as pd

    from movgrasp.errors import ConfigError
    from movgrasp.evaluate import evaluate_from_config
    from movgrasp.io import atomic_path, write_json
    from movgrasp.rollout.checkpoint_choice import candidate_checkpoints, checkpoint_epochs, choose, write_choice
    from movgrasp.vocabulary import run_name

    c = OmegaConf.to_container(cfg, resolve=True)
    settings = _validation_settings(c)
    paths = c.get("paths") or {}
    for key in ("models", "results"):
        if not isinstance(paths.get(key), str):
            raise ConfigError(f"paths.{key}: missing (a folder path)")
    if (c.get("robot") or {}).get("backend", "sim") != "sim":
        raise ConfigError("robot.backend: the validate stage runs in the twin only (sim)")
    run = run_name(*run_identity(c))
    run_dir = Path(paths["models"]) / run
    out = Path(output_root(paths["results"])) / "validation" / run
    rows = []
    for name in candidate_checkpoints(run_dir, settings.from_fraction):
        sub = OmegaConf.create(c)
        OmegaConf.update(sub, "eval.checkpoint", name)
        OmegaConf.update(sub, "eval.seed_base", settings.seed_base)
        OmegaConf.update(sub, "eval.run_tasks", ["table1"])
        OmegaConf.update(sub, "eval.tasks.table1.trials", settings.trials)
        OmegaConf.update(sub, "eval.record_images", False)
        overall = evaluate_from_config(sub, out_dir=out / "candidates" / name)["overall"]
        rows.append({"checkpoint": name, "epochs": checkpoint_epochs(run_dir, name),
                     "successes": int(overall["successes"]), "trials": int(overall["trials"])})
    scores = choose(pd.DataFrame(rows))
    chosen = write_choice(run_dir, scores, out / "checkpoints.csv")
    metrics = json.loads((out / "candidates" / chosen / "metrics.json").read_text())
    write_json(out / "metrics.json", {"checkpoint": chosen, **metrics})
    with atomic_path(out / "trials.csv") as tmp:  # last: its presence means the stage is complete
        shutil.copyfile(out / "candidates" / chosen / "trials.csv", tmp)
    print(f"movgrasp validate: {run}: chose {chosen} ("
          + ", ".join(f"{r.checkpoint} {r.successes}/{r.trials}" for r in scores.itertuples()) + ")", file=sys.stderr)
    return {"checkpoint": chosen, "scores": scores}


@hydra.main(version_base="1.3", config_path="../../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage("validate", lambda: validate_from_config(cfg))


if __name__ == "__main__":
    main()
