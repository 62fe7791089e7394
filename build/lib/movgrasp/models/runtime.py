"""Run-time policy: one control step (i_t, a_t) -> next joint command, in real units.

Used unchanged by the simulated and the hardware control loops (paper section III-B,
"the output (predicted) joint angles are used as motion command values"). It holds the
recurrent state between steps and runs any number of trials in lock-step as one batch::

    policy = Policy.from_checkpoint("models/proposed-lstm-s0/best.ckpt")
    policy.reset(batch_size=8)
    for t in range(140):
        commands = policy.step(images, joints)   # uint8 [8, 64, 128, 3], float32 [8, 5] -> float32 [8, 5]
        states = policy.state                    # float32 [8, 50] LSTM h after this step

Input mixing (EIPL's ``input_param`` p): from the second step the joint input is
p * sensor + (1 - p) * the previous prediction, in normalised units; p = 1 (the
default) feeds the sensor only. A model trained to read the previous command
(``joint_input: previous_command``) is fed its own previous prediction from the second
step on; the measured joints are used at the first step only.

With ``chunk`` K > 1 (action chunks, ACT) the command sent is the weighted mean of the K
predictions made for that step by the last K steps (temporal ensembling); the gripper mode
then applies to that mean.

Batch invariance: a row's commands and state are the same bits whatever the batch size,
the row's place in it and the other rows' contents. CPU kernels choose their summation
order by the shape of the call, and on some CPUs also by a row's place in it (on an AMD
EPYC, row 1 of a 2-row matrix product gets other bits than the same row alone). So the
keypoint encoder only ever sees blocks of exactly :data:`MODEL_ROWS` frames (the last
padded with zero frames), whose rows it treats alike, and everything with a matrix
product (the recurrent step, the heads, the cnn encoder's projection) runs one row per
call (``tests/models/test_policy_batch_invariance.py``,
``tests/rollout/test_batch_invariance.py``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import torch

from movgrasp.errors import ConfigError, DataFormatError
from movgrasp.models.action_space import joints_from_tool, tool_from_joints
from movgrasp.models.checkpoint import PolicyCheckpoint, load_checkpoint
from movgrasp.models.encoders import image_input

#: Frames per keypoint-encoder call: batches are cut into blocks of this many frames and
#: the last block is padded with zero frames. Convolutions, the spatial softmax and the
#: expected coordinates give each row of a fixed-shape call the bits it gets at any other
#: place in it (measured on a 2-core Xeon and a 2-core AMD EPYC, torch 2.13 CPU, one
#: thread); calls of other row counts differ in the last float32 bits. Matrix products do
#: not keep a row's bits across places on the EPYC (a 2-row product's second row differs
#: from the same row alone), so the recurrent step and the heads run one row per call.
#: Changing this changes the bits of every trial.
MODEL_ROWS = 2


class Policy:
    """A trained model with its joint normalisation and per-trial state."""

    def __init__(self, checkpoint: PolicyCheckpoint, input_mixing: float = 1.0, device: str = "cpu") -> None:
        self.checkpoint = checkpoint
        self.device = torch.device(device)
        self.model = checkpoint.build_model().to(self.device)
        self.input_mixing = input_mixing
        # A keypoint encoder (convolutions, spatial softmax, expected coordinates) gives each
        # row of a fixed-shape block its own bits; the cnn encoder ends in a matrix product,
        # whose rows depend on their place in the call on some CPUs: it encodes row by row.
        self._encode_in_blocks = checkpoint.model_config.encoder.kind == "keypoint"
        self.reset(1)

    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path,
        *,
        expected_kind: str | None = None,
        input_mixing: float = 1.0,
        device: str = "cpu",
    ) -> "Policy":
        """Load ``path`` (``torch.load(weights_only=True)``); raises :class:`~movgrasp.errors.CheckpointError`.

        Also turns on flushing of denormal floats for this process (spatial softmax
        produces them; without flushing a CPU step is several times slower).
        """
        torch.set_flush_denormal(True)
        return cls(load_checkpoint(path, expected_kind=expected_kind), input_mixing=input_mixing, device=device)

    # -- description
    @property
    def name(self) -> str:
        return self.checkpoint.name

    @property
    def method(self) -> str:
        return self.checkpoint.method

    @property
    def kind(self) -> str:
        return self.checkpoint.kind

    @property
    def seed(self) -> int:
        return self.checkpoint.seed

    @property
    def joint_input(self) -> str:
        return self.checkpoint.joint_input

    @property
    def image_shape(self) -> tuple[int, int, int]:
        return self.checkpoint.model_config.image_shape

    @property
    def joint_dim(self) -> int:
        return self.checkpoint.model_config.joint_dim

    @property
    def state_dim(self) -> int:
        return self.model.state_dim

    @property
    def input_mixing(self) -> float:
        return self._mixing

    @input_mixing.setter
    def input_mixing(self, value: float) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
            raise ConfigError(f"input_mixing: {value!r} must be a number in [0, 1] (1 = sensor only)")
        self._mixing = float(value)

    @property
    def state(self) -> np.ndarray:
        """float32 [B, D]: internal state after the last step (LSTM/GRU h, ffn/tdnn ``pre_output``)."""
        if self._state is None:
            return np.zeros((self._batch, self.state_dim), dtype=np.float32)
        return self._state.cpu().numpy().copy()

    # -- control
    def reset(self, batch_size: int = 1) -> None:
        """Start ``batch_size`` new trials (zero recurrent state, no previous prediction)."""
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise ConfigError(f"batch_size: {batch_size!r} must be a positive integer")
        self._batch = batch_size
        self._carry: list[Any] | None = None  # the model's carry, one per row
        self._previous: torch.Tensor | None = None  # [B, J] previous prediction, normalised
        self._state: torch.Tensor | None = None
        self._chunks: list[torch.Tensor] = []  # chunk > 1: the last chunks [B, K, J] predicted, newest first
        self._gripper_closed = np.zeros(batch_size, dtype=bool)  # hysteresis decision per trial

    def _send_gripper(self, command: np.ndarray) -> np.ndarray:
        """Apply the gripper mode to real-unit commands [B, J] (in place); returns them."""
        cfg = self.checkpoint.model_config.gripper
        if cfg.mode == "continuous":
            return command
        opened, closed = float(self.checkpoint.normalizer.upper[-1]), float(self.checkpoint.normalizer.lower[-1])
        closing = (opened - command[:, -1].astype(np.float64)) / (opened - closed)  # 0 open .. 1 closed
        self._gripper_closed = np.where(self._gripper_closed, closing >= cfg.open_below, closing > cfg.close_above)
        command[:, -1] = np.where(self._gripper_closed, closed, opened).astype(np.float32)
        return command

    def _check(self, image: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        image = np.asarray(image)
        joints = np.asarray(joints, dtype=np.float32)
        single = image.ndim == 3
        if single:
            image, joints = image[None], joints[None] if joints.ndim == 1 else joints
        if image.dtype != np.uint8 or image.ndim != 4 or tuple(image.shape[1:]) != self.image_shape:
            raise DataFormatError(
                f"image: expected uint8 [{', '.join(map(str, self.image_shape))}] or [B, ...], "
                f"got {image.dtype} {list(image.shape)}"
            )
        if joints.shape != (image.shape[0], self.joint_dim):
            raise DataFormatError(f"joints: expected [{self.joint_dim}] or [B, {self.joint_dim}] matching the images, got {list(joints.shape)}")
        if image.shape[0] != self._batch:
            raise DataFormatError(f"image: batch of {image.shape[0]} but reset(batch_size={self._batch}); call reset first")
        if not np.isfinite(joints).all():
            raise DataFormatError("joints: NaN or infinite value")
        return image, joints, single

    @torch.inference_mode()
    def step(self, image: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """One control step: image uint8 [H, W, 3] or [B, H, W, 3], joints [J] or [B, J] real units.

        Returns the next joint command, float32 [J] or [B, J], in real units.
        """
        image, joints, single = self._check(image, joints)
        tool = self.checkpoint.model_config.action_space == "tool"
        if tool:
            joints = tool_from_joints(joints).astype(np.float32)
        sensor = self.checkpoint.normalizer.normalize(torch.from_numpy(joints).to(self.device))  # [B, J]
        if self._previous is not None:
            if self.joint_input == "previous_command":
                sensor = self._previous
            if self._mixing < 1.0:
                sensor = self._mixing * sensor + (1.0 - self._mixing) * self._previous
        prediction, self._state = self._run_model(image, sensor)
        if self.model.chunk_head is not None:
            prediction = self._ensemble(prediction)
        self._previous = prediction
        command = self.checkpoint.normalizer.denormalize(prediction).cpu().numpy().astype(np.float32)
        command = self._send_gripper(command)
        if tool:
            command = joints_from_tool(command).astype(np.float32)
        return command[0] if single else command

    def _ensemble(self, prediction: torch.Tensor) -> torch.Tensor:
        """The command for the next step from every chunk that predicted it (ACT's temporal ensembling).

        ``prediction`` [B, J] is this step's â_{t+1}; its chunk adds â_{t+2} ... â_{t+K} from the
        state, one row per call. The chunk made j steps ago predicted the next step at offset
        j + 1; the predictions weigh exp(-chunk_decay * i), i = 0 for the oldest. Element-wise
        over rows, so a row keeps its bits whatever the batch.
        """
        rows = [self.model.predict_chunk(self._state[r:r + 1].clone()) for r in range(prediction.shape[0])]
        chunk = torch.cat((prediction[:, None], torch.cat(rows)), dim=1)  # [B, K, J]
        self._chunks = [chunk, *self._chunks][:chunk.shape[1]]
        n, decay = len(self._chunks), float(self.checkpoint.model_config.chunk_decay)
        weights = [math.exp(-decay * (n - 1 - j)) for j in range(n)]  # newest first: the oldest has i = 0
        total = sum(weights)
        command = self._chunks[0][:, 0] * (weights[0] / total)
        for j in range(1, n):
            command = command + self._chunks[j][:, j] * (weights[j] / total)
        return command

    def _run_model(self, image: np.ndarray, sensor: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The network on uint8 frames [B, H, W, 3] and normalised joints [B, J], row by row in effect.

        Returns the prediction [B, J] and the state [B, D] that B separate one-row steps
        would. Frames are encoded in blocks of :data:`MODEL_ROWS` rows (the last one padded
        with zero frames); every ``model.step`` gets one row, so ``self._carry`` keeps one
        carry per row.
        """
        rows, n = MODEL_ROWS, image.shape[0]
        blocks = -(-n // rows)
        pixels = torch.from_numpy(image).to(self.device)  # uint8 [B, H, W, C]
        if blocks * rows > n:
            pixels = torch.cat((pixels, pixels.new_zeros((blocks * rows - n, *pixels.shape[1:]))))
        features = []
        for b in range(blocks):
            # New tensors, never views at an offset: every call sees the same shapes, strides and alignment.
            frames = image_input(pixels[b * rows:(b + 1) * rows])  # [rows, C, H, W]
            encoded = self.model.encode(frames) if self._encode_in_blocks else torch.cat(
                [self.model.encode(frames[r:r + 1].clone()) for r in range(rows)])
            features.append(encoded)
        feature = torch.cat(features)  # [blocks * rows, E]
        carries: list[Any] = [None] * n if self._carry is None else self._carry
        predictions, states = [], []
        for r in range(n):
            prediction, state, carries[r] = self.model.step(feature[r:r + 1].clone(), sensor[r:r + 1].clone(), carries[r])
            predictions.append(prediction)
            states.append(state)
        self._carry = carries
        return torch.cat(predictions), torch.cat(states)
