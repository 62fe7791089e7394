"""Image encoders: camera frame i_t -> image feature vector f_t (paper section III-B).

The paper's model extracts image features with a CNN before the recurrent layer. Two
encoders are provided, chosen by :attr:`EncoderConfig.kind`:

``keypoint``
    A spatial-softmax keypoint encoder as in the authors' own library (EIPL, SARNN:
    Ichiwara et al., ICRA 2022; spatial softmax from Levine et al., JMLR 2016): a small
    convolution stack produces ``num_keypoints`` attention maps, and each map is
    reduced to the expected (x, y) position of its soft-argmax. f_t holds those
    coordinates, so it directly encodes *where* things are in the frame.
``cnn``
    A plain CNN as in EIPL's CNNRNN: the same convolution stack, flattened, then a
    linear layer to ``feature_dim`` features.
``centroid``
    No weights: f_t = (x, y, seen), the centroid of the frame's red pixels in [0, 1] and
    whether any are in view. A diagnostic, not a learned encoder: it gives the policy the
    object's image position as exactly as the pixels hold it (the taught object is red, as
    in the paper), so a design study can tell failures of perception from failures of
    control.

Shapes use F for the number of frames (unique frames during training, the batch at
run time), C/H/W for channels/height/width.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import nn

from movgrasp.errors import ConfigError
from movgrasp.vocabulary import MIN_OBJECT_PIXELS, RED_MARGIN

ENCODER_KINDS = ("keypoint", "cnn", "centroid")
#: ``rgb``: the frame as it is; ``opponent``: each pixel minus its mean over the three
#: channels (colour without brightness), so grey belt, floor and arm are near zero and a
#: coloured object stands out.
COLOUR_INPUTS = ("rgb", "opponent")


@dataclass
class EncoderConfig:
    """Image encoder hyper-parameters (``models.<name>.encoder`` in the config)."""

    kind: str = "keypoint"  # keypoint (EIPL SARNN spatial softmax) | cnn (EIPL CNNRNN) | centroid (red pixels, no weights)
    # Output channels of each convolution. EIPL's SARNN uses 16, 32 at full resolution;
    # here fewer channels and two stride-2 layers keep a full-batch training step near
    # 0.1 s and a control step well under 1 ms on a 2-core CPU.
    channels: list[int] = field(default_factory=lambda: [8, 16, 16])
    strides: list[int] = field(default_factory=lambda: [2, 2, 1])  # one per convolution
    kernel_size: int = 3
    negative_slope: float = 0.01  # LeakyReLU slope (EIPL's activation)
    num_keypoints: int = 8  # keypoint: number of attention maps; f_t has 2 * num_keypoints entries
    temperature: float = 1e-4  # keypoint: softmax temperature (EIPL SARNN default)
    feature_dim: int = 10  # cnn: size of f_t (EIPL CNNRNN uses 10)
    colour: str = "rgb"  # rgb | opponent: what the first convolution sees (COLOUR_INPUTS)

    def validate(self, key: str) -> None:
        """Raise :class:`ConfigError` naming ``key`` (e.g. ``models.lstm.encoder``) on a bad value."""
        if self.kind not in ENCODER_KINDS:
            raise ConfigError(f"{key}.kind: {self.kind!r} is not an encoder kind (allowed: {', '.join(ENCODER_KINDS)})")
        if self.colour not in COLOUR_INPUTS:
            raise ConfigError(f"{key}.colour: {self.colour!r} (allowed: {', '.join(COLOUR_INPUTS)})")
        if not self.channels or any(int(c) < 1 for c in self.channels):
            raise ConfigError(f"{key}.channels: {list(self.channels)} must be a non-empty list of positive integers")
        if len(self.strides) != len(self.channels) or any(int(s) < 1 for s in self.strides):
            raise ConfigError(
                f"{key}.strides: {list(self.strides)} must list one positive stride per entry of "
                f"{key}.channels ({len(self.channels)})"
            )
        if self.kernel_size < 1 or self.kernel_size % 2 == 0:
            raise ConfigError(f"{key}.kernel_size: {self.kernel_size} must be a positive odd integer")
        if self.num_keypoints < 1:
            raise ConfigError(f"{key}.num_keypoints: {self.num_keypoints} must be >= 1")
        if not self.temperature > 0:
            raise ConfigError(f"{key}.temperature: {self.temperature} must be > 0")
        if self.feature_dim < 1:
            raise ConfigError(f"{key}.feature_dim: {self.feature_dim} must be >= 1")

    @property
    def output_dim(self) -> int:
        """Size of f_t."""
        if self.kind == "centroid":
            return CentroidEncoder.OUTPUT_DIM
        return 2 * self.num_keypoints if self.kind == "keypoint" else self.feature_dim


def image_input(pixels: torch.Tensor) -> torch.Tensor:
    """The encoders' input from camera frames: uint8 [F, H, W, C] -> float32 [F, C, H, W] in [0, 1].

    The one place frames become floats (training batches, the run-time policy, the
    pretraining autoencoder, the attention probes). ``pixels`` must be uint8: ``.float()``
    then makes a new tensor, which the division by 255 overwrites in place.
    """
    return pixels.permute(0, 3, 1, 2).float().div_(255.0)


def conv_output_size(size: int, kernel_size: int, stride: int) -> int:
    """Spatial size after a convolution with padding ``kernel_size // 2``."""
    padding = kernel_size // 2
    return (size + 2 * padding - kernel_size) // stride + 1


