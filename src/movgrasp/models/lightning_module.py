"""Training: LightningModule, LightningDataModule and :func:`train_model` (paper section III-B).

The model is trained to predict the next joint command from the current observation:
given (i_t, a_t) it predicts commands[t], the command sent after observing step t
(``movgrasp.data.episode``). Loss: MSE on the real (masked) steps in normalised joint
units, optionally plus an EIPL-style next-frame loss (off in the paper config). Adam,
full-sequence back-propagation through time, full batch by default.

What the paper leaves open and matters in closed loop is configurable here: Gaussian noise on the joint and image inputs, feeding
back the model's own prediction (EIPL's ``input_param``), and which joint signal the
model reads as a_t (measured joints, or the previous command: servo lag does not
compress when a demonstration is down-sampled, the command does).

Speed: every unique source frame of a batch is encoded once per optimisation step and
its features are gathered for all sequences that show it (augmentation only
re-indexes frames); denormal floats are flushed (spatial softmax produces them and
makes CPU training several times slower).
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytorch_lightning as pl
import torch
import torch.nn.functional as F
from pytorch_lightning.callbacks import ModelCheckpoint
from pytorch_lightning.loggers import CSVLogger
from pytorch_lightning.plugins.io import TorchCheckpointIO
from pytorch_lightning.utilities.exceptions import SIGTERMException
from torch.utils.data import DataLoader, Dataset

from movgrasp.data.dataset import SequenceDataset, load_dataset
from movgrasp.errors import CheckpointError, ConfigError, DataFormatError, MovgraspError, UpstreamMissingError
from movgrasp.io import atomic_path, write_csv, write_json
from movgrasp.models.checkpoint import (
    JOINT_INPUTS,
    META_KEY,
    JointNormalizer,
    checkpoint_meta,
    load_checkpoint,
)
from movgrasp.models.encoders import image_input
from movgrasp.models.policies import MIXING_MODES, ModelConfig, build_model, config_from_mapping
from movgrasp.models.pretrain import PretrainConfig, pretrain_encoder


#: Checkpoint entry holding the random generators' state (for bit-exact resumption).
RNG_KEY = "movgrasp_rng"


def _rng_state(device: torch.device) -> torch.Tensor:
    if device.type == "cuda":
        return torch.cuda.get_rng_state(device)
    return torch.get_rng_state()


class TrainingInterruptedError(MovgraspError):
    """Training was stopped by a signal before ``max_epochs``; ``last.ckpt`` resumes it."""


class TrainingDivergedError(MovgraspError):
    """The loss or a gradient became NaN or infinite; training stopped."""


@dataclass
class TrainConfig:
    """Training settings (``train`` in the config)."""

    max_epochs: int = 600  # full-batch epochs = optimisation steps; ~2-3 min for 27x140 on 2 CPU cores
    lr: float = 1e-3  # Adam learning rate (EIPL's default)
    weight_decay: float = 0.0
    batch_size: int = 0  # sequences per optimisation step; 0 = all (full batch)
    gradient_clip_val: float = 0.0  # clip the gradient norm to this; 0 = off
    # Gaussian input noise. Joints in normalised units (the range below): EIPL uses 0.1;
    # in closed loop 0.1 lets the arm drift away from home while waiting, 0.3 keeps it.
    joint_noise_std: float = 0.3
    image_noise_std: float = 0.02  # on images scaled to [0, 1] (EIPL's value)
    # Image noise is drawn per frame and step from a bank of this many Gaussian frames
    # made once (drawing 27x140-frame noise afresh was the largest cost of a CPU step);
    # 0 draws fresh noise every step.
    image_noise_bank: int = 256
    # EIPL's input_param p: from t = 1 the joint input is p * a_t + (1 - p) * â_t, the
    # model's own prediction fed back; 1 = sensor only. 0.5 trains the model for
    # its own closed-loop drift.
    input_mixing: float = 0.5
    input_mixing_mode: str = "blend"  # blend: weighted mean; sample: a_t with probability p, else â_t
    joint_input: str = "measured"  # a_t is the measured joints, or the previous command (previous_command)
    norm_low: float = 0.0  # joints are scaled per joint to [norm_low, norm_high]
    norm_high: float = 1.0
    joint_loss_weight: float = 1.0
    image_loss_weight: float = 0.1  # next-frame loss weight (EIPL 0.1); used only when the model predicts images
    # Key-step weighting (keyframe-focused imitation): training steps whose command the
    # previous commands predict worst (largest second difference: reach onset, stops,
    # closing) weigh 1 + key_step_weight in the joint loss; the rest 1. 0 = off (the paper).
    key_step_weight: float = 0.0
    key_step_quantile: float = 0.9  # steps above this quantile of the batch's second differences are key steps
    val_dataset: str = "test"  # validation set: data/datasets/<val_dataset>.npz
    num_workers: int = 0  # DataLoader workers; pinned because results differ between settings
    # torch CPU threads. Pinned: results differ in the last bits between thread counts,
    # and on a shared 2-core machine 2 threads ran >10x slower than 1 under load.
    num_threads: int = 1  # 0 = torch's default
    resume: bool = True  # continue from <out>/last.ckpt when it exists
    # last.ckpt is written every this many epochs and at the end; best.ckpt is chosen
    # among the same epochs (a checkpoint per 0.2 s epoch would cost ~10 % of training).
    checkpoint_every_n_epochs: int = 10
    # The encoder learned first as an autoencoder of the training frames, optionally kept
    # frozen after (EIPL's two-stage CAE-RNN); steps 0 = end to end, as in the paper.
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)

    def validate(self) -> None:
        k = "train"
        positive = {"max_epochs": self.max_epochs, "lr": self.lr, "checkpoint_every_n_epochs": self.checkpoint_every_n_epochs}
        for name, value in positive.items():
            if not value > 0:
                raise ConfigError(f"{k}.{name}: {value} must be > 0")
        nonneg = {
            "weight_decay": self.weight_decay,
            "batch_size": self.batch_size,
            "gradient_clip_val": self.gradient_clip_val,
            "joint_noise_std": self.joint_noise_std,
            "image_noise_std": self.image_noise_std,
            "image_noise_bank": self.image_noise_bank,
            "joint_loss_weight": self.joint_loss_weight,
            "image_loss_weight": self.image_loss_weight,
            "key_step_weight": self.key_step_weight,
            "num_workers": self.num_workers,
            "num_threads": self.num_threads,
        }
        for name, value in nonneg.items():
            if not value >= 0:
                raise ConfigError(f"{k}.{name}: {value} must be >= 0")
        if not 0.0 < self.key_step_quantile < 1.0:
            raise ConfigError(f"{k}.key_step_quantile: {self.key_step_quantile} must lie in (0, 1)")
        if not 0.0 <= self.input_mixing <= 1.0:
            raise ConfigError(f"{k}.input_mixing: {self.input_mixing} must lie in [0, 1] (1 = sensor only)")
        if self.input_mixing_mode not in MIXING_MODES:
            raise ConfigError(f"{k}.input_mixing_mode: {self.input_mixing_mode!r} (allowed: {', '.join(MIXING_MODES)})")
        if self.joint_input not in JOINT_INPUTS:
            raise ConfigError(f"{k}.joint_input: {self.joint_input!r} (allowed: {', '.join(JOINT_INPUTS)})")
        if not self.norm_high > self.norm_low:
            raise ConfigError(f"{k}.norm_high: {self.norm_high} must be > train.norm_low ({self.norm_low})")
        if not self.val_dataset or "/" in self.val_dataset:
            raise ConfigError(f"{k}.val_dataset: {self.val_dataset!r} must name a dataset (a file stem)")
        self.pretrain.validate(f"{k}.pretrain")


@dataclass
class TrainerConfig:
    """Where and how Lightning runs (``trainer`` in the config: cpu, gpu, ddp)."""

    accelerator: str = "cpu"  # cpu | gpu | auto
    devices: int | str = 1  # number of devices, or "auto"
    strategy: str = "auto"  # auto | ddp | ddp_spawn | ...
    num_nodes: int = 1
    precision: str = "32-true"
    deterministic: bool = True
    check_val_every_n_epoch: int = 1
    log_every_n_steps: int = 1
    enable_progress_bar: bool = False


def train_config_from_mapping(data: Any) -> TrainConfig:
    cfg = config_from_mapping(TrainConfig, data, "train")
    cfg.validate()
    return cfg


def trainer_config_from_mapping(data: Any) -> TrainerConfig:
    cfg = config_from_mapping(TrainerConfig, data, "trainer")
    for name in ("num_nodes", "check_val_every_n_epoch", "log_every_n_steps"):
        if getattr(cfg, name) < 1:
            raise ConfigError(f"trainer.{name}: {getattr(cfg, name)} must be >= 1")
    return cfg


# --------------------------------------------------------------------------- data


def read_training_dataset(path: Path, model_cfg: ModelConfig, model_key: str) -> SequenceDataset:
    """Load a dataset written by ``augment`` and check it fits the model's encoder."""
    if not path.is_file():
        raise UpstreamMissingError(str(path), "augment")
    ds = load_dataset(path)
    if not ds.mask.any():
        raise DataFormatError(f"{path}: key 'mask' has no real step; the dataset is empty")
    image_shape = tuple(int(s) for s in ds.frames.shape[1:])
    if image_shape != model_cfg.image_shape:
        raise ConfigError(
            f"{path}: key 'frames' holds images of {list(image_shape)} but {model_key}.image_height/"
            f"image_width/image_channels configure the encoder for {list(model_cfg.image_shape)}"
        )
    if ds.joints.shape[-1] != model_cfg.joint_dim:
        raise ConfigError(f"{path}: key 'joints' has {ds.joints.shape[-1]} joints but {model_key}.joint_dim is {model_cfg.joint_dim}")
    return ds


