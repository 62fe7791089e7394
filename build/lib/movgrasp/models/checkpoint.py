"""Policy checkpoints: a plain dict of tensors and JSON-able values, never code.

A checkpoint is what ``torch.save`` writes for a dict with (at least) these keys; the
training stage's Lightning checkpoints (``last.ckpt``, ``best.ckpt``) carry them
next to Lightning's own entries (optimiser state, loop counters)::

    state_dict        {"model.<parameter>": Tensor}            the network's weights
    movgrasp          {
      format_version  int (1)
      model_kind      "lstm" | "gru" | "ffn" | "tdnn"
      name            the model's name in the catalogue (models.<name>)
      method          "proposed" | "conventional" (the training dataset)
      seed            int
      model_config    JSON string of ModelConfig
      train_config    JSON string of the training settings
      joint_input     "measured" | "previous_command" (what the model reads as a_t)
      normalization   {"lower": Tensor[J], "upper": Tensor[J], "low": float, "high": float}
      epoch           int, epochs completed
    }

Files are read with ``torch.load(..., weights_only=True)``: a file holding any other
object (a pickled callable, a class instance) is refused before anything in it runs.
"""

from __future__ import annotations

import json
import math
import pickle
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from movgrasp.errors import CheckpointError, ConfigError
from movgrasp.models.networks import MODEL_KINDS, ModelConfig, MotionModel, build_model, model_config_from_mapping

FORMAT_VERSION = 1
META_KEY = "movgrasp"
STATE_PREFIX = "model."
JOINT_INPUTS = ("measured", "previous_command")
#: A joint whose training range is narrower than this is mapped to ``low`` unscaled.
MIN_JOINT_RANGE = 1e-6