class ConvStack(nn.Module):
    """Convolutions with LeakyReLU: [F, 3, H, W] -> [F, channels[-1], h, w] (``colour`` applied first)."""

    def __init__(self, in_channels: int, cfg: EncoderConfig) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c_in = in_channels
        for c_out, stride in zip(cfg.channels, cfg.strides):
            layers += [
                nn.Conv2d(c_in, int(c_out), cfg.kernel_size, stride=int(stride), padding=cfg.kernel_size // 2),
                nn.LeakyReLU(cfg.negative_slope),
            ]
            c_in = int(c_out)
        self.layers = nn.Sequential(*layers)
        self.out_channels = c_in
        self.opponent = cfg.colour == "opponent"

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if self.opponent:
            images = images - images.mean(dim=1, keepdim=True)
        # Channels-last input makes the CPU (oneDNN) convolutions of these narrow layers
        # about 40 % faster, forward and backward; a no-op when already in that layout.
        return self.layers(images.contiguous(memory_format=torch.channels_last))


class SpatialSoftmax(nn.Module):
    """Soft-argmax of each channel: [F, K, h, w] -> [F, K, 2] expected (x, y) in [0, 1].

    As EIPL's ``SpatialSoftmax`` (SARNN) and Levine et al. (2016): softmax over the
    h*w positions of each map at ``temperature``, then the probability-weighted mean
    of the pixel-centre coordinates.
    """

    def __init__(self, height: int, width: int, temperature: float) -> None:
        super().__init__()
        self.temperature = float(temperature)
        # Pixel-centre coordinates normalised to [0, 1]: [h*w] each. Not persistent:
        # they follow from the image size, which the checkpoint's config holds.
        ys, xs = torch.meshgrid(torch.linspace(0.0, 1.0, height), torch.linspace(0.0, 1.0, width), indexing="ij")
        self.register_buffer("pos_x", xs.reshape(-1), persistent=False)
        self.register_buffer("pos_y", ys.reshape(-1), persistent=False)

    def forward(self, maps: torch.Tensor) -> torch.Tensor:
        f, k, h, w = maps.shape
        attention = torch.softmax(maps.reshape(f, k, h * w) / self.temperature, dim=-1)  # [F, K, h*w]
        x = attention @ self.pos_x  # [F, K]
        y = attention @ self.pos_y  # [F, K]
        return torch.stack((x, y), dim=-1)  # [F, K, 2]


class KeypointEncoder(nn.Module):
    """Spatial-softmax keypoint encoder (EIPL SARNN's image encoder): [F, 3, H, W] -> [F, 2K]."""

    def __init__(self, cfg: EncoderConfig, image_height: int, image_width: int, in_channels: int = 3) -> None:
        super().__init__()
        self.convs = ConvStack(in_channels, cfg)
        # 1 attention map per keypoint, same resolution as the last convolution.
        self.keypoint_maps = nn.Conv2d(self.convs.out_channels, cfg.num_keypoints, cfg.kernel_size, padding=cfg.kernel_size // 2)
        h, w = image_height, image_width
        for stride in cfg.strides:
            h, w = conv_output_size(h, cfg.kernel_size, int(stride)), conv_output_size(w, cfg.kernel_size, int(stride))
        self.softmax = SpatialSoftmax(h, w, cfg.temperature)
        self.output_dim = 2 * cfg.num_keypoints

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        maps = self.keypoint_maps(self.convs(images))  # [F, K, h, w]
        return self.softmax(maps).flatten(1)  # [F, 2K] as (x1, y1, x2, y2, ...)


class CNNEncoder(nn.Module):
    """Plain CNN encoder (EIPL CNNRNN's image encoder): [F, 3, H, W] -> [F, feature_dim]."""

    def __init__(self, cfg: EncoderConfig, image_height: int, image_width: int, in_channels: int = 3) -> None:
        super().__init__()
        self.convs = ConvStack(in_channels, cfg)
        h, w = image_height, image_width
        for stride in cfg.strides:
            h, w = conv_output_size(h, cfg.kernel_size, int(stride)), conv_output_size(w, cfg.kernel_size, int(stride))
        self.project = nn.Sequential(
            nn.Flatten(1),  # [F, C*h*w]
            nn.Linear(self.convs.out_channels * h * w, cfg.feature_dim),
            nn.LeakyReLU(cfg.negative_slope),
        )
        self.output_dim = cfg.feature_dim

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.project(self.convs(images))  # [F, feature_dim]


class CentroidEncoder(nn.Module):
    """The red pixels' centroid, without weights: [F, 3, H, W] in [0, 1] -> [F, 3] as (x, y, seen).

    x and y are the mean column and row of the red pixels, scaled to [0, 1]; ``seen`` is 1
    when at least :data:`MIN_OBJECT_PIXELS` pixels are red, rising linearly from 0 below
    that (x = y = 0 when none are). Element-wise products and sums only, so each frame's
    features are the same bits whatever the batch.
    """

    OUTPUT_DIM = 3

    def __init__(self, cfg: EncoderConfig, image_height: int, image_width: int, in_channels: int = 3) -> None:
        super().__init__()
        if in_channels < 2:
            raise ConfigError(f"encoder.kind centroid: needs red and green channels, the frames have {in_channels}")
        self.output_dim = self.OUTPUT_DIM

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return red_centroid(images)


def red_centroid(images: torch.Tensor) -> torch.Tensor:
    """(x, y, seen) [F, 3] of the red pixels in frames [F, C, H, W] scaled to [0, 1].

    The :class:`CentroidEncoder`'s features, and the label of the object-keypoint loss
    (``train.object_keypoint_weight``): a red pixel's red channel exceeds its green one by
    :data:`RED_MARGIN`; x and y are their mean column and row scaled to [0, 1] (0 when
    none are red); ``seen`` rises linearly to 1 at :data:`MIN_OBJECT_PIXELS` red pixels.
    """
    _, _, height, width = images.shape
    cols = torch.linspace(0.0, 1.0, width, device=images.device, dtype=images.dtype)
    rows = torch.linspace(0.0, 1.0, height, device=images.device, dtype=images.dtype)
    red = ((images[:, 0] - images[:, 1]) > RED_MARGIN / 255.0).to(images.dtype)  # [F, H, W]
    count = red.sum(dim=(1, 2))
    safe = count.clamp(min=1.0)
    x = (red.sum(dim=1) * cols).sum(dim=1) / safe
    y = (red.sum(dim=2) * rows).sum(dim=1) / safe
    seen = (count / MIN_OBJECT_PIXELS).clamp(max=1.0)
    return torch.stack((x, y, seen), dim=1)


def build_encoder(cfg: EncoderConfig, image_height: int, image_width: int, in_channels: int = 3) -> nn.Module:
    """The encoder named by ``cfg.kind``."""
    if cfg.kind == "keypoint":
        return KeypointEncoder(cfg, image_height, image_width, in_channels)
    if cfg.kind == "cnn":
        return CNNEncoder(cfg, image_height, image_width, in_channels)
    if cfg.kind == "centroid":
        return CentroidEncoder(cfg, image_height, image_width, in_channels)
    raise ConfigError(f"encoder.kind: {cfg.kind!r} is not an encoder kind (allowed: {', '.join(ENCODER_KINDS)})")
