"""Lightning checkpoint callbacks and the atomic, relocatable checkpoint I/O of training."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytorch_lightning as pl
import torch
from pytorch_lightning.callbacks import ModelCheckpoint
from pytorch_lightning.plugins.io import TorchCheckpointIO

from movgrasp.io import atomic_path
from movgrasp.models.checkpoint import SNAPSHOT_DIR, snapshot_name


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


class EpochSnapshots(pl.Callback):
    """Keep ``<folder>/epoch-<n>.ckpt`` after every ``every_n_epochs``-th epoch and the final one.

    The saved epochs; ``every_n_epochs`` 0 keeps the final epoch only, so the folder (an output
    of the pipeline's train stage) always exists. Saving reads no random state and the callback
    has no state of its own: a run with snapshots trains the same weights as one without.
    """

    def __init__(self, folder: Path, every_n_epochs: int) -> None:
        self.folder, self.every_n_epochs = Path(folder), int(every_n_epochs)

    def on_train_epoch_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        done = trainer.current_epoch + 1
        due = (self.every_n_epochs and done % self.every_n_epochs == 0) or done >= (trainer.max_epochs or 0)
        if due and not trainer.should_stop:
            trainer.save_checkpoint(self.folder / f"{snapshot_name(done)}.ckpt")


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
    ``best_k_models``). They are saved relative to the run folder (the checkpoint's folder;
    its parent for a saved epoch in ``epochs/``) and made absolute again on load, so the
    same run gives the same bytes in any clone.
    """

    @staticmethod
    def _run_folder(path) -> str:
        folder = os.path.abspath(os.path.dirname(path))
        return os.path.dirname(folder) if os.path.basename(folder) == SNAPSHOT_DIR else folder

    def save_checkpoint(self, checkpoint: dict[str, Any], path, storage_options=None) -> None:
        folder = self._run_folder(path)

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
        folder = self._run_folder(path)

        def absolute(text: str) -> str:
            if text.startswith("@run/"):
                return os.path.normpath(os.path.join(folder, text[len("@run/"):]))
            return text

        if "callbacks" in checkpoint:
            checkpoint["callbacks"] = _rebase_paths(checkpoint["callbacks"], absolute)
        return checkpoint