@dataclass
class JointNormalizer:
    """Per-joint min/max scaling to [low, high], bounds from the *training* data only.

    EIPL scales joints the same way, but over train and test together; here the bounds
    come from the training dataset and travel in the checkpoint.
    """

    lower: np.ndarray  # float32 [J]
    upper: np.ndarray  # float32 [J]
    low: float = 0.0
    high: float = 1.0

    @classmethod
    def fit(cls, arrays: list[np.ndarray], masks: list[np.ndarray], low: float = 0.0, high: float = 1.0) -> "JointNormalizer":
        """Bounds over the real (masked) steps of each [N, T, J] array in ``arrays``."""
        values = np.concatenate([a[m] for a, m in zip(arrays, masks)], axis=0)  # [steps, J]
        return cls(values.min(axis=0).astype(np.float32), values.max(axis=0).astype(np.float32), float(low), float(high))

    def _scale(self) -> tuple[torch.Tensor, torch.Tensor]:
        lower = torch.as_tensor(self.lower, dtype=torch.float32)
        span = torch.as_tensor(self.upper, dtype=torch.float32) - lower
        span = torch.where(span < MIN_JOINT_RANGE, torch.ones_like(span), span)
        return lower, (self.high - self.low) / span

    def tensors(self, device: torch.device | str = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
        """(lower [J], scale [J]) so that normalised = (x - lower) * scale + low."""
        lower, scale = self._scale()
        return lower.to(device), scale.to(device)

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        lower, scale = self.tensors(x.device)
        return (x - lower) * scale + self.low

    def denormalize(self, y: torch.Tensor) -> torch.Tensor:
        lower, scale = self.tensors(y.device)
        return (y - self.low) / scale + lower

    def to_checkpoint(self) -> dict[str, Any]:
        return {
            "lower": torch.as_tensor(self.lower, dtype=torch.float32).clone(),
            "upper": torch.as_tensor(self.upper, dtype=torch.float32).clone(),
            "low": float(self.low),
            "high": float(self.high),
        }


def checkpoint_meta(
    *,
    name: str,
    method: str,
    seed: int,
    model_config: ModelConfig,
    train_config: Mapping[str, Any],
    joint_input: str,
    normalizer: JointNormalizer,
    epoch: int = 0,
) -> dict[str, Any]:
    """The ``movgrasp`` entry of a checkpoint."""
    return {
        "format_version": FORMAT_VERSION,
        "model_kind": model_config.kind,
        "name": str(name),
        "method": str(method),
        "seed": int(seed),
        "model_config": json.dumps(model_config.to_dict(), sort_keys=True),
        "train_config": json.dumps(dict(train_config), sort_keys=True),
        "joint_input": str(joint_input),
        "normalization": normalizer.to_checkpoint(),
        "epoch": int(epoch),
    }


# The checkpoints of a run folder, by name: what `eval.checkpoint` selects.
CHECKPOINT_NAMES = ("best", "last", "validated")  # and the saved epochs, epoch-<n> (epochs/epoch-<n>.ckpt)
SNAPSHOT_DIR = "epochs"
_SNAPSHOT = re.compile(r"epoch-(\d{4,})")


def snapshot_name(epochs: int) -> str:
    """The name of the checkpoint saved after ``epochs`` epochs: ``epoch-0700``."""
    return f"epoch-{int(epochs):04d}"


def snapshot_epochs(name: str) -> int | None:
    """Epochs completed of a saved-epoch name (``epoch-0700`` -> 700); None for any other name."""
    match = _SNAPSHOT.fullmatch(name)
    return int(match.group(1)) if match else None


def checkpoint_file(run_dir: str | Path, name: Any, key: str = "eval.checkpoint") -> Path:
    """The file of checkpoint ``name`` in ``run_dir``; a :class:`ConfigError` naming ``key`` for any other name."""
    if isinstance(name, str) and name in CHECKPOINT_NAMES:
        return Path(run_dir) / f"{name}.ckpt"
    if isinstance(name, str) and snapshot_epochs(name) is not None:
        return Path(run_dir) / SNAPSHOT_DIR / f"{name}.ckpt"
    raise ConfigError(f"{key}: {name!r} (allowed: {', '.join(CHECKPOINT_NAMES)}, or a saved epoch epoch-<n>)")


def save_checkpoint(path: str | Path, model: MotionModel, meta: Mapping[str, Any]) -> None:
    """Write a policy-only checkpoint (weights + ``meta`` from :func:`checkpoint_meta`) atomically."""
    from movgrasp.io import atomic_path

    payload = {
        "state_dict": {STATE_PREFIX + k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        META_KEY: dict(meta),
    }
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


@dataclass
class PolicyCheckpoint:
    """A validated checkpoint: everything a :class:`~movgrasp.models.Policy` needs."""

    path: Path
    name: str
    method: str
    seed: int
    model_config: ModelConfig
    train_config: dict[str, Any]
    joint_input: str
    normalizer: JointNormalizer
    epoch: int
    state_dict: dict[str, torch.Tensor]  # without the "model." prefix

    @property
    def kind(self) -> str:
        return self.model_config.kind

    def build_model(self) -> MotionModel:
        """The network with these weights, in eval mode."""
        model = build_model(self.model_config)
        check_state_dict(self.path, self.state_dict, model)
        model.load_state_dict(self.state_dict, strict=True)
        return model.eval()


def _read(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found (train the model first: dvc repro train)")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(
            f"{path}: refused: the file holds objects other than tensors and plain values "
            f"(weights_only load failed: {first})"
        ) from None
    except (RuntimeError, EOFError, OSError, ValueError) as exc:
        raise CheckpointError(f"{path}: not a readable torch checkpoint (truncated or corrupt: {type(exc).__name__})") from None
    if not isinstance(data, dict):
        raise CheckpointError(f"{path}: expected a dict at the top level, found {type(data).__name__}")
    return data


def _require(mapping: Mapping[str, Any], key: str, types: type | tuple, path: Path, prefix: str) -> Any:
    if key not in mapping:
        raise CheckpointError(f"{path}: key '{prefix}{key}' is missing")
    value = mapping[key]
    if not isinstance(value, types) or isinstance(value, bool):
        raise CheckpointError(f"{path}: key '{prefix}{key}' has type {type(value).__name__}")
    return value


def load_checkpoint(path: str | Path, expected_kind: str | None = None) -> PolicyCheckpoint:
    """Read and validate a checkpoint; raise :class:`CheckpointError` naming the file and key.

    ``expected_kind`` (e.g. ``"lstm"``) refuses a checkpoint of another model kind.
    """
    path = Path(path)
    data = _read(path)
    meta = _require(data, META_KEY, dict, path, "")
    p = f"{META_KEY}."
    version = _require(meta, "format_version", int, path, p)
    if version != FORMAT_VERSION:
        raise CheckpointError(f"{path}: key '{p}format_version' is {version}; this version reads {FORMAT_VERSION}")
    kind = _require(meta, "model_kind", str, path, p)
    if kind not in MODEL_KINDS:
        raise CheckpointError(f"{path}: key '{p}model_kind' is {kind!r} (allowed: {', '.join(MODEL_KINDS)})")
    if expected_kind is not None and kind != expected_kind:
        raise CheckpointError(f"{path}: key '{p}model_kind' is {kind!r}, expected a {expected_kind!r} checkpoint")
    try:
        model_config = model_config_from_mapping(json.loads(_require(meta, "model_config", str, path, p)), f"{p}model_config")
        train_config = json.loads(_require(meta, "train_config", str, path, p))
    except (ConfigError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{path}: key '{p}model_config' or '{p}train_config' is invalid: {exc}") from None
    if model_config.kind != kind:
        raise CheckpointError(f"{path}: key '{p}model_config' describes a {model_config.kind!r}, '{p}model_kind' says {kind!r}")
    joint_input = _require(meta, "joint_input", str, path, p)
    if joint_input not in JOINT_INPUTS:
        raise CheckpointError(f"{path}: key '{p}joint_input' is {joint_input!r} (allowed: {', '.join(JOINT_INPUTS)})")
    norm = _require(meta, "normalization", dict, path, p)
    bounds = {}
    for key in ("lower", "upper"):
        value = _require(norm, key, torch.Tensor, path, f"{p}normalization.")
        if value.shape != (model_config.joint_dim,) or not torch.isfinite(value).all():
            raise CheckpointError(
                f"{path}: key '{p}normalization.{key}' must be {model_config.joint_dim} finite values, "
                f"found shape {tuple(value.shape)}"
            )
        bounds[key] = value.numpy().astype(np.float32)
    normalizer = JointNormalizer(
        bounds["lower"],
        bounds["upper"],
        float(_require(norm, "low", (int, float), path, f"{p}normalization.")),
        float(_require(norm, "high", (int, float), path, f"{p}normalization.")),
    )
    raw_state = _require(data, "state_dict", dict, path, "")
    state_dict = {}
    for key, value in raw_state.items():
        if not isinstance(key, str) or not key.startswith(STATE_PREFIX):
            continue  # e.g. Lightning module attributes outside the network
        if not isinstance(value, torch.Tensor):
            raise CheckpointError(f"{path}: key 'state_dict.{key}' is not a tensor")
        state_dict[key[len(STATE_PREFIX):]] = value
    ckpt = PolicyCheckpoint(
        path=path,
        name=_require(meta, "name", str, path, p),
        method=_require(meta, "method", str, path, p),
        seed=_require(meta, "seed", int, path, p),
        model_config=model_config,
        train_config=train_config,
        joint_input=joint_input,
        normalizer=normalizer,
        epoch=_require(meta, "epoch", int, path, p),
        state_dict=state_dict,
    )
    check_state_dict(path, state_dict, build_model(model_config))
    return ckpt


def check_state_dict(path: Path, state_dict: Mapping[str, torch.Tensor], model: MotionModel) -> None:
    """Refuse weights whose names or shapes differ from ``model``'s, naming the first key."""
    expected = model.state_dict()
    for key, tensor in expected.items():
        if key not in state_dict:
            raise CheckpointError(f"{path}: key 'state_dict.{STATE_PREFIX}{key}' is missing (incomplete, or another model)")
        if tuple(state_dict[key].shape) != tuple(tensor.shape):
            raise CheckpointError(
                f"{path}: key 'state_dict.{STATE_PREFIX}{key}' has shape {tuple(state_dict[key].shape)}, "
                f"the configured model needs {tuple(tensor.shape)}"
            )
        if not torch.isfinite(state_dict[key]).all():
            raise CheckpointError(f"{path}: key 'state_dict.{STATE_PREFIX}{key}' holds NaN or infinite values")
    for key in state_dict:
        if key not in expected:
            raise CheckpointError(f"{path}: key 'state_dict.{STATE_PREFIX}{key}' is not a weight of a {model.kind!r} model")


def save_with_chunk_decay(src: str | Path, dst: str | Path, decay: float) -> PolicyCheckpoint:
    """Copy checkpoint ``src`` to ``dst`` with the run-time ``chunk_decay`` = ``decay``; the copy, loaded.

    ``chunk_decay`` weighs a chunked policy's overlapping predictions at run time only
    (:mod:`movgrasp.models.runtime`), so one trained checkpoint can be run at several values.
    Only the model config's ``chunk_decay`` changes: the weights and every other entry are
    copied as they are. A checkpoint without action chunks (``chunk`` 1) is refused, naming
    the file.
    """
    from movgrasp.io import atomic_path

    src = Path(src)
    checkpoint = load_checkpoint(src)  # every entry checked before anything is written
    if checkpoint.model_config.chunk < 2:
        raise CheckpointError(f"{src}: chunk is {checkpoint.model_config.chunk}; chunk_decay acts with chunk > 1 only")
    if not math.isfinite(decay):
        raise CheckpointError(f"{src}: chunk_decay {decay} must be a finite number")
    data = _read(src)
    config = json.loads(data[META_KEY]["model_config"])
    config["chunk_decay"] = float(decay)
    data[META_KEY]["model_config"] = json.dumps(config, sort_keys=True)
    Path(dst).parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(dst) as tmp:
        torch.save(data, tmp)
    return load_checkpoint(dst)  # the copy reads back as a checkpoint
