"""Motion-generation models (paper section III-B), their training, and the run-time policy.

- :mod:`.encoders`: image encoders (plain CNN, spatial-softmax keypoints).
- :mod:`.policies`: ``lstm``, ``gru``, ``ffn``, ``tdnn`` and :func:`build_model`.
- :mod:`.lightning_module`: LightningModule, LightningDataModule, :func:`train_model`
  (imported lazily: the run-time :class:`Policy` does not need Lightning).
- :mod:`.checkpoint`: checkpoint layout, save and validated load.
- :mod:`.policy`: :class:`Policy`, one control step in real units.
"""

from movgrasp.models.checkpoint import JointNormalizer, PolicyCheckpoint, load_checkpoint, save_checkpoint
from movgrasp.models.encoders import EncoderConfig
from movgrasp.models.policies import MODEL_KINDS, ModelConfig, MotionModel, build_model, model_config_from_mapping
from movgrasp.models.policy import Policy

_LAZY = {"TrainConfig", "TrainerConfig", "train_model", "MotionLightningModule", "SequenceDataModule"}


def __getattr__(name: str):
    if name in _LAZY:
        from movgrasp.models import lightning_module

        return getattr(lightning_module, name)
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
