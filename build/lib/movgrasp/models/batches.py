"""A training batch: the collate that gathers each unique source frame once, and the masked losses."""

from __future__ import annotations

import numpy as np
import torch

from movgrasp.data.dataset import SequenceDataset
from movgrasp.models.encoders import image_input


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
            "change_step": torch.from_numpy(b.change_step),  # int64 [B], -1 = no speed change
        }
        self._last = (key, batch)
        return dict(batch)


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


#: The gripper's place in a joint vector: the last (``movgrasp.robot.base.JOINT_NAMES``).
GRIPPER = -1


def close_steps(commands: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """[B] the step at which each sequence closes the gripper; -1 where it never does.

    ``commands`` [B, T, J] in joint units (the gripper opens at larger values). A sequence
    closes at the first real step whose gripper command is past the middle of its swing from
    the first command to the smallest one.
    """
    gripper = commands[..., GRIPPER]  # [B, T]
    lowest = gripper.masked_fill(~mask, float("inf")).amin(dim=1)  # [B]
    first = gripper[:, 0]
    closed = (gripper < (0.5 * (first + lowest)).unsqueeze(1)) & mask  # [B, T]
    step = closed.to(torch.int64).argmax(dim=1)  # the first True, 0 where none
    return torch.where(closed.any(dim=1) & (lowest < first), step, torch.full_like(step, -1))


def closing_window_weights(
    commands: torch.Tensor, mask: torch.Tensor, weight: float, before: int, after: int
) -> torch.Tensor:
    """[B, T] weights: 1 + ``weight`` from ``before`` steps before each sequence's closing to ``after`` after it.

    The steps that decide a grasp (the last of the approach and the closing itself) are about
    a twentieth of a sequence; weighing them up makes the joint loss care where the hand is
    when it closes. Sequences that never close weigh 1 throughout.
    """
    close = close_steps(commands, mask)  # [B]
    t = torch.arange(commands.shape[1], device=commands.device).unsqueeze(0)  # [1, T]
    c = close.unsqueeze(1)
    window = (c >= 0) & (t >= c - before) & (t <= c + after) & mask
    return 1.0 + weight * window.to(commands.dtype)


__all__ = [
    "close_steps",
    "closing_window_weights",
    "masked_mse",
]
