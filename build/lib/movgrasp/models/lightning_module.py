"""Training configs and the LightningModule (paper section III-B).

The model is trained to predict the next joint command from the current observation:
given (i_t, a_t) it predicts commands[t], the command sent after observing step t
(``movgrasp.data.episode``). Loss: MSE on the real (masked) steps in normalised joint
units, optionally plus an EIPL-style next-frame loss (off in the paper config). Adam,
full-sequence back-propagation through time, full batch by default.

What the paper leaves open and matters in closed loop is configurable here: Gaussian noise on the joint and image inputs, feeding
back the model's own prediction (EIPL's ``input_param``), and which joint signal the
model reads as a_t (measured joints, or the previous command: servo lag does not
compress when a demonstration is down-sampled, the command does).

The data module is :mod:`movgrasp.models.datamodule`, the checkpoint callbacks
:mod:`movgrasp.models.callbacks`, and :func:`~movgrasp.models.training.train_model`
the entry point.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytorch_lightning as pl
import torch
import torch.nn.functional as F

from movgrasp.configs import config_from_mapping
from movgrasp.data.dataset import SequenceDataset
from movgrasp.errors import CheckpointError, ConfigError, MovgraspError
from movgrasp.models.batches import _GatherBatch, close_steps, closing_window_weights, key_step_weights, masked_mse
from movgrasp.models.checkpoint import (
    JOINT_INPUTS,
    META_KEY,
    JointNormalizer,
    checkpoint_meta,
    load_checkpoint,
)
from movgrasp.models.encoders import red_centroid
from movgrasp.models.networks import MIXING_MODES, ModelConfig, build_model
from movgrasp.models.pretrain import PretrainConfig


#: Checkpoint entry holding the random generators' state (for bit-exact resumption).
RNG_KEY = "movgrasp_rng"
#: ``train.speed_change_loss``: which steps of a speed-change sequence the loss scores (TrainConfig).
SPEED_CHANGE_LOSSES = ("all", "seen", "after_change")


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
    # Closing-window weighting: the steps from closing_window[0] before each training
    # sequence's gripper closing to closing_window[1] after it weigh 1 + closing_weight in
    # the joint loss (they decide the grasp, and are a twentieth of the data); 0 = off (the paper).
    closing_weight: float = 0.0
    closing_window: tuple[int, int] = (8, 2)
    # Object-keypoint loss: the squared distance of the keypoint encoder's first keypoint to
    # the red pixels' centroid in each training frame (a label from the pixels alone, frames
    # without the object left out), weighted by this in the training loss. It makes one
    # keypoint find the object whatever the initialisation; 0 = off (the paper).
    object_keypoint_weight: float = 0.0
    # Which steps of a belt-speed-change sequence (augment.<name>.speed_changes) the loss scores:
    # all (every step, as any sequence); seen (not the chunk targets after the change predicted
    # at steps before it: no input there shows whether the belt is about to change, so scoring
    # them teaches the policy to hedge at constant speed); after_change (only the steps from
    # the first one whose frame shows the change: before it the sequence repeats the
    # constant-speed sequence of its source, ratio and delay step for step). No effect without changes.
    speed_change_loss: str = "all"
    # With after_change, also leave out this many steps after the first one that shows the
    # change: windows in which one or two frames show the new speed are not scored, so the
    # policy is not taught to react to a single frame's displacement. 0 = none.
    speed_change_skip_steps: int = 0
    # With after_change, also score the steps after the speed-change sequence closes its gripper
    # (the carry home, played at the new ratio after an approach at the old one). false leaves
    # the carry to the constant-speed sequences. true = scored.
    speed_change_carry: bool = True
    val_dataset: str = "test"  # validation set: data/datasets/<val_dataset>.npz
    num_workers: int = 0  # DataLoader workers; pinned because results differ between settings
    # torch CPU threads. Pinned: results differ in the last bits between thread counts,
    # and on a shared 2-core machine 2 threads ran >10x slower than 1 under load.
    num_threads: int = 1  # 0 = torch's default
    resume: bool = True  # continue from <out>/last.ckpt when it exists
    # last.ckpt is written every this many epochs and at the end; best.ckpt is chosen
    # among the same epochs (a checkpoint per 0.2 s epoch would cost ~10 % of training).
    checkpoint_every_n_epochs: int = 10
    # Also keep epochs/epoch-<n>.ckpt every this many epochs and at the end (0 = at the end only):
    # the saved epochs the validate stage chooses among by closed loop. A multiple of
    # checkpoint_every_n_epochs.
    snapshot_every_n_epochs: int = 0
    # The encoder learned first as an autoencoder of the training frames, optionally kept
    # frozen after (EIPL's two-stage CAE-RNN); steps 0 = end to end, as in the paper.
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)

    def validate(self) -> None:
        k = "train"
        positive = {"max_epochs": self.max_epochs, "lr": self.lr, "checkpoint_every_n_epochs": self.checkpoint_every_n_epochs}
        for name, value in positive.items():
            if not value > 0:
                raise ConfigError(f"{k}.{name}: {value} must be > 0")
        if self.snapshot_every_n_epochs < 0 or self.snapshot_every_n_epochs % self.checkpoint_every_n_epochs:
            raise ConfigError(f"{k}.snapshot_every_n_epochs: {self.snapshot_every_n_epochs} must be 0 or a positive "
                              f"multiple of {k}.checkpoint_every_n_epochs ({self.checkpoint_every_n_epochs})")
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
            "closing_weight": self.closing_weight,
            "object_keypoint_weight": self.object_keypoint_weight,
            "speed_change_skip_steps": self.speed_change_skip_steps,
            "num_workers": self.num_workers,
            "num_threads": self.num_threads,
        }
        for name, value in nonneg.items():
            if not value >= 0:
                raise ConfigError(f"{k}.{name}: {value} must be >= 0")
        window = self.closing_window
        if len(window) != 2 or not all(isinstance(n, int) and n >= 0 for n in window):
            raise ConfigError(f"{k}.closing_window: {list(window)} must be two step counts >= 0 (before, after the closing)")
        if not 0.0 < self.key_step_quantile < 1.0:
            raise ConfigError(f"{k}.key_step_quantile: {self.key_step_quantile} must lie in (0, 1)")
        if not 0.0 <= self.input_mixing <= 1.0:
            raise ConfigError(f"{k}.input_mixing: {self.input_mixing} must lie in [0, 1] (1 = sensor only)")
        if self.speed_change_loss not in SPEED_CHANGE_LOSSES:
            raise ConfigError(f"{k}.speed_change_loss: {self.speed_change_loss!r} (allowed: {', '.join(SPEED_CHANGE_LOSSES)})")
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


def object_keypoint_loss(features: torch.Tensor, images: torch.Tensor) -> torch.Tensor:
    """Mean squared distance of the first keypoint (features[:, :2]) to the red centroid.

    ``features`` [U, 2K] are a keypoint encoder's (x1, y1, x2, y2, ...) of the clean frames
    ``images`` [U, C, H, W]; each frame weighs its ``seen`` (0 without the object in view).
    Zero when no frame shows the object.
    """
    label = red_centroid(images)  # [U, 3] (x, y, seen)
    seen = label[:, 2]
    distance = (features[:, :2] - label[:, :2]).square().sum(dim=1)
    return (seen * distance).sum() / seen.sum().clamp(min=1.0)


def chunk_loss(
    chunks: torch.Tensor,
    target: torch.Tensor,
    mask: torch.Tensor,
    step_weight: torch.Tensor | None = None,
    unseen_after: torch.Tensor | None = None,
) -> torch.Tensor:
    """Mean over the offsets of the masked MSE of the commands after the next one.

    ``chunks`` [B, T, K - 1, J] holds â_{t+2} ... â_{t+K} (normalised) at each step t; the one at
    offset k (k = 2 .. K) is scored against ``target`` [B, T, J] k - 1 steps later, where both
    steps are real (``mask`` [B, T]); ``step_weight`` [B, T] is the weight of the target's step.
    ``unseen_after`` [B] (-1: none) leaves out the predictions made at steps t <= c of the
    targets after c: what comes after step c (a belt-speed change) no input up to c shows.
    """
    t = target.shape[1]
    steps = torch.arange(t, device=target.device).unsqueeze(0)  # [1, T]
    losses = []
    for j in range(chunks.shape[2]):
        shift = j + 1
        if shift >= t:
            break
        weight = None if step_weight is None else step_weight[:, shift:]
        pairs = mask[:, shift:] & mask[:, :t - shift]  # [B, T - shift], indexed by the predicting step
        if unseen_after is not None:
            c = unseen_after.unsqueeze(1)  # [B, 1]
            made = steps[:, :t - shift]
            pairs = pairs & ~((made <= c) & (made + shift > c))
        losses.append(masked_mse(chunks[:, :t - shift, j], target[:, shift:], pairs, weight))
    return torch.stack(losses).mean() if losses else chunks.sum() * 0.0


# --------------------------------------------------------------------------- module


class MotionLightningModule(pl.LightningModule):
    """Trains a :class:`~movgrasp.models.networks.MotionModel`; its checkpoints carry the policy meta."""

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
        frame_features = self.model.encode(encoder_in)  # [U, E], each frame once
        features = frame_features[batch["frame_index"]]  # [B, T, E]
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
        if train and cfg.closing_weight > 0:
            closing = closing_window_weights(batch["commands"], mask, cfg.closing_weight, *cfg.closing_window)
            step_weight = closing if step_weight is None else step_weight * closing
        loss_mask = mask
        if train and cfg.speed_change_loss == "after_change":
            steps = torch.arange(mask.shape[1], device=mask.device).unsqueeze(0)  # [1, T]
            change = batch["change_step"].unsqueeze(1)  # [B, 1]; -1: no change, every step scored
            scored = steps > change + cfg.speed_change_skip_steps
            if not cfg.speed_change_carry:
                closing = close_steps(batch["commands"], mask).unsqueeze(1)  # -1 where a sequence never closes
                scored = scored & ((closing < 0) | (steps <= closing))
            loss_mask = mask & (scored | (change < 0))
        joint_loss = masked_mse(out.joints, target, loss_mask, step_weight)
        result = {"joint_loss": joint_loss, "loss": cfg.joint_loss_weight * joint_loss}
        if out.chunks is not None:
            # Every command of the chunk weighs as the next one does (ACT): the loss is their mean.
            unseen = batch["change_step"] if train and cfg.speed_change_loss == "seen" else None
            result["chunk_loss"] = chunk_loss(out.chunks, target, loss_mask, step_weight, unseen)
            k = out.chunks.shape[2] + 1
            result["loss"] = cfg.joint_loss_weight * (joint_loss + (k - 1) * result["chunk_loss"]) / k
        if train and cfg.object_keypoint_weight > 0:
            result["object_loss"] = object_keypoint_loss(frame_features, images)
            result["loss"] = result["loss"] + cfg.object_keypoint_weight * result["object_loss"]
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
        for name in ("image_loss", "object_loss", "chunk_loss"):
            if name in losses:
                self.log(f"train_{name}", losses[name], on_step=False, on_epoch=True, batch_size=size, sync_dist=True)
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


__all__ = [
    "MotionLightningModule",
    "TrainConfig",
    "TrainerConfig",
    "TrainingDivergedError",
    "TrainingInterruptedError",
    "train_config_from_mapping",
    "trainer_config_from_mapping",
]
