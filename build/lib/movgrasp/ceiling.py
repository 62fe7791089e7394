"""Stage ``ceiling``: the twin's ideal controller over the ``generalisation`` grid (the ceiling).

Runs :class:`movgrasp.rollout.policy_sources.IdealPolicy` (ground truth from the simulator's
state, never the camera) through the evaluate stage's library entry
(:func:`movgrasp.rollout.evaluation.evaluate_policy`) on the tasks ``ceiling.tasks`` of ``eval``,
with eval's trial seeds, and writes ``<paths.results>/ceiling/`` as ``evaluate`` writes a run's
folder (``trials.csv`` with method and model ``ideal``, ``metrics.json``, ``videos/``,
``rollouts/``)::

    python -m movgrasp.ceiling --config-dir . --config-name params hydra.run.dir=. \\
        hydra.output_subdir=null hydra/job_logging=disabled hydra/hydra_logging=disabled
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from movgrasp.stage import output_root, run_stage
from movgrasp.vocabulary import CEILING_DIR, IDEAL


def ceiling_from_config(cfg: DictConfig) -> dict[str, Any]:
    from movgrasp.errors import ConfigError
    from movgrasp.rollout.eval_config import RunInfo, eval_config_from_mapping
    from movgrasp.rollout.evaluation import evaluate_policy
    from movgrasp.rollout.policy_sources import IdealPolicy
    from movgrasp.world import WorldConfig

    c = OmegaConf.to_container(cfg, resolve=True)
    values = c.get("ceiling") or {}
    unknown = sorted(set(values) - {"tasks"})
    if unknown:
        raise ConfigError(f"ceiling.{unknown[0]}: unknown key (allowed: tasks)")
    tasks = values.get("tasks")
    raw_eval = dict(c.get("eval") or {})
    raw_eval.pop("checkpoint", None)  # no checkpoint: the controller is the world's
    raw_eval["run_tasks"] = tasks
    world = WorldConfig.from_dict(c.get("world") or {})
    try:
        eval_cfg = eval_config_from_mapping(raw_eval, world=world)
    except ConfigError as exc:  # the task list came from ceiling.tasks
        raise ConfigError(str(exc).replace("eval.run_tasks", "ceiling.tasks")) from None
    results = (c.get("paths") or {}).get("results")
    if not isinstance(results, str):
        raise ConfigError("paths.results: missing (a folder path)")
    out_dir = Path(output_root(results)) / CEILING_DIR
    start = time.perf_counter()
    result = evaluate_policy(None, out_dir, eval_cfg, world, RunInfo(IDEAL, IDEAL, 0), policy_factory=IdealPolicy)
    overall = result.metrics["overall"]
    print(f"movgrasp ceiling: {out_dir}: {overall['successes']}/{overall['trials']} trials succeeded "
          f"in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return result.metrics


@hydra.main(version_base="1.3", config_path="../../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage("ceiling", lambda: ceiling_from_config(cfg))


if __name__ == "__main__":
    main()
