"""Motion-generation models (paper section III-B), their training, and the run-time policy.

- :mod:`.encoders`: image encoders (plain CNN, spatial-softmax keypoints).
- :mod:`.networks`: ``lstm``, ``gru``, ``ffn``, ``tdnn`` and :func:`build_model`.
- :mod:`.lightning_module`: the training configs and the LightningModule;
  :mod:`.datamodule`: the LightningDataModule; :mod:`.batches`: the batch collate and
  masked losses; :mod:`.callbacks`: checkpoint callbacks and I/O; :mod:`.training`:
  :func:`train_model` (all imported lazily: the run-time :class:`Policy` does not need Lightning).
- :mod:`.checkpoint`: checkpoint layout, save and validated load.
- :mod:`.runtime`: :class:`Policy`, one control step in real units.
"""

from movgrasp.models.checkpoint import JointNormalizer, PolicyCheckpoint, load_checkpoint, save_checkpoint
from movgrasp.models.encoders import EncoderConfig
from movgrasp.models.networks import MODEL_KINDS, ModelConfig, MotionModel, build_model, model_config_from_mapping
from movgrasp.models.runtime import Policy

_LAZY = {
    "TrainConfig": "lightning_module",
    "TrainerConfig": "lightning_module",
    "MotionLightningModule": "lightning_module",
    "SequenceDataModule": "datamodule",
    "train_model": "training",
}


def __getattr__(name: str):
    if name in _LAZY:
        from movgrasp.models import datamodule, lightning_module, training

        return getattr({"datamodule": datamodule, "lightning_module": lightning_module, "training": training}[_LAZY[name]], name)
    raise AttributeError(f"module 'movgrasp.models' has no attribute {name!r}")


__all__ = [
    "MODEL_KINDS",
    "EncoderConfig",
    "JointNormalizer",
    "ModelConfig",
    "MotionModel",
    "Policy",
    "PolicyCheckpoint",
    "TrainConfig",
    "TrainerConfig",
    "build_model",
    "load_checkpoint",
    "model_config_from_mapping",
    "save_checkpoint",
    "train_model",
]