class _SequenceIds(Dataset):
    def __init__(self, n: int) -> None:
        self.n = n

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> int:
        return i


class _GatherBatch:
    """Collate: sequence ids -> tensors with each distinct frame once (picklable for workers).

    The batch of the last ids is kept: with the full batch every epoch asks for the same
    sequences, and gathering and scaling the frames again would cost about a tenth of a step.
    """

    def __init__(self, ds: SequenceDataset) -> None:
        self.ds = ds
        self._last: tuple[tuple[int, ...], dict[str, torch.Tensor]] | None = None

    def __call__(self, ids: list[int]) -> dict[str, torch.Tensor]:
        key = tuple(int(i) for i in ids)
        if self._last is not None and self._last[0] == key:
            return dict(self._last[1])
        b = self.ds.batch(ids)
        images = image_input(torch.from_numpy(np.ascontiguousarray(b.frames)))
        batch = {
            # float32 [U, C, H, W] in [0, 1], each distinct frame once (channels-last: see ConvStack)
            "images": images.contiguous(memory_format=torch.channels_last),
            "frame_index": torch.from_numpy(b.frame_index),  # int64 [B, T] row of `images` per step
            "joints": torch.from_numpy(b.joints),  # float32 [B, T, J]
            "commands": torch.from_numpy(b.commands),  # float32 [B, T, J]
            "mask": torch.from_numpy(b.mask),  # bool [B, T]
        }
        self._last = (key, batch)
        return dict(batch)


