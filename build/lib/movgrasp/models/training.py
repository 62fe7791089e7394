"""Training entry point: :func:`train_model` (paper section III-B), with resumption from ``last.ckpt``."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytorch_lightning as pl
import torch
from pytorch_lightning.loggers import CSVLogger
from pytorch_lightning.utilities.exceptions import SIGTERMException

from movgrasp.errors import CheckpointError, ConfigError
from movgrasp.io import write_csv, write_json
from movgrasp.models.callbacks import AtomicCheckpointIO, BestCheckpoint, EpochSnapshots, LastCheckpoint
from movgrasp.models.checkpoint import SNAPSHOT_DIR, JointNormalizer, load_checkpoint
from movgrasp.models.datamodule import SequenceDataModule, fit_normalizer, read_training_dataset
from movgrasp.models.lightning_module import (
    MotionLightningModule,
    TrainConfig,
    TrainerConfig,
    TrainingDivergedError,
    TrainingInterruptedError,
)
from movgrasp.models.networks import ModelConfig
from movgrasp.models.pretrain import pretrain_encoder


# --------------------------------------------------------------------------- entry point


def _check_resume(last: Path, model_cfg: ModelConfig, train_cfg: TrainConfig, normalizer: JointNormalizer, method: str) -> None:
    """Refuse to continue from a ``last.ckpt`` made with another model, data or settings."""
    ckpt = load_checkpoint(last, expected_kind=model_cfg.kind)
    if ckpt.model_config != model_cfg:
        raise CheckpointError(f"{last}: key 'movgrasp.model_config' differs from the configured model; delete {last.parent} to retrain")
    if ckpt.method != method:
        raise CheckpointError(f"{last}: key 'movgrasp.method' is {ckpt.method!r}, this run trains {method!r}")
    same = np.array_equal(ckpt.normalizer.lower, normalizer.lower) and np.array_equal(ckpt.normalizer.upper, normalizer.upper)
    if not same:
        raise CheckpointError(f"{last}: key 'movgrasp.normalization' differs: the training data changed; delete {last.parent} to retrain")
    if ckpt.joint_input != train_cfg.joint_input:
        raise CheckpointError(f"{last}: key 'movgrasp.joint_input' is {ckpt.joint_input!r}, train.joint_input is {train_cfg.joint_input!r}")


def _read_csv_rows(path: Path) -> list[dict[str, str]]:
    import csv

    if not path.is_file():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def train_model(
    *,
    name: str,
    method: str,
    seed: int,
    model_cfg: ModelConfig,
    train_cfg: TrainConfig,
    trainer_cfg: TrainerConfig,
    train_path: str | Path,
    val_path: str | Path,
    out_dir: str | Path,
    model_key: str | None = None,
) -> dict[str, Any]:
    """Train one (method, model, seed) run into ``out_dir``; return the final metrics.

    Writes ``last.ckpt`` and ``best.ckpt`` (lowest validation loss), ``metrics.csv``
    (per-epoch ``train_loss``, ``val_loss``) and ``metrics.json`` (final clean train
    and validation loss, best validation loss and its epoch). With ``train.resume``
    an existing ``last.ckpt`` is continued from.
    """
    model_key = model_key or f"models.{name}"
    model_cfg.validate(model_key)
    train_cfg.validate()
    out_dir = Path(out_dir)
    torch.set_flush_denormal(True)
    if train_cfg.num_threads > 0:
        torch.set_num_threads(train_cfg.num_threads)
    train_ds = read_training_dataset(Path(train_path), model_cfg, model_key)
    val_ds = read_training_dataset(Path(val_path), model_cfg, model_key)
    normalizer = fit_normalizer(train_ds, train_cfg)

    last = out_dir / "last.ckpt"
    ckpt_path = None
    if train_cfg.resume and last.is_file():
        _check_resume(last, model_cfg, train_cfg, normalizer, method)
        ckpt_path = str(last)
    previous_rows = _read_csv_rows(out_dir / "metrics.csv") if ckpt_path else []

    pl.seed_everything(seed, workers=True, verbose=False)
    module = MotionLightningModule(model_cfg, train_cfg, normalizer, name=name, method=method, seed=seed, out_dir=out_dir)
    pretrain_metrics: dict[str, float] = {}
    if train_cfg.pretrain.steps > 0 and not any(p.requires_grad for p in module.model.encoder.parameters()):
        raise ConfigError(f"train.pretrain.steps: {train_cfg.pretrain.steps}, but the {model_cfg.encoder.kind} encoder "
                          f"has no weights to pre-train (set 0)")
    if train_cfg.object_keypoint_weight > 0 and model_cfg.encoder.kind != "keypoint":
        raise ConfigError(f"train.object_keypoint_weight: {train_cfg.object_keypoint_weight}, but the "
                          f"{model_cfg.encoder.kind} encoder has no keypoints (needs encoder.kind keypoint, or set 0)")
    if train_cfg.pretrain.steps > 0 and ckpt_path is None:  # a resumed run has its encoder in last.ckpt
        pretrain_metrics = pretrain_encoder(
            module.model.encoder, model_cfg.encoder, train_ds.frames, train_cfg.pretrain, seed,
            model_cfg.image_height, model_cfg.image_width,
        )
    if train_cfg.pretrain.freeze:
        module.model.encoder.requires_grad_(False)
    datamodule = SequenceDataModule(train_ds, val_ds, train_cfg)
    checkpoints = BestCheckpoint(
        dirpath=out_dir,
        filename="best",
        monitor="val_loss",
        mode="min",
        save_top_k=1,
        save_last=False,  # Lightning 2.6 writes `last` only when `best` improves: see LastCheckpoint
        every_n_epochs=train_cfg.checkpoint_every_n_epochs,
        enable_version_counter=False,
        auto_insert_metric_name=False,
    )
    callbacks: list[pl.Callback] = [checkpoints, LastCheckpoint(out_dir / "last.ckpt", train_cfg.checkpoint_every_n_epochs)]
    callbacks.append(EpochSnapshots(out_dir / SNAPSHOT_DIR, train_cfg.snapshot_every_n_epochs))
    trainer = pl.Trainer(
        accelerator=trainer_cfg.accelerator,
        devices=trainer_cfg.devices,
        strategy=trainer_cfg.strategy,
        num_nodes=trainer_cfg.num_nodes,
        precision=trainer_cfg.precision,
        deterministic=trainer_cfg.deterministic,
        max_epochs=train_cfg.max_epochs,
        check_val_every_n_epoch=trainer_cfg.check_val_every_n_epoch,
        log_every_n_steps=trainer_cfg.log_every_n_steps,
        enable_progress_bar=trainer_cfg.enable_progress_bar,
        enable_model_summary=False,
        num_sanity_val_steps=0,
        gradient_clip_val=train_cfg.gradient_clip_val or None,
        logger=CSVLogger(str(out_dir), name="", version=""),
        callbacks=callbacks,
        plugins=[AtomicCheckpointIO()],
        default_root_dir=str(out_dir),
    )
    interrupted = False
    try:
        with warnings.catch_warnings():
            # Resuming writes into the run's own folder on purpose; the pytree notice is Lightning's own.
            warnings.filterwarnings("ignore", message=r".*exists and is not empty.*")
            warnings.filterwarnings("ignore", message=r".*LeafSpec.*")
            trainer.fit(module, datamodule=datamodule, ckpt_path=ckpt_path, weights_only=True)
    except SIGTERMException:  # a SystemExit without a code: the stage would exit 0 unfinished
        interrupted = True
    finally:
        if trainer.is_global_zero:
            _merge_metrics_csv(out_dir / "metrics.csv", previous_rows, start_epoch=_resumed_epoch(ckpt_path))
    if interrupted or trainer.received_sigterm:  # Lightning stops cleanly on SIGTERM; the run is not finished
        raise TrainingInterruptedError(
            f"{out_dir}: training stopped by SIGTERM after {int(trainer.current_epoch)} of {train_cfg.max_epochs} epochs; "
            f"{last} holds the last epoch: run the stage again to resume"
        )
    metrics = {
        "train_loss": module.dataset_loss(train_ds),
        "val_loss": module.dataset_loss(val_ds),
        "val_free_loss": module.dataset_loss(val_ds, free_running=True),
        **pretrain_metrics,
        # After ddp_spawn this process's trainer has no loop state: count from what rank 0 wrote.
        "epochs": load_checkpoint(last).epoch + 1,
    }
    best = Path(checkpoints.best_model_path) if checkpoints.best_model_path else None
    if best is not None and best.is_file():
        score = checkpoints.best_model_score
        if score is None:  # ddp_spawn sends back best_model_path only: the score is in the file's callback state
            score = torch.load(best, map_location="cpu", weights_only=True)["callbacks"][checkpoints.state_key]["best_model_score"]
        metrics["best_val_loss"] = float(score)
        metrics["best_epoch"] = load_checkpoint(best).epoch
    for key, value in metrics.items():
        if isinstance(value, float) and not math.isfinite(value):
            raise TrainingDivergedError(f"{out_dir}: final {key} is {value}")
    if trainer.is_global_zero:
        write_json(out_dir / "metrics.json", metrics)
    return metrics


def _resumed_epoch(ckpt_path: str | None) -> int | None:
    if ckpt_path is None:
        return None
    return int(torch.load(ckpt_path, map_location="cpu", weights_only=True)["epoch"])


def _merge_metrics_csv(path: Path, previous: list[dict[str, str]], start_epoch: int | None) -> None:
    """Rewrite ``metrics.csv`` atomically, keeping the epochs before a resume.

    Lightning's CSV logger starts a fresh file when a run resumes; the rows of the
    epochs the checkpoint already covers are put back in front.
    """
    import pandas as pd

    current = _read_csv_rows(path)
    if start_epoch is not None:
        previous = [r for r in previous if r.get("epoch", "") != "" and int(float(r["epoch"])) <= start_epoch]
    else:
        previous = []
    rows = previous + current
    if not rows:
        return
    frame = pd.DataFrame(rows).replace("", np.nan)
    frame["epoch"] = frame["epoch"].astype(float).astype(int)
    # Lightning writes training and validation metrics of an epoch on separate rows: one row per epoch.
    frame = frame.groupby("epoch", sort=True).first().reset_index()
    columns = ["epoch", "step"] + sorted(c for c in frame.columns if c not in ("epoch", "step"))
    frame = frame[[c for c in columns if c in frame.columns]]
    frame["step"] = frame["step"].astype(float).astype(int)
    write_csv(path, frame)


__all__ = [
    "train_model",
]
