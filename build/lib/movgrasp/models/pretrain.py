"""Two-stage training: the image encoder learned first, as an autoencoder of the frames.

The paper trains its CNN and LSTM end to end. Here, on 27 sequences that reuse 420
frames, end-to-end training often leaves the encoder blind to the object: teacher-forced,
the measured joints predict the next command almost everywhere, so the joint loss gives
the image little gradient (``reports/ablations.md``). The authors' lab's classic CAE-RNN
(Ito et al. 2022; EIPL ``BasicCAE``) learns the image features first, as a convolutional
autoencoder, and only then the recurrent policy on top. This module is that first stage:

- the encoder (``cnn`` or ``keypoint``, :mod:`movgrasp.models.encoders`) maps a frame to
  its feature vector f_t, and a throw-away decoder (a linear layer to the last
  convolution's grid, then upsampling convolutions) reconstructs the frame from f_t
  alone, so f_t must hold what varies between frames: the arm and the object;
- the frames are shifted by up to ``shift_px`` pixels (replicate padding), a random
  shift as in DrQ-v2 / robomimic, so no single frame can be memorised by position;
- the object covers 24–126 of 8192 pixels: pixels that differ from the training set's
  median frame (what moves) weigh ``1 + motion_weight`` in the squared error, so the
  reconstruction cannot ignore the object.

With ``freeze`` the encoder then stays fixed while the policy is trained (CAE-RNN);
without it the policy stage fine-tunes it. ``steps: 0`` is the paper's end-to-end
training. Random draws use a generator of their own, seeded by the run's seed, so the
stage leaves the global generator (and with it everything after) as it found it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from movgrasp.errors import ConfigError
from movgrasp.models.encoders import EncoderConfig, conv_output_size, image_input


@dataclass
class PretrainConfig:
    """Encoder pre-training (``train.pretrain`` in the config); ``steps: 0`` = none (the paper)."""

    steps: int = 0  # Adam steps of the autoencoder stage
    batch_size: int = 64  # frames per step
    lr: float = 1e-3
    shift_px: int = 4  # random shift of each frame by up to this many pixels
    motion_weight: float = 20.0  # extra squared-error weight of pixels that differ from the median frame
    motion_threshold: float = 0.1  # a pixel "moves" when |frame - median| summed over RGB in [0, 1] exceeds this
    freeze: bool = False  # keep the pre-trained encoder fixed while the policy is trained (CAE-RNN)

    def validate(self, key: str = "train.pretrain") -> None:
        for name in ("steps", "shift_px"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{key}.{name}: {getattr(self, name)} must be >= 0")
        if self.batch_size < 1:
            raise ConfigError(f"{key}.batch_size: {self.batch_size} must be >= 1")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ConfigError(f"{key}.lr: {self.lr} must be a positive number")
        if not self.motion_weight >= 0:
            raise ConfigError(f"{key}.motion_weight: {self.motion_weight} must be >= 0")
        if not self.motion_threshold > 0:
            raise ConfigError(f"{key}.motion_threshold: {self.motion_threshold} must be > 0")
        if self.freeze and self.steps == 0:
            raise ConfigError(f"{key}.freeze: true needs {key}.steps > 0 (a frozen untrained encoder sees nothing)")


class FrameDecoder(nn.Module):
    """f_t [F, E] -> frame [F, 3, h1, w1] in [0, 1]: the encoder's convolutions in reverse.

    The frame is reconstructed at the resolution of the encoder's first convolution
    (32 x 64 for the 64 x 128 camera with stride 2): the object still covers 6-30 of its
    pixels, and the full-resolution layer would make the stage several times slower.
    """

    def __init__(self, feature_dim: int, cfg: EncoderConfig, image_height: int, image_width: int, out_channels: int = 3) -> None:
        super().__init__()
        sizes = [(image_height, image_width)]
        for stride in cfg.strides:
            h, w = sizes[-1]
            sizes.append((conv_output_size(h, cfg.kernel_size, int(stride)), conv_output_size(w, cfg.kernel_size, int(stride))))
        self.output_size = sizes[1]
        self.grid = (int(cfg.channels[-1]), *sizes[-1])
        self.project = nn.Sequential(nn.Linear(feature_dim, math.prod(self.grid)), nn.LeakyReLU(cfg.negative_slope))
        channels = [int(c) for c in cfg.channels]
        layers: list[nn.Module] = []
        # Back through the convolutions after the first: layer i's input size and channels.
        for i in range(len(channels) - 1, 0, -1):
            layers += [
                nn.Upsample(size=sizes[i], mode="nearest"),
                nn.Conv2d(channels[i], channels[i - 1], cfg.kernel_size, padding=cfg.kernel_size // 2),
                nn.LeakyReLU(cfg.negative_slope),
            ]
        layers.append(nn.Conv2d(channels[0], out_channels, cfg.kernel_size, padding=cfg.kernel_size // 2))
        self.layers = nn.Sequential(*layers)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        x = self.project(features).reshape(len(features), *self.grid)  # [F, C, h, w]
        return torch.sigmoid(self.layers(x))  # [F, 3, h1, w1]


def _shifted(images: torch.Tensor, pad: int, generator: torch.Generator) -> torch.Tensor:
    """Each frame of [F, C, H, W] shifted by its own random offset in [-pad, pad] (replicate border)."""
    if pad == 0:
        return images
    f, _, h, w = images.shape
    padded = F.pad(images, (pad, pad, pad, pad), mode="replicate")
    offsets = torch.randint(0, 2 * pad + 1, (f, 2), generator=generator)
    return torch.stack([padded[i, :, dy:dy + h, dx:dx + w] for i, (dy, dx) in enumerate(offsets.tolist())])


def motion_weights(frames: np.ndarray, cfg: PretrainConfig) -> torch.Tensor:
    """float32 [F, 1, H, W]: 1 + motion_weight where a pixel differs from the median frame."""
    images = frames.astype(np.float32) / 255.0  # [F, H, W, 3]
    median = np.median(images, axis=0)
    moving = np.abs(images - median).sum(axis=-1) > cfg.motion_threshold  # [F, H, W]
    return torch.from_numpy(1.0 + cfg.motion_weight * moving.astype(np.float32))[:, None]


def pretrain_encoder(
    encoder: nn.Module,
    encoder_cfg: EncoderConfig,
    frames: np.ndarray,
    cfg: PretrainConfig,
    seed: int,
    image_height: int,
    image_width: int,
) -> dict[str, float]:
    """Train ``encoder`` in place as the front half of an autoencoder of ``frames`` (uint8 [F, H, W, 3]).

    Returns the motion-weighted reconstruction loss of the first and the last step.
    """
    cfg.validate()
    generator = torch.Generator().manual_seed(int(seed))
    fork = torch.random.fork_rng(devices=[])  # the decoder's initialisation must not move the global generator
    with fork:
        torch.manual_seed(int(seed) + 7919)
        decoder = FrameDecoder(encoder.output_dim, encoder_cfg, image_height, image_width, frames.shape[-1])
    images = image_input(torch.from_numpy(np.ascontiguousarray(frames)))  # [F, 3, H, W]
    weights = motion_weights(frames, cfg)
    stacked = torch.cat((images, weights), dim=1)  # shifted together, so the weights stay on their pixels
    optimizer = torch.optim.Adam([*encoder.parameters(), *decoder.parameters()], lr=cfg.lr)
    losses: list[float] = []
    encoder.train()
    for _ in range(cfg.steps):
        ids = torch.randint(0, len(images), (min(cfg.batch_size, len(images)),), generator=generator)
        batch = _shifted(stacked[ids], cfg.shift_px, generator)
        x, w = batch[:, :3], batch[:, 3:]
        reconstruction = decoder(encoder(x.contiguous(memory_format=torch.channels_last)))
        target = F.adaptive_avg_pool2d(batch, decoder.output_size)  # frame and weights at the decoder's size
        x, w = target[:, :3], target[:, 3:]
        loss = ((reconstruction - x).pow(2) * w).mean() / w.mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    if not losses:
        return {}
    if not all(math.isfinite(v) for v in losses):
        raise ConfigError("train.pretrain: the reconstruction loss became NaN or infinite; lower train.pretrain.lr")
    return {"pretrain_loss_first": losses[0], "pretrain_loss_last": float(np.mean(losses[-20:]))}


__all__ = ["FrameDecoder", "PretrainConfig", "motion_weights", "pretrain_encoder"]