class SequenceDataModule(pl.LightningDataModule):
    """Training (``<method>.npz``) and validation (``test.npz``) sequences, already loaded."""

    def __init__(self, train: SequenceDataset, val: SequenceDataset, cfg: TrainConfig) -> None:
        super().__init__()
        self.train_set, self.val_set, self.cfg = train, val, cfg

    def _loader(self, ds: SequenceDataset, shuffle: bool) -> DataLoader:
        batch = len(ds) if self.cfg.batch_size == 0 else min(self.cfg.batch_size, len(ds))
        return DataLoader(
            _SequenceIds(len(ds)),
            batch_size=batch,
            shuffle=shuffle and batch < len(ds),
            collate_fn=_GatherBatch(ds),
            num_workers=self.cfg.num_workers,
            persistent_workers=self.cfg.num_workers > 0,
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader(self.train_set, shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader(self.val_set, shuffle=False)


def fit_normalizer(ds: SequenceDataset, cfg: TrainConfig) -> JointNormalizer:
    """Per-joint bounds over the training set's real steps, joints and commands together.

    Inputs (measured joints or previous commands) and targets (commands) share one
    scale, so a prediction can be fed back as an input (``input_mixing``).
    """
    return JointNormalizer.fit([ds.joints, ds.commands], [ds.mask, ds.mask], cfg.norm_low, cfg.norm_high)


def masked_mse(
    prediction: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, step_weight: torch.Tensor | None = None
) -> torch.Tensor:
    """Mean squared error over the steps where ``mask`` is True: [B, T, ...] -> scalar.

    ``step_weight`` [B, T] weighs the steps (a weighted mean over the masked steps).
    """
    per_step = (prediction - target).pow(2).flatten(2).mean(-1)  # [B, T]
    weight = mask.to(per_step.dtype)
    if step_weight is not None:
        weight = weight * step_weight
    return (per_step * weight).sum() / weight.sum().clamp_min(1.0)


def key_step_weights(target: torch.Tensor, mask: torch.Tensor, weight: float, quantile: float) -> torch.Tensor:
    """[B, T] weights: 1 + ``weight`` at the steps whose target the two before predict worst.

    The surprise of step t is |c_t - 2 c_{t-1} + c_{t-2}| (the error of extrapolating the
    previous two commands; normalised units, all joints); steps above the ``quantile`` of
    the real steps' surprises are the key steps (reach onset, stops, the gripper closing).
    """
    second = torch.zeros(target.shape[:2], dtype=target.dtype, device=target.device)
    second[:, 2:] = (target[:, 2:] - 2 * target[:, 1:-1] + target[:, :-2]).norm(dim=-1)
    real = mask.clone()
    real[:, :2] = False
    if not real.any():
        return torch.ones_like(second)
    threshold = torch.quantile(second[real], quantile)
    return 1.0 + weight * ((second > threshold) & real).to(target.dtype)


# --------------------------------------------------------------------------- module


class MotionLightningModule(pl.LightningModule):
    """Trains a :class:`~movgrasp.models.policies.MotionModel`; its checkpoints carry the policy meta."""

    def __init__(
        self,
        model_cfg: ModelConfig,
        train_cfg: TrainConfig,
        normalizer: JointNormalizer,
        *,
        name: str,
        method: str,
        seed: int,
        out_dir: str | Path | None = None,
    ) -> None:
        super().__init__()
        self.model_cfg, self.train_cfg, self.normalizer = model_cfg, train_cfg, normalizer
        self.run_info = {"name": name, "method": method, "seed": int(seed)}
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.model = build_model(model_cfg)
        self._noise_bank: torch.Tensor | None = None  # [K, C, H, W] scaled image noise, made on first use
        self._noise_bank_rng: tuple[torch.Tensor, tuple[int, ...]] | None = None  # (generator state, frame shape)

    # -- data to model inputs
    def _joint_inputs(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Normalised a_t [B, T, J]: measured joints, or the previous command (a_0 = joints[0])."""
        if self.train_cfg.joint_input == "measured":
            joints = batch["joints"]
        else:
            joints = torch.cat((batch["joints"][:, :1], batch["commands"][:, :-1]), dim=1)
        return self.normalizer.normalize(joints)

    def losses(self, batch: dict[str, torch.Tensor], train: bool, free_running: bool = False) -> dict[str, torch.Tensor]:
        """Joint (and image) loss of a batch; ``train`` adds input noise and feedback mixing.

        ``free_running`` (evaluation only) feeds the model its own predictions as joint
        inputs from the second step on, with the dataset's frames: a model that only copies
        the measured joints scores well teacher-forced and badly here.
        """
        cfg = self.train_cfg
        images = batch["images"]  # [U, C, H, W] in [0, 1]; never modified in place (the collate keeps it)
        encoder_in = images
        if train and cfg.image_noise_std > 0:
            encoder_in = images + self._image_noise(images)
        features = self.model.encode(encoder_in)[batch["frame_index"]]  # [U, E] -> [B, T, E], each frame once
        joints = self._joint_inputs(batch)  # [B, T, J]
        if train and cfg.joint_noise_std > 0:
            joints = joints + cfg.joint_noise_std * torch.randn_like(joints)
        mixing = cfg.input_mixing if train else (0.0 if free_running else 1.0)
        out = self.model(features, joints, mixing=mixing, mixing_mode=cfg.input_mixing_mode)
        target = self.normalizer.normalize(batch["commands"])  # commands[t]: the command after observing step t
        mask = batch["mask"]
        step_weight = None
        if train and cfg.key_step_weight > 0:
            step_weight = key_step_weights(target, mask, cfg.key_step_weight, cfg.key_step_quantile)
        joint_loss = masked_mse(out.joints, target, mask, step_weight)
        result = {"joint_loss": joint_loss, "loss": cfg.joint_loss_weight * joint_loss}
        if out.images is not None:
            scale = self.model_cfg.image_scale
            small = F.avg_pool2d(images, scale) if scale > 1 else images  # [U, C, H/s, W/s]
            next_frames = small[batch["frame_index"][:, 1:]]  # [B, T-1, C, h, w]
            image_loss = masked_mse(out.images[:, :-1], next_frames, mask[:, 1:])
            result["image_loss"] = image_loss
            result["loss"] = result["loss"] + cfg.image_loss_weight * image_loss
        return result

    def _image_noise(self, images: torch.Tensor) -> torch.Tensor:
        """Gaussian noise [U, C, H, W] of std ``image_noise_std``, fresh or drawn from the bank."""
        cfg = self.train_cfg
        if cfg.image_noise_bank == 0:
            return cfg.image_noise_std * torch.randn_like(images)
        bank = self._noise_bank
        if bank is None or bank.shape[1:] != images.shape[1:] or bank.device != images.device:
            # The generator state the bank is drawn from travels in checkpoints (RNG_KEY), so a
            # resumed run rebuilds the very same bank.
            self._noise_bank_rng = (_rng_state(images.device), tuple(int(n) for n in images.shape[1:]))
            bank = cfg.image_noise_std * torch.randn(cfg.image_noise_bank, *images.shape[1:], device=images.device)
            self._noise_bank = bank
        return bank[torch.randint(0, bank.shape[0], (images.shape[0],), device=images.device)]

    # -- Lightning hooks
    def training_step(self, batch, batch_idx):
        losses = self.losses(batch, train=True)
        loss = losses["loss"]
        if not torch.isfinite(loss):
            self._diverged(f"the training loss is {loss.item()}")
        size = batch["mask"].shape[0]
        self.log("train_loss", loss, on_step=False, on_epoch=True, batch_size=size, sync_dist=True)
        if "image_loss" in losses:
            self.log("train_image_loss", losses["image_loss"], on_step=False, on_epoch=True, batch_size=size, sync_dist=True)
        return loss

    def on_before_optimizer_step(self, optimizer) -> None:
        for name, p in self.named_parameters():
            if p.grad is not None and not torch.isfinite(p.grad).all():
                self._diverged(f"the gradient of {name} is not finite")

    def validation_step(self, batch, batch_idx):
        losses = self.losses(batch, train=False)
        size = batch["mask"].shape[0]
        self.log("val_loss", losses["joint_loss"], on_step=False, on_epoch=True, batch_size=size, sync_dist=True)
        if "image_loss" in losses:
            self.log("val_image_loss", losses["image_loss"], on_step=False, on_epoch=True, batch_size=size, sync_dist=True)

    def configure_optimizers(self):
        trainable = [p for p in self.parameters() if p.requires_grad]  # a frozen pre-trained encoder is left out
        return torch.optim.Adam(trainable, lr=self.train_cfg.lr, weight_decay=self.train_cfg.weight_decay)

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint[META_KEY] = checkpoint_meta(
            **self.run_info,
            model_config=self.model_cfg,
            train_config=dataclasses.asdict(self.train_cfg),
            joint_input=self.train_cfg.joint_input,
            normalizer=self.normalizer,
            epoch=int(self.current_epoch),
        )
        checkpoint.pop("hyper_parameters", None)
        # Random state, so that a run resumed from this checkpoint draws the same noise as
        # an uninterrupted one (Lightning saves neither the global generator nor the bank).
        rng = {"torch": torch.get_rng_state()}
        if torch.cuda.is_available() and self.device.type == "cuda":
            rng["cuda"] = torch.cuda.get_rng_state(self.device)
        if self._noise_bank_rng is not None:
            rng["bank"], rng["bank_shape"] = self._noise_bank_rng[0], list(self._noise_bank_rng[1])
        checkpoint[RNG_KEY] = rng

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        rng = checkpoint.get(RNG_KEY)
        if not isinstance(rng, dict):
            return  # a checkpoint from before random state was saved: resumes, but not bit-exactly
        if "bank" in rng and self.train_cfg.image_noise_bank > 0:
            shape = tuple(int(n) for n in rng["bank_shape"])
            device = self.device
            generator = torch.Generator(device=device)
            generator.set_state(rng["bank"])
            self._noise_bank = self.train_cfg.image_noise_std * torch.randn(
                self.train_cfg.image_noise_bank, *shape, generator=generator, device=device
            )
            self._noise_bank_rng = (rng["bank"], shape)
        torch.set_rng_state(rng["torch"])
        if "cuda" in rng and torch.cuda.is_available() and self.device.type == "cuda":
            torch.cuda.set_rng_state(rng["cuda"], self.device)

    def _diverged(self, what: str) -> None:
        epoch = int(self.current_epoch)
        last = self.out_dir / "last.ckpt" if self.out_dir is not None else None
        if last is not None and last.is_file():
            try:
                good = f"last good checkpoint: {last} (epoch {load_checkpoint(last).epoch})"
            except CheckpointError:
                good = f"{last} is not usable"
        else:
            good = "no checkpoint was written before it"
        raise TrainingDivergedError(
            f"training stopped at epoch {epoch}: {what}; {good}. Lower train.lr or set train.gradient_clip_val"
        )

    @torch.no_grad()
    def dataset_loss(self, ds: SequenceDataset, free_running: bool = False) -> float:
        """Clean (no noise) joint loss over a whole dataset, in normalised units.

        Teacher-forced (measured joints in) by default; ``free_running`` feeds back the
        model's own predictions instead (see :meth:`losses`).
        """
        was_training = self.training
        self.eval()
        batch = {k: v.to(self.device) for k, v in _GatherBatch(ds)(list(range(len(ds)))).items()}
        loss = float(self.losses(batch, train=False, free_running=free_running)["joint_loss"])
        self.train(was_training)
        return loss


class BestCheckpoint(ModelCheckpoint):
    """``ModelCheckpoint`` of the lowest ``val_loss`` that also considers the final epoch.

    With ``every_n_epochs`` > 1 Lightning only looks at every n-th epoch; a run whose
    length is not a multiple of n would otherwise never judge its last epoch.
    """

    def on_validation_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        done = trainer.current_epoch + 1
        final = trainer.max_epochs is not None and done >= trainer.max_epochs
        if final and done % self._every_n_epochs != 0 and not self._should_skip_saving_checkpoint(trainer):
            self._save_topk_checkpoint(trainer, self._monitor_candidates(trainer))
        else:
            super().on_validation_end(trainer, pl_module)


class LastCheckpoint(pl.Callback):
    """Write ``path`` every ``every_n_epochs`` epochs and after the final epoch (for resuming)."""

    def __init__(self, path: Path, every_n_epochs: int) -> None:
        self.path, self.every_n_epochs = Path(path), int(every_n_epochs)

    def on_train_epoch_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        done = trainer.current_epoch + 1
        if done % self.every_n_epochs == 0 or done >= (trainer.max_epochs or 0) or trainer.should_stop:
            trainer.save_checkpoint(self.path)


def _rebase_paths(value: Any, convert) -> Any:
    """Apply ``convert`` to every path string (and dict key) in a callback's state."""
    if isinstance(value, dict):
        return {_rebase_paths(k, convert): _rebase_paths(v, convert) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_rebase_paths(v, convert) for v in value)
    return convert(value) if isinstance(value, str) else value


class AtomicCheckpointIO(TorchCheckpointIO):
    """Checkpoints written to a temporary file and renamed (never a half-written ``last.ckpt``).

    The same run writes the same bytes: the file is saved through a file object, so the
    zip archive's root folder does not take the temporary file's random name.

    Lightning's checkpoint callbacks store absolute paths (``dirpath``, ``best_model_path``,
    ``best_k_models``). They are saved relative to the checkpoint's folder and made
    absolute again on load, so the same run gives the same bytes in any clone.
    """

    def save_checkpoint(self, checkpoint: dict[str, Any], path, storage_options=None) -> None:
        folder = os.path.abspath(os.path.dirname(path))

        def relative(text: str) -> str:
            if os.path.isabs(text) and (text == folder or text.startswith(folder + os.sep)):
                return "@run/" + os.path.relpath(text, folder)
            return text

        checkpoint = dict(checkpoint)
        if "callbacks" in checkpoint:
            checkpoint["callbacks"] = _rebase_paths(checkpoint["callbacks"], relative)
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            torch.save(checkpoint, fh)  # to a file object: the zip's root is "archive", not the temporary file's random name

    def load_checkpoint(self, path, map_location=None, weights_only=None) -> dict[str, Any]:
        checkpoint = torch.load(path, map_location=map_location or "cpu", weights_only=True)
        folder = os.path.abspath(os.path.dirname(path))

        def absolute(text: str) -> str:
            if text.startswith("@run/"):
                return os.path.normpath(os.path.join(folder, text[len("@run/"):]))
            return text

        if "callbacks" in checkpoint:
            checkpoint["callbacks"] = _rebase_paths(checkpoint["callbacks"], absolute)
        return checkpoint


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
        callbacks=[checkpoints, LastCheckpoint(out_dir / "last.ckpt", train_cfg.checkpoint_every_n_epochs)],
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
    "MotionLightningModule",
    "SequenceDataModule",
    "TrainConfig",
    "TrainerConfig",
    "TrainingDivergedError",
    "TrainingInterruptedError",
    "fit_normalizer",
    "masked_mse",
    "train_config_from_mapping",
    "train_model",
    "trainer_config_from_mapping",
]
