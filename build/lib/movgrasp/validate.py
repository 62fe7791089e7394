"""Stage ``validate``: choose one run's checkpoint by closed loop (robomimic selects by rollouts).

Every candidate checkpoint of ``<paths.models>/<method>-<model>-s<seed>/`` (``best``, the
saved epochs from ``validation.from_fraction`` of training on, ``last``; see
:mod:`movgrasp.rollout.checkpoint_choice`) runs the Table I grid with
``validation.trials`` trials per (condition, lane) and trial seeds from
``validation.seed_base`` (200000+, apart from Table I's 100000+), so the choice never sees a
Table I trial. A chunked run then runs the chosen checkpoint at each run-time
``chunk_decay`` of ``validation.chunk_decays`` on the same trials, and keeps the value that
grasps most (the trained value unless another one beats it). The chosen checkpoint, with the
chosen value in its model config, is written to ``validated.ckpt``, which the ``evaluate``
stage loads (``eval.checkpoint=validated``). Writes ``<paths.results>/validation/<run>/``:
``checkpoints.csv`` (every candidate's score), ``trials.csv`` and ``metrics.json`` (the chosen
candidate's, from which the report chooses among seeds), and ``candidates/<checkpoint>/``
(``candidates/<checkpoint>-decay<d>/`` at another ``chunk_decay``, with its copy of the
checkpoint in ``models/``)::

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

from movgrasp.stage import output_root, require_paths, require_sim, run_identity, run_stage


@dataclasses.dataclass(frozen=True)
class ValidationSettings:
    """``validation.*`` (conf/validation/default.yaml)."""

    seed_base: int
    trials: int
    from_fraction: float = 1.0
    chunk_decays: tuple[float, ...] = ()


def _validation_settings(c: dict[str, Any]) -> ValidationSettings:
    import math

    from movgrasp.configs import config_from_mapping
    from movgrasp.errors import ConfigError

    v = config_from_mapping(ValidationSettings, c.get("validation") or {}, "validation")
    if v.seed_base < 0:
        raise ConfigError(f"validation.seed_base: {v.seed_base} must be >= 0")
    if v.trials < 1:
        raise ConfigError(f"validation.trials: {v.trials} must be >= 1")
    if not 0.0 <= v.from_fraction <= 1.0:
        raise ConfigError(f"validation.from_fraction: {v.from_fraction} must lie in [0, 1]")
    if not all(math.isfinite(d) for d in v.chunk_decays) or len(set(v.chunk_decays)) != len(v.chunk_decays):
        raise ConfigError(f"validation.chunk_decays: {list(v.chunk_decays)} must be distinct finite numbers")
    return v


def validate_from_config(cfg: DictConfig) -> dict[str, Any]:
    """Evaluate every candidate checkpoint of the configured run, keep the best as ``validated.ckpt``."""
    import pandas as pd

    from movgrasp.evaluate import evaluate_from_config
    from movgrasp.io import atomic_path, write_json
    from movgrasp.models.checkpoint import checkpoint_file, load_checkpoint, save_with_chunk_decay
    from movgrasp.rollout.checkpoint_choice import (candidate_checkpoints, candidate_folder, checkpoint_epochs, choose,
                                                    write_choice)
    from movgrasp.vocabulary import run_name

    c = OmegaConf.to_container(cfg, resolve=True)
    settings = _validation_settings(c)
    paths = require_paths(c, "models", "results")
    require_sim(c, "validate")
    run = run_name(*run_identity(c))
    run_dir = Path(paths["models"]) / run
    out = Path(output_root(paths["results"])) / "validation" / run

    def evaluate(name: str, models: Path, folder: str) -> dict[str, Any]:
        sub = OmegaConf.create(c)
        OmegaConf.update(sub, "paths.models", str(models))
        OmegaConf.update(sub, "eval.checkpoint", name)
        OmegaConf.update(sub, "eval.seed_base", settings.seed_base)
        OmegaConf.update(sub, "eval.run_tasks", ["table1"])
        OmegaConf.update(sub, "eval.tasks.table1.trials", settings.trials)
        OmegaConf.update(sub, "eval.record_images", False)
        return evaluate_from_config(sub, out_dir=out / "candidates" / folder)["overall"]

    names = candidate_checkpoints(run_dir, settings.from_fraction)
    model_config = load_checkpoint(checkpoint_file(run_dir, "last")).model_config
    trained = float(model_config.chunk_decay)
    rows = []
    for name in names:
        overall = evaluate(name, Path(paths["models"]), name)
        rows.append({"checkpoint": name, "chunk_decay": trained, "epochs": checkpoint_epochs(run_dir, name),
                     "successes": int(overall["successes"]), "trials": int(overall["trials"])})
    scores = choose(pd.DataFrame(rows))
    best = int(scores.index[scores["chosen"]][0])
    chosen, source = str(scores.loc[best, "checkpoint"]), None
    decays = [d for d in settings.chunk_decays if d != trained] if model_config.chunk > 1 else []
    if decays:  # the chosen checkpoint at the other run-time weights of its overlapping predictions
        for decay in decays:
            folder = out / "candidates" / candidate_folder(chosen, decay, trained)
            save_with_chunk_decay(checkpoint_file(run_dir, chosen), checkpoint_file(folder / "models" / run, "validated"),
                                  decay)
            overall = evaluate("validated", folder / "models", folder.name)
            rows.append({**rows[best], "chunk_decay": decay, "successes": int(overall["successes"]),
                         "trials": int(overall["trials"])})
        scores = choose(pd.DataFrame(rows), among=[best, *range(len(names), len(rows))])
    decay = float(scores.loc[scores["chosen"], "chunk_decay"].iloc[0])
    folder = out / "candidates" / candidate_folder(chosen, decay, trained)
    if decay != trained:
        source = checkpoint_file(folder / "models" / run, "validated")
    write_choice(run_dir, scores, out / "checkpoints.csv", source)
    metrics = json.loads((folder / "metrics.json").read_text())
    write_json(out / "metrics.json", {"checkpoint": chosen, "chunk_decay": decay, **metrics})
    with atomic_path(out / "trials.csv") as tmp:  # last: its presence means the stage is complete
        shutil.copyfile(folder / "trials.csv", tmp)
    print(f"movgrasp validate: {run}: chose {folder.name} ("
          + ", ".join(f"{candidate_folder(r.checkpoint, r.chunk_decay, trained)} {r.successes}/{r.trials}"
                      for r in scores.itertuples()) + ")", file=sys.stderr)
    return {"checkpoint": chosen, "chunk_decay": decay, "scores": scores}


@hydra.main(version_base="1.3", config_path="../../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage("validate", lambda: validate_from_config(cfg))


if __name__ == "__main__":
    main()
