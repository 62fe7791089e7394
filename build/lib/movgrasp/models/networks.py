"""Motion-generation models: (i_t, a_t) -> â_{t+1} (paper section III-B and its Fig. 7).

Every model reads a camera frame i_t (through an image encoder, f_t = CNN(i_t)) and the
joint vector a_t, and predicts the next joint command â_{t+1}. All work in normalised
joint units; :class:`movgrasp.models.runtime.Policy` converts to and from real units.

``lstm``  the paper's model: f_t ⊕ a_t -> LSTM (hidden 50, the size the paper's PCA
          shows) -> linear -> â_{t+1}.
``gru``   the same with a GRU (the paper names GRU as an alternative recurrent layer).
``ffn``   the paper's non-recurrent baseline (Fig. 7a, as in Levine et al. 2016):
          f_t ⊕ a_t -> MLP -> ``pre_output`` (the layer whose output the paper's PCA
          shows, the red box) -> linear -> â_{t+1}. It sees one frame only.
``tdnn``  the paper's proposed fix for that baseline (section V, after Noda et al. 2014):
          the same feed-forward net fed f_{t-1} ⊕ f_t ⊕ a_t (at t = 0, f_{-1} = f_0).

``feature_velocity`` g > 0 (lstm, gru; off in the paper) also feeds the recurrent layer
the scaled feature change g (f_t - f_{t-1}) (zero at t = 0): the object's image velocity
as an input, where otherwise the layer must difference its own inputs to tell the belt
speed (the paper's section V remark that one image cannot tell speed).

Each model exposes its internal state at every step (LSTM h, GRU h, or the
``pre_output`` activation), which the PCA analysis and ``Policy.state`` read.

Shapes: B sequences (or parallel trials), T steps, E = feature size, J = joint count,
D = state size (``hidden_dim``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping, NamedTuple

import torch
from torch import nn

from movgrasp.configs import config_from_mapping
from movgrasp.errors import ConfigError
from movgrasp.models.action_space import ACTION_SPACES
from movgrasp.models.encoders import EncoderConfig, build_encoder
from movgrasp.vocabulary import IMAGE_SHAPE

MODEL_KINDS = ("lstm", "gru", "ffn", "tdnn")
MIXING_MODES = ("blend", "sample")
GRIPPER_MODES = ("continuous", "hysteresis")


@dataclass
class GripperConfig:
    """How the run-time policy turns the predicted gripper command into the one it sends.

    ``continuous`` sends the prediction as it is (the paper). ``hysteresis`` treats the
    gripper as the open/close decision it is (EIPL's robosuite controller, notes §6): the
    command is sent fully closed once the prediction has gone ``close_above`` of the way
    from the open to the closed end of the training data, and fully open again only once
    it falls back below ``open_below``. MSE on a switch of uncertain timing trains a ramp;
    sent as a ramp, the fingers squeeze before the object is between them, and a dip of
    the ramp after the grasp lets the object go.
    """

    mode: str = "continuous"  # continuous | hysteresis
    close_above: float = 0.7  # fraction of the open -> closed range
    open_below: float = 0.3

    def validate(self, key: str) -> None:
        if self.mode not in GRIPPER_MODES:
            raise ConfigError(f"{key}.mode: {self.mode!r} (allowed: {', '.join(GRIPPER_MODES)})")
        if not 0.0 <= self.open_below <= self.close_above <= 1.0:
            raise ConfigError(
                f"{key}: open_below {self.open_below} and close_above {self.close_above} must satisfy "
                "0 <= open_below <= close_above <= 1"
            )


@dataclass
class ModelConfig:
    """One entry of the model catalogue (``models.<name>`` in the config)."""

    kind: str = "lstm"  # lstm | gru | ffn | tdnn
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    hidden_dim: int = 50  # LSTM/GRU state size, or the size of the ffn/tdnn `pre_output` layer
    mlp_dims: list[int] = field(default_factory=lambda: [100])  # ffn/tdnn: hidden layers before `pre_output`
    negative_slope: float = 0.01  # LeakyReLU slope of the ffn/tdnn layers
    joint_dim: int = 5  # j1..j4 + gripper
    image_height: int = IMAGE_SHAPE[0]
    image_width: int = IMAGE_SHAPE[1]
    image_channels: int = IMAGE_SHAPE[2]
    predict_image: bool = False  # also predict the next frame (EIPL-style image loss); off in the paper config
    image_scale: int = 4  # the predicted next frame is the real one average-pooled by this factor
    gripper: GripperConfig = field(default_factory=GripperConfig)  # how the run-time policy sends the gripper command
    feature_velocity: float = 0.0  # lstm/gru: also feed g * (f_t - f_{t-1}); 0 = the paper's f_t ⊕ a_t only
    action_space: str = "joint"  # joint (the paper) | tool: the tool point's pose in and out (movgrasp.models.action_space)
    # lstm/gru: the recurrent state starts afresh every this many steps from the sequence's (episode's)
    # start, in training and at run time (robomimic's RNN horizon); 0 = never (the paper)
    memory_steps: int = 0
    # tdnn: the frames it reads, f_{t-frames+1} ... f_t (the paper's: 2, frames t-1 and t)
    frames: int = 2
    # Action chunks (ACT, Zhao et al. 2023): each step also predicts the commands after the next one,
    # â_{t+1} ... â_{t+chunk}, all in the loss; at run time the command sent for a step is the
    # weighted mean of every prediction made for it (temporal ensembling). 1 = the next command only (the paper)
    chunk: int = 1
    # The ensemble's weights exp(-chunk_decay * i), i = 0 for the oldest prediction (ACT's m): > 0 weighs
    # the older predictions more (smoother), < 0 the newer ones (quicker to react); 0 = a plain mean
    chunk_decay: float = 0.0

    def validate(self, key: str = "model") -> None:
        """Raise :class:`ConfigError` naming ``key`` on a value outside its allowed range."""
        if self.kind not in MODEL_KINDS:
            raise ConfigError(f"{key}.kind: {self.kind!r} is not a model kind (allowed: {', '.join(MODEL_KINDS)})")
        self.encoder.validate(f"{key}.encoder")
        if self.action_space not in ACTION_SPACES:
            raise ConfigError(f"{key}.action_space: {self.action_space!r} (allowed: {', '.join(ACTION_SPACES)})")
        if self.action_space == "tool" and self.joint_dim != 5:
            raise ConfigError(f"{key}.action_space: tool needs joint_dim 5 (j1..j4 + gripper), got {self.joint_dim}")
        self.gripper.validate(f"{key}.gripper")
        for name in ("hidden_dim", "joint_dim", "image_height", "image_width", "image_channels", "image_scale"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{key}.{name}: {getattr(self, name)} must be >= 1")
        if self.feature_velocity < 0.0:
            raise ConfigError(f"{key}.feature_velocity: {self.feature_velocity} must be >= 0 (0 = off)")
        if self.feature_velocity > 0.0 and self.kind not in ("lstm", "gru"):
            raise ConfigError(
                f"{key}.feature_velocity: {self.feature_velocity} applies to lstm and gru only "
                f"(a {self.kind} {'sees f_t-1 already' if self.kind == 'tdnn' else 'is the one-frame baseline'}); set it to 0"
            )
        if isinstance(self.memory_steps, bool) or not isinstance(self.memory_steps, int) or self.memory_steps < 0:
            raise ConfigError(f"{key}.memory_steps: {self.memory_steps!r} must be an integer >= 0 (0 = the state is never reset)")
        if self.memory_steps > 0 and self.kind not in ("lstm", "gru"):
            raise ConfigError(f"{key}.memory_steps: {self.memory_steps} applies to lstm and gru only (a {self.kind} has no "
                              "recurrent state); set it to 0")
        if isinstance(self.frames, bool) or not isinstance(self.frames, int) or self.frames < 2:
            raise ConfigError(f"{key}.frames: {self.frames!r} must be an integer >= 2 (a tdnn reads frames t-1 and t at least)")
        if self.frames != 2 and self.kind != "tdnn":
            raise ConfigError(f"{key}.frames: {self.frames} applies to tdnn only (a {self.kind} reads one frame per step); set it to 2")
        if isinstance(self.chunk, bool) or not isinstance(self.chunk, int) or self.chunk < 1:
            raise ConfigError(f"{key}.chunk: {self.chunk!r} must be an integer >= 1 (1 = the next command only)")
        if not math.isfinite(self.chunk_decay):
            raise ConfigError(f"{key}.chunk_decay: {self.chunk_decay} must be a finite number (0 = a plain mean)")
        if self.chunk_decay != 0.0 and self.chunk == 1:
            raise ConfigError(f"{key}.chunk_decay: {self.chunk_decay} applies with {key}.chunk > 1 only; set it to 0")
        if any(int(d) < 1 for d in self.mlp_dims):
            raise ConfigError(f"{key}.mlp_dims: {list(self.mlp_dims)} must be positive integers")
        if self.predict_image and (self.image_height % self.image_scale or self.image_width % self.image_scale):
            raise ConfigError(
                f"{key}.image_scale: {self.image_scale} must divide the image size "
                f"{self.image_height}x{self.image_width}"
            )

    @property
    def image_shape(self) -> tuple[int, int, int]:
        return (self.image_height, self.image_width, self.image_channels)

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        # The paper's values are left out, so the paper config's checkpoints keep their bytes.
        if self.action_space == "joint":
            del out["action_space"]
        if self.memory_steps == 0:
            del out["memory_steps"]
        if self.frames == 2:
            del out["frames"]
        if self.chunk == 1 and self.chunk_decay == 0.0:
            del out["chunk"], out["chunk_decay"]
        return out


# --------------------------------------------------------------------------- config parsing


def model_config_from_mapping(data: Any, key: str = "model") -> ModelConfig:
    """Parse and validate a :class:`ModelConfig` (``key`` is used in error messages)."""
    cfg = config_from_mapping(ModelConfig, data, key)
    cfg.validate(key)
    return cfg


# --------------------------------------------------------------------------- models


class SequenceOutput(NamedTuple):
    joints: torch.Tensor  # [B, T, J] predicted next joints â_{t+1} (normalised)
    states: torch.Tensor  # [B, T, D] internal state after each step
    images: torch.Tensor | None  # [B, T, C, H/s, W/s] predicted next frames, or None
    chunks: torch.Tensor | None = None  # [B, T, chunk - 1, J] the commands after: â_{t+2} ... â_{t+chunk}, or None


class MotionModel(nn.Module):
    """Common interface: ``encode`` frames once, then run ``forward`` or ``step``.

    ``forward`` runs whole sequences (training, offline analysis); ``step`` runs one
    control step with an explicit ``carry`` (the recurrent state, or the previous
    frame's features for ``tdnn``). Both give the same numbers for the same inputs.

    With ``chunk`` K > 1 a second head reads the same state and predicts the K - 1 commands
    after the next one (:meth:`predict_chunk`); the first head, and so ``step``, stay as they are.
    """

    kind = ""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.encoder = build_encoder(cfg.encoder, cfg.image_height, cfg.image_width, cfg.image_channels)
        self.feature_dim = self.encoder.output_dim
        self.joint_dim = cfg.joint_dim
        self.state_dim = cfg.hidden_dim
        self.image_decoder: nn.Module | None = None
        if cfg.predict_image:
            h, w = cfg.image_height // cfg.image_scale, cfg.image_width // cfg.image_scale
            self.image_decoder = nn.Sequential(nn.Linear(self.state_dim, cfg.image_channels * h * w), nn.Sigmoid())
            self._decoded_shape = (cfg.image_channels, h, w)

    # -- to implement per model
    def forward_parallel(self, features: torch.Tensor, joints: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """[B, T, E], [B, T, J] -> predictions [B, T, J], states [B, T, D], sensor inputs only."""
        raise NotImplementedError

    def step(self, feature: torch.Tensor, joint: torch.Tensor, carry: Any = None):
        """[B, E], [B, J], carry -> prediction [B, J], state [B, D], new carry (None = start)."""
        raise NotImplementedError

    # -- shared
    def encode(self, images: torch.Tensor) -> torch.Tensor:
        """Frames [F, C, H, W] scaled to [0, 1] -> features [F, E]."""
        return self.encoder(images)

    def _build_chunk_head(self) -> None:
        """The head of the commands after the next one; called last in ``__init__``, so that the
        other layers are initialised as without it."""
        k = int(self.cfg.chunk)
        self.chunk_head = nn.Linear(self.state_dim, (k - 1) * self.joint_dim) if k > 1 else None

    def predict_chunk(self, states: torch.Tensor) -> torch.Tensor:
        """States [..., D] -> the commands after the next one, [..., chunk - 1, J] (needs ``chunk`` > 1)."""
        return self.chunk_head(states).reshape(*states.shape[:-1], int(self.cfg.chunk) - 1, self.joint_dim)

    def decode_image(self, states: torch.Tensor) -> torch.Tensor:
        """States [..., D] -> predicted next frames [..., C, H/s, W/s] (needs ``predict_image``)."""
        return self.image_decoder(states).reshape(*states.shape[:-1], *self._decoded_shape)

    def forward(
        self,
        features: torch.Tensor,
        joints: torch.Tensor,
        mixing: float = 1.0,
        mixing_mode: str = "blend",
    ) -> SequenceOutput:
        """Run sequences: features [B, T, E], joint inputs [B, T, J] -> :class:`SequenceOutput`.

        ``mixing`` is EIPL's ``input_param`` p: from t = 1 the joint input is
        p * a_t + (1 - p) * â_t, the model's own previous prediction fed back
        (``blend``), or with ``sample`` a_t with probability p and â_t otherwise, per
        sequence and step. p = 1 uses the sensor only (and the fused fast path).
        """
        if mixing >= 1.0:
            predictions, states = self.forward_parallel(features, joints)
        else:
            predictions, states = self._forward_mixed(features, joints, float(mixing), mixing_mode)
        images = self.decode_image(states) if self.image_decoder is not None else None
        chunks = self.predict_chunk(states) if self.chunk_head is not None else None
        return SequenceOutput(predictions, states, images, chunks)

    def _forward_mixed(self, features, joints, mixing: float, mode: str):
        if mode not in MIXING_MODES:
            raise ConfigError(f"train.input_mixing_mode: {mode!r} (allowed: {', '.join(MIXING_MODES)})")
        carry = None
        previous = None
        predictions, states = [], []
        for t in range(features.shape[1]):
            joint = joints[:, t]  # [B, J]
            if previous is not None:
                if mode == "blend":
                    joint = mixing * joint + (1.0 - mixing) * previous
                else:
                    use_sensor = torch.rand(joint.shape[0], 1, device=joint.device) < mixing  # [B, 1]
                    joint = torch.where(use_sensor, joint, previous)
            previous, state, carry = self.step(features[:, t], joint, carry)
            predictions.append(previous)
            states.append(state)
        return torch.stack(predictions, dim=1), torch.stack(states, dim=1)


class RecurrentModel(MotionModel):
    """f_t ⊕ a_t (⊕ g (f_t - f_{t-1})) -> recurrent layer (hidden ``hidden_dim``) -> linear -> â_{t+1}.

    With ``memory_steps`` H > 0 the recurrent state is zero again at steps 0, H, 2H, ... of every
    sequence, in :meth:`forward_parallel` (the sequence cut into windows of H steps) and in
    :meth:`step` (the carry counts the steps), so the policy remembers at most the last H steps
    and must read the phase of the motion from what it sees, not from a clock started at t = 0.
    f_{t-1} (the velocity input) still comes from the step before, across a reset.
    """

    rnn_class: type[nn.RNNBase] = nn.LSTM

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__(cfg)
        self.memory_steps = int(cfg.memory_steps)
        self.velocity_gain = float(cfg.feature_velocity)
        width = self.feature_dim * (2 if self.velocity_gain > 0.0 else 1) + cfg.joint_dim
        self.rnn = self.rnn_class(width, cfg.hidden_dim, batch_first=True)
        self.head = nn.Linear(cfg.hidden_dim, cfg.joint_dim)
        self._build_chunk_head()

    def _inputs(self, features: torch.Tensor, previous: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
        """[..., E] f_t, [..., E] f_{t-1}, [..., J] a_t -> the recurrent layer's input."""
        if self.velocity_gain > 0.0:
            return torch.cat((features, joints, self.velocity_gain * (features - previous)), dim=-1)
        return torch.cat((features, joints), dim=-1)

    def forward_parallel(self, features, joints):
        previous = torch.cat((features[:, :1], features[:, :-1]), dim=1)  # [B, T, E] f_{t-1}, f_{-1} = f_0
        x = self._inputs(features, previous, joints)  # [B, T, I]
        h = self.memory_steps
        if h == 0:
            hidden, _ = self.rnn(x)  # [B, T, D]
            return self.head(hidden), hidden
        b, t, width = x.shape
        windows = -(-t // h)
        x = torch.cat((x, x.new_zeros(b, windows * h - t, width)), dim=1)  # [B, windows * H, I]
        hidden, _ = self.rnn(x.reshape(b * windows, h, width))  # [B * windows, H, D]: each window from a zero state
        hidden = hidden.reshape(b, windows * h, -1)[:, :t]  # [B, T, D]
        return self.head(hidden), hidden

    def step(self, feature, joint, carry=None):
        # One step with the recurrent layer's own weights through the fused cell
        # (torch.lstm_cell / gru_cell): the same function as the sequence call, with
        # far less per-call overhead (this loop also runs in training with feedback).
        # carry = (recurrent state, f_{t-1}, steps taken).
        rnn_carry, previous, steps = (None, feature, 0) if carry is None else carry
        x = self._inputs(feature, previous, joint)  # [B, E (+ E) + J]
        if rnn_carry is None or (self.memory_steps and steps % self.memory_steps == 0):
            zeros = x.new_zeros(x.shape[0], self.state_dim)
            rnn_carry = (zeros, zeros) if self.kind == "lstm" else zeros
        r = self.rnn
        if self.kind == "lstm":
            hidden, cell = torch.lstm_cell(x, rnn_carry, r.weight_ih_l0, r.weight_hh_l0, r.bias_ih_l0, r.bias_hh_l0)
            rnn_carry = (hidden, cell)  # ([B, D], [B, D])
        else:
            hidden = torch.gru_cell(x, rnn_carry, r.weight_ih_l0, r.weight_hh_l0, r.bias_ih_l0, r.bias_hh_l0)
            rnn_carry = hidden  # [B, D]
        return self.head(hidden), hidden, (rnn_carry, feature, steps + 1)


class LSTMModel(RecurrentModel):
    """The paper's model (Fig. 1b): CNN features ⊕ joints -> LSTM(50) -> next joints. State: h."""

    kind = "lstm"
    rnn_class = nn.LSTM


class GRUModel(RecurrentModel):
    """The paper's model with a GRU in place of the LSTM (section III-B). State: h."""

    kind = "gru"
    rnn_class = nn.GRU


class FeedForwardModel(MotionModel):
    """The paper's Fig. 7a baseline: (i_t, a_t) -> MLP -> ``pre_output`` -> â_{t+1}. State: ``pre_output``."""

    kind = "ffn"
    frames_in = 1

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__(cfg)
        layers: list[nn.Module] = []
        width = self.frames_in * self.feature_dim + cfg.joint_dim
        for dim in cfg.mlp_dims:
            layers += [nn.Linear(width, int(dim)), nn.LeakyReLU(cfg.negative_slope)]
            width = int(dim)
        self.mlp = nn.Sequential(*layers)
        # The layer just before the action output (the red box of the paper's Fig. 7a).
        self.pre_output = nn.Sequential(nn.Linear(width, cfg.hidden_dim), nn.LeakyReLU(cfg.negative_slope))
        self.head = nn.Linear(cfg.hidden_dim, cfg.joint_dim)
        self._build_chunk_head()

    def _predict(self, inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        state = self.pre_output(self.mlp(inputs))  # [..., D]
        return self.head(state), state

    def forward_parallel(self, features, joints):
        return self._predict(torch.cat((features, joints), dim=-1))

    def step(self, feature, joint, carry=None):
        prediction, state = self._predict(torch.cat((feature, joint), dim=-1))
        return prediction, state, None


class TimeDelayModel(FeedForwardModel):
    """The paper's proposed fix for the feed-forward baseline: frames t-1 and t (a TDNN).

    Input f_{t-1} ⊕ f_t ⊕ a_t; at the first step f_{-1} = f_0. With ``frames`` K > 2 the net reads
    f_{t-K+1} ⊕ ... ⊕ f_t ⊕ a_t, the frames before the first step taken as f_0 (the paper's section V
    remark: "images of the past few steps"). ``carry`` is the K - 1 frames before f_t, oldest first.
    """

    kind = "tdnn"

    def __init__(self, cfg: ModelConfig) -> None:
        self.frames_in = int(cfg.frames)
        super().__init__(cfg)

    def forward_parallel(self, features, joints):
        t = features.shape[1]
        padded = torch.cat([features[:, :1]] * (self.frames_in - 1) + [features], dim=1)  # [B, K - 1 + T, E]
        frames = [padded[:, k:k + t] for k in range(self.frames_in)]  # f_{t-K+1}, ..., f_t, each [B, T, E]
        return self._predict(torch.cat((*frames, joints), dim=-1))

    def step(self, feature, joint, carry=None):
        earlier = (feature,) * (self.frames_in - 1) if carry is None else carry
        prediction, state = self._predict(torch.cat((*earlier, feature, joint), dim=-1))
        return prediction, state, (*earlier[1:], feature)


MODEL_CLASSES: dict[str, type[MotionModel]] = {
    "lstm": LSTMModel,
    "gru": GRUModel,
    "ffn": FeedForwardModel,
    "tdnn": TimeDelayModel,
}


def build_model(cfg: ModelConfig | Mapping[str, Any], key: str = "model") -> MotionModel:
    """The model named by ``cfg.kind`` (a :class:`ModelConfig` or a plain mapping of one)."""
    if not isinstance(cfg, ModelConfig):
        cfg = model_config_from_mapping(cfg, key)
    else:
        cfg.validate(key)
    return MODEL_CLASSES[cfg.kind](cfg)
