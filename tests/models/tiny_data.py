"""Tiny synthetic datasets and model configs for the model tests.

A red square moves across a 64x128 frame; the commanded joints follow its position and
the measured joints lag one step behind the command, as a follower servo does.
"""

from __future__ import annotations

import numpy as np

from movgrasp.data.dataset import SequenceDataset
from movgrasp.models import EncoderConfig, ModelConfig


def make_dataset(
    n_sources: int = 2,
    steps: int = 20,
    n_sequences: int = 4,
    image_shape: tuple[int, int, int] = (64, 128, 3),
    name: str = "proposed",
    speed: int = 5,
) -> SequenceDataset:
    h, w, _ = image_shape
    frames, commands = [], []
    for s in range(n_sources):
        for t in range(steps):
            image = np.full(image_shape, 40, dtype=np.uint8)
            x = min(4 + speed * t, w - 9)
            y = min(8 + 16 * s, h - 9)
            image[y : y + 8, x : x + 8] = (220, 30, 30)
            frames.append(image)
            grip = 0.02 if t < steps * 3 // 4 else 0.005
            commands.append([x / w, y / h, 0.05 * t, -0.3 + 0.1 * s, grip])
    frames = np.stack(frames)
    commands = np.asarray(commands, dtype=np.float32)
    joints = np.concatenate([commands[:1], commands[:-1]])  # one step of lag
    for s in range(n_sources):
        joints[s * steps] = commands[s * steps]
    source = np.arange(n_sequences, dtype=np.int32) % n_sources
    delay = (np.arange(n_sequences) // n_sources) * 2
    frame_index = source[:, None] * steps + np.clip(np.arange(steps)[None, :] - delay[:, None], 0, steps - 1)
    mask = np.ones((n_sequences, steps), dtype=bool)
    mask[-1, -3:] = False  # end padding on the last sequence
    frame_index[-1, -3:] = frame_index[-1, -4]
    frame_index = frame_index.astype(np.int32)
    meta = {
        "format": 1,
        "name": name,
        "fps": 10.0,
        "length": steps,
        "sources": [{"file": f"raw/{s}.npz", "steps": steps, "frame_offset": s * steps, "meta": {}} for s in range(n_sources)],
        "config": {},
        "cropped_steps": [0] * n_sequences,
    }
    return SequenceDataset(
        frames=frames,
        frame_index=frame_index,
        joints=joints[frame_index],
        commands=commands[frame_index],
        mask=mask,
        source=source,
        speed_ratio=np.ones(n_sequences, dtype=np.float32),
        delay_steps=delay.astype(np.int32),
        meta=meta,
    ).validate()


def tiny_model_config(kind: str = "lstm", encoder: str = "keypoint") -> ModelConfig:
    return ModelConfig(
        kind=kind,
        encoder=EncoderConfig(kind=encoder, channels=[4, 8], strides=[2, 2], num_keypoints=4, feature_dim=6),
        hidden_dim=12,
        mlp_dims=[16],
    )


def assert_policy_steps_as_forward(path, model, ds: SequenceDataset, ids=(0, 3)) -> None:
    """Save ``model`` to ``path``; its run-time Policy, stepped over sequences ``ids``, equals the batched forward."""
    import torch

    from movgrasp.models import JointNormalizer, Policy, save_checkpoint
    from movgrasp.models.checkpoint import checkpoint_meta

    normalizer = JointNormalizer.fit([ds.joints, ds.commands], [ds.mask, ds.mask])
    meta = checkpoint_meta(name=model.kind, method="proposed", seed=0, model_config=model.cfg, train_config={},
                           joint_input="measured", normalizer=normalizer)
    save_checkpoint(path, model, meta)
    policy = Policy.from_checkpoint(path, expected_kind=model.kind, input_mixing=1.0)
    ids = list(ids)
    images = torch.from_numpy(ds.frames).permute(0, 3, 1, 2).float() / 255
    with torch.no_grad():
        features = model.encode(images)[torch.from_numpy(ds.frame_index[ids]).long()]
        want = normalizer.denormalize(model(features, normalizer.normalize(torch.from_numpy(ds.joints[ids]))).joints).numpy()
    policy.reset(batch_size=len(ids))
    got = np.stack([policy.step(ds.frames[ds.frame_index[ids, t]], ds.joints[ids, t]) for t in range(ds.length)], 1)
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=1e-4)
