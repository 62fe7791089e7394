"""Training data: the dataset reader, the LightningDataModule and the joint normaliser fit.

Speed: every unique source frame of a batch is encoded once per optimisation step and
its features are gathered for all sequences that show it (augmentation only
re-indexes frames); denormal floats are flushed (spatial softmax produces them and
makes CPU training several times slower). The gathering collate and the masked losses
are :mod:`movgrasp.models.batches`.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytorch_lightning as pl
from torch.utils.data import DataLoader, Dataset

from movgrasp.data.dataset import SequenceDataset, load_dataset
from movgrasp.errors import ConfigError, DataFormatError, UpstreamMissingError
from movgrasp.models.action_space import tool_from_joints
from movgrasp.models.batches import _GatherBatch
from movgrasp.models.checkpoint import JointNormalizer
from movgrasp.models.lightning_module import TrainConfig
from movgrasp.models.networks import ModelConfig


# --------------------------------------------------------------------------- data


def read_training_dataset(path: Path, model_cfg: ModelConfig, model_key: str) -> SequenceDataset:
    """Load a dataset written by ``augment``, check it fits the model's encoder, and put its joints and
    commands into the model's ``action_space``."""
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
    return in_action_space(ds, model_cfg.action_space)


class _SequenceIds(Dataset):
    def __init__(self, n: int) -> None:
        self.n = n

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> int:
        return i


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


def in_action_space(ds: SequenceDataset, space: str) -> SequenceDataset:
    """``ds`` with its joints and commands in ``space`` (``models.<name>.action_space``); ``joint``: ``ds`` itself."""
    if space == "joint":
        return ds
    return dataclasses.replace(ds, joints=tool_from_joints(ds.joints).astype(ds.joints.dtype),
                               commands=tool_from_joints(ds.commands).astype(ds.commands.dtype))


def fit_normalizer(ds: SequenceDataset, cfg: TrainConfig) -> JointNormalizer:
    """Per-joint bounds over the training set's real steps, joints and commands together.

    Inputs (measured joints or previous commands) and targets (commands) share one
    scale, so a prediction can be fed back as an input (``input_mixing``).
    """
    return JointNormalizer.fit([ds.joints, ds.commands], [ds.mask, ds.mask], cfg.norm_low, cfg.norm_high)


__all__ = [
    "SequenceDataModule",
    "fit_normalizer",
    "in_action_space",
]
