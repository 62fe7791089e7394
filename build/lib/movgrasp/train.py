"""Stage ``train``: fit one (method, model, seed) run (paper section III-B).

Reads ``<paths.datasets>/<method>.npz`` (training) and ``<paths.datasets>/<train.val_dataset>.npz``
(validation), trains ``models.<model>`` with ``train`` and ``trainer`` settings, and writes
``<paths.models>/<method>-<model>-s<seed>/`` with ``last.ckpt``, ``best.ckpt``,
``metrics.csv`` and ``metrics.json``. The metrics hold, besides the losses (teacher-forced
and free-running), the attention figures of ``best.ckpt`` on the slow demonstrations in
``teach.slow_dir`` (:func:`movgrasp.analysis.attention.attention_metrics`), the screen
that costs no closed loop::

    python -m movgrasp.train --config-dir . --config-name params hydra.run.dir=. \\
        hydra.output_subdir=null hydra/job_logging=disabled hydra/hydra_logging=disabled \\
        method=proposed model=lstm seed=0
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from movgrasp.stage import output_root, run_identity, run_stage



def train_from_config(cfg: DictConfig) -> dict[str, Any]:
    """Parse the composed config into dataclasses and call :func:`train_model`."""
    from movgrasp.errors import ConfigError
    from movgrasp.models.lightning_module import train_config_from_mapping, trainer_config_from_mapping
    from movgrasp.models.training import train_model
    from movgrasp.models.networks import model_config_from_mapping
    from movgrasp.vocabulary import run_name

    for logger in ("pytorch_lightning", "lightning_fabric", "lightning"):
        logging.getLogger(logger).setLevel(logging.WARNING)  # no banners or tips on the stage's stderr
    c = OmegaConf.to_container(cfg, resolve=True)
    method, model, seed = run_identity(c)
    catalogue = c.get("models") or {}
    if model not in catalogue:
        raise ConfigError(f"model: {model!r} is not in models (known: {', '.join(sorted(catalogue)) or 'none'})")
    model_cfg = model_config_from_mapping(catalogue[model], f"models.{model}")
    train_values = dict(c.get("train") or {})
    per_method = train_values.pop("per_method", None) or {}
    if not isinstance(per_method, dict) or not all(isinstance(v, dict) for v in per_method.values()):
        raise ConfigError("train.per_method: must map a method name to a mapping of train keys")
    train_values.update(per_method.get(method, {}))
    train_cfg = train_config_from_mapping(train_values)
    trainer_cfg = trainer_config_from_mapping(c.get("trainer", {}))
    paths = c.get("paths") or {}
    for key in ("datasets", "models"):
        if not isinstance(paths.get(key), str):
            raise ConfigError(f"paths.{key}: missing (a folder path)")
    datasets = Path(paths["datasets"])
    out_dir = Path(output_root(paths["models"])) / run_name(method, model, seed)
    start = time.perf_counter()
    metrics = train_model(
        name=model,
        method=method,
        seed=seed,
        model_cfg=model_cfg,
        train_cfg=train_cfg,
        trainer_cfg=trainer_cfg,
        train_path=datasets / f"{method}.npz",
        val_path=datasets / f"{train_cfg.val_dataset}.npz",
        out_dir=out_dir,
        model_key=f"models.{model}",
    )
    attention = _attention(out_dir, (c.get("teach") or {}).get("slow_dir"))
    if attention:
        from movgrasp.io import write_json

        metrics["attention"] = attention
        write_json(out_dir / "metrics.json", metrics)
    print(
        f"movgrasp train: {out_dir}: {metrics['epochs']} epochs in {time.perf_counter() - start:.0f} s, "
        f"train_loss {metrics['train_loss']:.5f}, val_loss {metrics['val_loss']:.5f}",
        file=sys.stderr,
    )
    return metrics


def _attention(run_dir: Path, slow_dir: Any) -> dict[str, Any]:
    """Attention figures of the run's best checkpoint on the slow demonstrations (none without them)."""
    from movgrasp.analysis.attention import attention_metrics
    from movgrasp.data.episode import read_episode
    from movgrasp.models import Policy

    files = sorted(Path(slow_dir).glob("*.npz")) if isinstance(slow_dir, str) and Path(slow_dir).is_dir() else []
    checkpoint = run_dir / "best.ckpt" if (run_dir / "best.ckpt").is_file() else run_dir / "last.ckpt"
    if not files:
        return {}
    policy = Policy.from_checkpoint(checkpoint)
    episodes = {f.stem: read_episode(f) for f in files}
    return attention_metrics(policy, {k: (e.images, e.joints) for k, e in episodes.items()})


@hydra.main(version_base="1.3", config_path="../../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    run_stage("train", lambda: train_from_config(cfg))


if __name__ == "__main__":
    main()
