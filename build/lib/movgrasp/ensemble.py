"""Stage ``ensemble``: several validated runs of one method and model as one policy.

``ensembles.<name>`` (set by the experiment: ``conf/experiment/paper.yaml``) lists runs of
``runs``, all of one method and model kind. Each member's ``validated.ckpt`` (the validate
stage's choice) is loaded and the members are stepped together
(:mod:`movgrasp.seed_ensemble`: arm commands averaged, the gripper closed by majority). The
stage runs the ensemble on

- the validation trials: the Table I grid with ``validation.trials`` trials per (condition,
  lane) from ``validation.seed_base`` on, as the validate stage scores each run's candidates
  -> ``<paths.ensembles>/<name>/validation/``;
- the Table I trials of ``eval`` -> ``<paths.ensembles>/<name>/table1/``.

Both folders are written as the evaluate stage writes a run (``trials.csv`` with ``seed`` -1).
The report chooses per (method, model) among the seeds and the ensemble by the validation
successes, so no choice sees a Table I trial::

    python -m movgrasp.ensemble --config-dir . --config-name params hydra.run.dir=. \\
        hydra.output_subdir=null hydra/job_logging=disabled hydra/hydra_logging=disabled \\
        ensemble=proposed-tdnn

An interrupted stage continues where it stopped when started again (its evaluations resume).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from movgrasp.seed_ensemble import ENSEMBLE_PARTS
from movgrasp.stage import output_root, require_paths, require_sim, run_stage


def ensemble_members(c: dict[str, Any]) -> tuple[str, list[str]]:
    """The configured ensemble's name and member runs, each checked (ConfigError naming the key)."""
    from movgrasp.errors import ConfigError

    ensembles = c.get("ensembles") or {}
    name = c.get("ensemble")
    if not isinstance(name, str) or name not in ensembles:
        raise ConfigError(f"ensemble: {name!r} is not a key of ensembles ({', '.join(ensembles) or 'none configured'})")
    members = ensembles[name]
    if not isinstance(members, list) or len(members) < 2 or len(set(map(str, members))) != len(members):
        raise ConfigError(f"ensembles.{name}: must list at least two distinct runs, got {members!r}")
    runs = c.get("runs") or {}
    unknown = [m for m in members if m not in runs]
    if unknown:
        raise ConfigError(f"ensembles.{name}: {', '.join(map(str, unknown))} not among runs ({', '.join(runs)})")
    kinds = sorted({(str(runs[m].get("method")), str(runs[m].get("model"))) for m in members})
    if len(kinds) > 1:
        raise ConfigError(f"ensembles.{name}: members of one method and model only, got "
                          + ", ".join(f"{m}-{k}" for m, k in kinds))
    return name, list(members)


def ensemble_from_config(cfg: DictConfig) -> dict[str, Any]:
    """Run the configured ensemble on the validation and the Table I trials; returns their metrics."""
    from tqdm import tqdm

    from movgrasp.errors import ConfigError
    from movgrasp.models.checkpoint import checkpoint_file
    from movgrasp.rollout.eval_config import eval_config_from_mapping
    from movgrasp.rollout.grid import build_trials, for_model
    from movgrasp.seed_ensemble import evaluate_ensemble
    from movgrasp.validate import _validation_settings
    from movgrasp.world import WorldConfig

    c = OmegaConf.to_container(cfg, resolve=True)
    name, members = ensemble_members(c)
    settings = _validation_settings(c)
    paths = require_paths(c, "models", "ensembles")
    require_sim(c, "ensemble")
    model = str(c["runs"][members[0]]["model"])
    checkpoints = [checkpoint_file(Path(paths["models"]) / m, "validated") for m in members]
    world = WorldConfig.from_dict(c.get("world") or {})
    raw = dict(c.get("eval") or {})
    raw.pop("checkpoint", None)
    if "table1" not in (raw.get("tasks") or {}):
        raise ConfigError("eval.tasks: no table1 task (the ensemble runs the Table I grid)")
    raw.update(run_tasks=["table1"], record_images=False)
    table1 = raw["tasks"]["table1"]
    raws = {"validation": {**raw, "seed_base": settings.seed_base,
                           "tasks": {**raw["tasks"], "table1": {**table1, "trials": settings.trials}}},
            "table1": raw}
    cfgs = {}
    for part in ENSEMBLE_PARTS:  # every part's config checked before any trial runs
        eval_cfg = eval_config_from_mapping(raws[part], world=world)
        cfgs[part] = dataclasses.replace(eval_cfg, grid=for_model(eval_cfg.grid, model, list(c.get("models") or {}) or None))
    out = Path(output_root(paths["ensembles"])) / name
    metrics: dict[str, Any] = {}
    for part in ENSEMBLE_PARTS:
        total = len(build_trials(cfgs[part].grid))
        start = time.perf_counter()
        bars: list[Any] = []

        def progress(n: int, part: str = part, total: int = total) -> None:
            if not bars:  # the bar appears once the inputs are checked
                bars.append(tqdm(total=total, desc=f"ensemble {name} {part}", unit="trial", file=sys.stderr,
                                 dynamic_ncols=True))
            bars[0].update(n)

        try:
            result = evaluate_ensemble(checkpoints, out / part, cfgs[part], world, progress=progress)
        finally:
            for bar in bars:
                bar.close()
        overall = result.metrics["overall"]
        metrics[part] = overall
        print(f"movgrasp ensemble: {name} ({' + '.join(members)}) {part}: {overall['successes']}/{overall['trials']} "
              f"trials succeeded in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return metrics


@hydra.main(version_base="1.3", config_path="../../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage("ensemble", lambda: ensemble_from_config(cfg))


if __name__ == "__main__":
    main()
