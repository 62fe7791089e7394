"""Stage ``evaluate``: closed-loop evaluation of one trained run in the twin (paper section V).

Reads checkpoint ``eval.checkpoint`` of (method, model, seed) from
``<paths.models>/<method>-<model>-s<seed>/``: ``best`` or ``last`` (the ``train`` stage's),
``epoch-<n>`` (a saved epoch) or ``validated`` (the ``validate`` stage's choice, which the
pipeline evaluates: ``dvc.yaml`` passes ``eval.checkpoint=validated``). It runs the configured
tasks (``conf/eval/default.yaml``; a task listing ``models`` only for runs of those model kinds) and writes ``<paths.results>/<method>-<model>-s<seed>/``
with ``trials.csv``, ``metrics.json``, ``videos/`` and ``rollouts/``::

    python -m movgrasp.evaluate --config-dir . --config-name params hydra.run.dir=. \\
        hydra.output_subdir=null hydra/job_logging=disabled hydra/hydra_logging=disabled \\
        method=proposed model=lstm seed=0

An interrupted run continues where it stopped when started again (same config).

``robot=hardware`` (``robot.backend: hardware``) runs the same trials on the real arm
(:class:`movgrasp.robot.hardware_env.HardwareGraspEnv`): one trial at a time in this
process, the operator setting up and judging each trial at the terminal; rows have
``backend`` = ``hardware``. Write them beside the twin's results::

    python -m movgrasp.evaluate robot=hardware paths.results=results/hardware eval.checkpoint=validated method=proposed model=lstm seed=0
"""

from __future__ import annotations

import contextlib
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from movgrasp.stage import output_root, require_paths, run_identity, run_stage

BACKENDS = ("sim", "hardware")



def evaluate_from_config(cfg: DictConfig, operator: Any = None, out_dir: Path | None = None) -> dict[str, Any]:
    """Parse the composed config into dataclasses and call :func:`evaluate_policy`.

    ``operator`` replaces the terminal operator of the hardware backend
    (a :class:`movgrasp.robot.hardware_env.TrialOperator`); ``out_dir`` the folder
    ``<paths.results>/<run>`` (the validate stage's candidates).
    """
    from tqdm import tqdm

    from movgrasp.errors import ConfigError
    from movgrasp.models.checkpoint import checkpoint_file
    from movgrasp.rollout.eval_config import RunInfo, eval_config_from_mapping
    from movgrasp.rollout.evaluation import evaluate_policy
    from movgrasp.rollout.grid import build_trials, for_model
    from movgrasp.world import WorldConfig

    c = OmegaConf.to_container(cfg, resolve=True)
    method, model, seed = run_identity(c)
    raw_eval = dict(c.get("eval") or {})
    which = raw_eval.pop("checkpoint", "best")
    world = WorldConfig.from_dict(c.get("world") or {})
    eval_cfg = eval_config_from_mapping(raw_eval, world=world)
    paths = require_paths(c, "models", "results")
    run = RunInfo(method=method, model=model, seed=seed)
    # Tasks with `models` run only for those model kinds (generalisation: lstm runs).
    eval_cfg = dataclasses.replace(eval_cfg, grid=for_model(eval_cfg.grid, model, list(c.get("models") or {}) or None))
    backend = (c.get("robot") or {}).get("backend", "sim")
    if backend not in BACKENDS:
        raise ConfigError(f"robot.backend: {backend!r} (allowed: {', '.join(BACKENDS)})")
    hooks: dict[str, Any] = {}
    guard: Any = contextlib.nullcontext()
    if backend == "hardware":
        from movgrasp.robot.realtime import sigterm_exits

        eval_cfg, run, hooks = _hardware_backend(c["robot"], eval_cfg, run, operator)
        guard = sigterm_exits()  # SIGTERM unwinds like Ctrl-C: torque off, then exit 143
    checkpoint = checkpoint_file(Path(paths["models"]) / run.name, which)
    out_dir = out_dir or Path(output_root(paths["results"])) / run.name
    total = len(build_trials(eval_cfg.grid))
    start = time.perf_counter()
    bars: list[Any] = []

    def progress(n: int) -> None:
        # The bar appears once the inputs are checked, so a bad input prints one line only.
        if not bars:
            bars.append(tqdm(total=total, desc=f"evaluate {run.name}", unit="trial", file=sys.stderr, dynamic_ncols=True))
        bars[0].update(n)

    try:
        with guard:
            result = evaluate_policy(checkpoint, out_dir, eval_cfg, world, run, progress=progress, **hooks)
    finally:
        for bar in bars:
            bar.close()
    overall = result.metrics["overall"]
    print(
        f"movgrasp evaluate: {out_dir}: {overall['successes']}/{overall['trials']} trials succeeded "
        f"in {time.perf_counter() - start:.0f} s ({result.batches_resumed} of "
        f"{result.batches_run + result.batches_resumed} batches resumed)",
        file=sys.stderr,
    )
    return result.metrics


def _hardware_backend(robot: dict, eval_cfg: Any, run: Any, operator: Any) -> tuple[Any, Any, dict[str, Any]]:
    """``robot.backend=hardware``: the real arm's env and reset options, one trial at a time."""
    import dataclasses

    from movgrasp.robot.hardware import HardwareEnvFactory, hardware_config_from_dict
    from movgrasp.rollout.backends import hardware_arm_facts, hardware_reset_options
    from movgrasp.rollout.vector import VectorConfig

    hardware = hardware_config_from_dict(robot)
    one_at_a_time = VectorConfig(workers=0, batch_size=1, torch_threads=eval_cfg.vector.torch_threads)
    hooks = {
        "env_factory": HardwareEnvFactory(hardware, operator),
        "reset_options": hardware_reset_options,
        "arm_facts": hardware_arm_facts,
    }
    return dataclasses.replace(eval_cfg, vector=one_at_a_time), dataclasses.replace(run, backend="hardware"), hooks


@hydra.main(version_base="1.3", config_path="../../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage("evaluate", lambda: evaluate_from_config(cfg))


if __name__ == "__main__":
    main()
