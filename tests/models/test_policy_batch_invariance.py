"""Policy.step is batch-invariant: a row gets the same bits whatever batch it is stepped in.

Each trial is stepped alone (batch 1), then inside batches of other sizes, at other
places and next to other trials; its commands and states must be equal bit for bit, at
every step (so the recurrent state is covered). One torch thread, as the stages run.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from movgrasp.models import EncoderConfig, JointNormalizer, ModelConfig, Policy, build_model, save_checkpoint
from movgrasp.models.checkpoint import checkpoint_meta
from movgrasp.models.networks import MODEL_KINDS

from tiny_data import tiny_model_config

TRIALS, STEPS = 11, 4
#: Which trials are stepped together, in which order: batch sizes below and above
#: MODEL_ROWS (full and padded blocks), each trial at several places and next to
#: different neighbours.
LAYOUTS = [
    list(range(TRIALS)),
    list(range(TRIALS))[::-1],
    [3, 9, 0, 5, 10, 1, 6],
    [8, 3],
    [2, 7, 4, 0, 10],
]


def _policy(tmp_path: Path, cfg: ModelConfig, **kw) -> Policy:
    torch.manual_seed(0)
    model = build_model(cfg)
    normalizer = JointNormalizer(np.array([-1.5, -1.5, -1.5, -1.5, 0.0], np.float32), np.array([1.5] * 4 + [0.02], np.float32))
    meta = checkpoint_meta(name=cfg.kind, method="proposed", seed=0, model_config=cfg, train_config={},
                           joint_input=kw.pop("joint_input", "measured"), normalizer=normalizer)
    save_checkpoint(tmp_path / "p.ckpt", model, meta)
    return Policy.from_checkpoint(tmp_path / "p.ckpt", **kw)


def _inputs(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    images = rng.integers(0, 256, (TRIALS, STEPS, 64, 128, 3), dtype=np.uint8)
    joints = rng.uniform(-1.0, 1.0, (TRIALS, STEPS, 5)).astype(np.float32)
    joints[..., 4] = rng.uniform(0.0, 0.02, (TRIALS, STEPS))
    return images, joints


def _run(policy: Policy, images: np.ndarray, joints: np.ndarray, ids: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Commands and states [len(ids), STEPS, ...] of trials ``ids`` stepped together in this order."""
    policy.reset(batch_size=len(ids))
    commands, states = [], []
    for t in range(STEPS):
        commands.append(policy.step(images[ids, t], joints[ids, t]))
        states.append(policy.state)
    return np.stack(commands, 1), np.stack(states, 1)


CASES = {
    **{kind: dict(cfg=tiny_model_config(kind)) for kind in MODEL_KINDS},
    "cnn-encoder": dict(cfg=tiny_model_config("lstm", encoder="cnn")),
    "centroid-encoder": dict(cfg=tiny_model_config("gru", encoder="centroid")),
    "opponent-colour": dict(cfg=ModelConfig(kind="gru", encoder=EncoderConfig(channels=[4, 8], strides=[2, 2], num_keypoints=4, colour="opponent"), hidden_dim=7)),
    "paper-lstm": dict(cfg=ModelConfig(kind="lstm")),
    "mixing": dict(cfg=tiny_model_config("lstm"), input_mixing=0.5),
    "previous-command": dict(cfg=tiny_model_config("tdnn"), joint_input="previous_command"),
    "chunks": dict(cfg=dataclasses.replace(tiny_model_config("tdnn"), chunk=3, chunk_decay=0.5)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_batched_rows_equal_rows_stepped_alone(tmp_path, case):
    settings = dict(CASES[case])
    policy = _policy(tmp_path, settings.pop("cfg"), **settings)
    images, joints = _inputs()
    alone = [_run(policy, images, joints, [i]) for i in range(TRIALS)]
    for ids in LAYOUTS:
        size = len(ids)
        commands, states = _run(policy, images, joints, ids)
        for row, trial in enumerate(ids):
            assert np.array_equal(commands[row], alone[trial][0][0]), f"{case}: trial {trial} at row {row} of {size}"
            assert np.array_equal(states[row], alone[trial][1][0]), f"{case}: state of trial {trial} at row {row} of {size}"


def test_unbatched_step_equals_a_batch_of_one(tmp_path):
    policy = _policy(tmp_path, tiny_model_config("lstm"))
    images, joints = _inputs(1)
    batched = _run(policy, images, joints, [4])[0][0]
    policy.reset()
    single = np.stack([policy.step(images[4, t], joints[4, t]) for t in range(STEPS)])
    assert np.array_equal(single, batched)
