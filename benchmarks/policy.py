"""One control step of each policy, batch 1, one torch thread (paper section III-B, V).

``policy_step_ms`` (``_p50`` / ``_p99``) times :meth:`movgrasp.models.Policy.step` for each
model kind (``lstm``, ``gru``, ``ffn``, ``tdnn``): uint8 frame + joints in real units ->
next command, including the input checks, normalisation and the numpy round trip. The
frames fed are a teaching log's (real twin images: the spatial-softmax cost depends on
them only through denormals, which are flushed as in the evaluation).

``transformer_step_ms`` times :class:`TransformerPolicy`, what a user would pick instead of
the LSTM: the same image encoder, then a causal ``nn.TransformerEncoder`` over the whole
history of (f_t, a_t) tokens. Each step re-runs the encoder layers over all t tokens (no
key/value cache; the per-frame image features are kept, which favours the Transformer),
so its cost grows with t. This is the paper's real-time argument: a recurrent state costs
the same at every step, a Transformer over the history does not.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from benchmarks import summarize
from movgrasp.models import JointNormalizer, ModelConfig, Policy, build_model
from movgrasp.models.checkpoint import PolicyCheckpoint
from movgrasp.models.encoders import build_encoder


def untrained_policy(model_cfg: ModelConfig, normalizer: JointNormalizer, seed: int = 0) -> Policy:
    """A :class:`Policy` with freshly initialised weights (step time does not depend on training)."""
    torch.manual_seed(seed)
    model = build_model(model_cfg)
    ckpt = PolicyCheckpoint(
        path=Path(f"<untrained {model_cfg.kind}>"), name=model_cfg.kind, method="proposed", seed=seed,
        model_config=model_cfg, train_config={}, joint_input="measured", normalizer=normalizer, epoch=0,
        state_dict={k: v.clone() for k, v in model.state_dict().items()},
    )
    return Policy(ckpt)


def parameter_count(module: nn.Module) -> int:
    return int(sum(p.numel() for p in module.parameters()))


def step_times_ms(policy: Any, images: np.ndarray, joints: np.ndarray, episodes: int, warmup_steps: int = 20,
                  cpu: list[float] | None = None) -> list[float]:
    """Wall time (ms) of each ``policy.step`` over ``episodes`` replays of the log (batch 1).

    ``cpu``, when given, receives each step's CPU time of this thread (ms): a wall time far
    above it is time the thread spent waiting for a core (other processes), not computing.
    """
    policy.reset(1)
    for t in range(min(warmup_steps, len(images))):
        policy.step(images[t], joints[t])
    times = []
    for _ in range(episodes):
        policy.reset(1)
        for t in range(len(images)):
            cpu_start = time.thread_time()
            start = time.perf_counter()
            policy.step(images[t], joints[t])
            times.append((time.perf_counter() - start) * 1e3)
            if cpu is not None:
                cpu.append((time.thread_time() - cpu_start) * 1e3)
    return times


def _with_cpu(stat: dict[str, Any], cpu: list[float]) -> dict[str, Any]:
    c = summarize(cpu)
    stat["cpu_p50"], stat["cpu_p99"] = c["median"], c["p99"]
    return stat


class CausalTransformerNet(nn.Module):
    """Image encoder (as the lstm's) -> (f_t ⊕ a_t) tokens -> causal Transformer -> â_{t+1}.

    Sinusoidal positions (no parameters), pre-norm layers, no dropout. Sized by default to
    about the lstm model's parameter count (``d_model`` 32, 4 heads, feed-forward 64, 2 layers).
    """

    def __init__(self, cfg: ModelConfig, d_model: int = 32, heads: int = 4, ff_dim: int = 64, layers: int = 2,
                 max_steps: int = 1024) -> None:
        super().__init__()
        self.encoder = build_encoder(cfg.encoder, cfg.image_height, cfg.image_width, cfg.image_channels)
        self.embed = nn.Linear(self.encoder.output_dim + cfg.joint_dim, d_model)
        block = nn.TransformerEncoderLayer(d_model, heads, ff_dim, dropout=0.0, batch_first=True, norm_first=True)
        self.blocks = nn.TransformerEncoder(block, layers, enable_nested_tensor=False)
        self.head = nn.Linear(d_model, cfg.joint_dim)
        position = torch.arange(max_steps, dtype=torch.float32)[:, None]
        freq = torch.exp(torch.arange(0, d_model, 2, dtype=torch.float32) * (-math.log(10000.0) / d_model))
        table = torch.zeros(max_steps, d_model)
        table[:, 0::2] = torch.sin(position * freq)
        table[:, 1::2] = torch.cos(position * freq)
        self.register_buffer("positions", table, persistent=False)

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        """Inputs [B, T, E + J] -> predictions [B, T, J], each step seeing steps <= t only."""
        t = tokens.shape[1]
        x = self.embed(tokens) + self.positions[:t]
        mask = nn.Transformer.generate_square_subsequent_mask(t, device=tokens.device)
        return self.head(self.blocks(x, mask=mask, is_causal=True))


class TransformerPolicy:
    """:class:`Policy`-like wrapper: same input handling, history of tokens, naive re-encoding."""

    def __init__(self, net: CausalTransformerNet, normalizer: JointNormalizer) -> None:
        self.net = net.eval()
        self._lower, self._scale = normalizer.tensors()
        self._low = float(normalizer.low)
        self.reset(1)

    def reset(self, batch_size: int = 1) -> None:
        self._tokens: list[torch.Tensor] = []

    @torch.inference_mode()
    def step(self, image: np.ndarray, joints: np.ndarray) -> np.ndarray:
        frames = torch.from_numpy(np.asarray(image)[None]).permute(0, 3, 1, 2).float().div_(255.0)
        sensor = (torch.from_numpy(np.asarray(joints, dtype=np.float32)[None]) - self._lower) * self._scale + self._low
        self._tokens.append(torch.cat((self.net.encoder(frames), sensor), dim=-1))  # [1, E + J]
        history = torch.stack(self._tokens, dim=1)  # [1, t, E + J]
        prediction = self.net(history)[:, -1]  # the whole history re-encoded, last step kept
        return ((prediction - self._low) / self._scale + self._lower).numpy()[0].astype(np.float32)


def bench_policies(models: dict[str, ModelConfig], normalizer: JointNormalizer, images: np.ndarray,
                   joints: np.ndarray, episodes: int, lstm_policy: Policy | None = None) -> dict[str, Any]:
    """Step times and parameter counts of every model kind (``lstm_policy`` replaces the untrained lstm)."""
    out: dict[str, Any] = {}
    for name, cfg in models.items():
        policy = lstm_policy if (name == "lstm" and lstm_policy is not None) else untrained_policy(cfg, normalizer)
        cpu: list[float] = []
        stat = _with_cpu(summarize(step_times_ms(policy, images, joints, episodes, cpu=cpu)), cpu)
        stat["params"] = parameter_count(policy.model)
        stat["weights"] = "trained" if policy is lstm_policy else "untrained"
        out[name] = stat
    return out


def bench_transformer(cfg: ModelConfig, normalizer: JointNormalizer, images: np.ndarray, joints: np.ndarray,
                      episodes: int, seed: int = 0) -> dict[str, Any]:
    """Transformer step times over whole episodes, and at the last step (the longest history)."""
    torch.manual_seed(seed)
    net = CausalTransformerNet(cfg, max_steps=max(1024, len(images)))
    policy = TransformerPolicy(net, normalizer)
    cpu: list[float] = []
    times = step_times_ms(policy, images, joints, episodes, cpu=cpu)
    steps = len(images)
    per_step = np.asarray(times).reshape(episodes, steps)
    stat = _with_cpu(summarize(times), cpu)
    stat["params"] = parameter_count(net)
    stat["first_step_ms"] = round(float(np.median(per_step[:, 0])), 6)
    stat["last_step_ms"] = round(float(np.median(per_step[:, -1])), 6)
    stat["steps"] = steps
    stat["weights"] = "untrained"
    return stat


__all__ = [
    "CausalTransformerNet", "TransformerPolicy", "bench_policies", "bench_transformer", "parameter_count",
    "step_times_ms", "untrained_policy",
]
