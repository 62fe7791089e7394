"""Shared fixtures: the real twin, and a real (tiny, quickly trained) policy.

The policy is trained with the models package's own API (``train_model``) on three
demonstrations recorded in the twin by its ground-truth controller (lanes A, C, E at
50 rpm), a few epochs only: good enough to drive the arm, never to grasp reliably.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parent))  # scripted.py (also for spawned workers)

from movgrasp.rollout.backends import make_sim_env, sim_arm_facts, sim_reset_options  # noqa: E402
from movgrasp.rollout.eval_config import EventConfig  # noqa: E402
from movgrasp.rollout.policy_sources import IdealPolicy  # noqa: E402
from movgrasp.rollout.grid import TrialSpec  # noqa: E402
from movgrasp.rollout.loop import LoopConfig, run_trial  # noqa: E402


@pytest.fixture(scope="session")
def world():
    from movgrasp.world import WorldConfig

    return WorldConfig()


@pytest.fixture(scope="session")
def env(world):
    env = make_sim_env(world, 140)
    yield env
    env.close()


@pytest.fixture(scope="session")
def arm(env):
    return sim_arm_facts(env)


def make_trial(condition="fixed-50", lane="C", obj="red_cylinder", trial=0, seed=100000, event="none",
               steps=140, task="table1") -> TrialSpec:
    return TrialSpec(task, condition, lane, obj, trial, seed, event, steps, "taught" if lane in "ACE" else "untaught")


def options(trial: TrialSpec, world) -> dict:
    return sim_reset_options(trial, world, EventConfig())


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory, world):
    """Path of a tiny lstm checkpoint trained for a few epochs on three twin demonstrations."""
    import torch

    from movgrasp.data.dataset import SequenceDataset, save_dataset
    from movgrasp.models import EncoderConfig, ModelConfig
    from movgrasp.models.lightning_module import TrainConfig, TrainerConfig
    from movgrasp.models.training import train_model

    root = tmp_path_factory.mktemp("tiny_policy")
    env = make_sim_env(world, 140)
    frames, joints, commands = [], [], []
    for k, lane in enumerate("ACE"):
        trial = make_trial(lane=lane, seed=k)  # teaching seeds 0.. (evaluation uses 100000+)
        log = run_trial(env, IdealPolicy(), trial.trial_seed, options(trial, world), 140, LoopConfig(record_images=True))
        frames.append(log.images)
        joints.append(log.joints)
        commands.append(log.commands)
    env.close()
    n, t = 3, 140
    frame_index = (np.arange(n)[:, None] * t + np.arange(t)[None, :]).astype(np.int32)
    ds = SequenceDataset(
        frames=np.concatenate(frames),
        frame_index=frame_index,
        joints=np.stack(joints).astype(np.float32),
        commands=np.stack(commands).astype(np.float32),
        mask=np.ones((n, t), dtype=bool),
        source=np.arange(n, dtype=np.int32),
        speed_ratio=np.ones(n, dtype=np.float32),
        delay_steps=np.zeros(n, dtype=np.int32),
        meta={
            "format": 1, "name": "proposed", "fps": 10.0, "length": t, "config": {}, "cropped_steps": [0] * n,
            "sources": [{"file": f"raw/{k}.npz", "steps": t, "frame_offset": k * t, "meta": {}} for k in range(n)],
        },
    ).validate()
    save_dataset(root / "proposed.npz", ds)
    save_dataset(root / "test.npz", ds)
    model_cfg = ModelConfig(
        kind="lstm",
        encoder=EncoderConfig(kind="keypoint", channels=[4, 8], strides=[2, 2], num_keypoints=4, feature_dim=6),
        hidden_dim=12,
    )
    threads = torch.get_num_threads()
    try:
        train_model(
            name="lstm", method="proposed", seed=0, model_cfg=model_cfg,
            train_cfg=TrainConfig(max_epochs=5, num_threads=1, resume=False),
            trainer_cfg=TrainerConfig(), train_path=root / "proposed.npz", val_path=root / "test.npz",
            out_dir=root / "proposed-lstm-s0",
        )
    finally:
        torch.set_num_threads(threads)
    return root / "proposed-lstm-s0" / "last.ckpt"  # written at the end of every run


@pytest.fixture(scope="module")
def conf():
    """``conf/eval/default.yaml`` as a plain mapping (``eval_grid.load_eval_conf``)."""
    from eval_grid import load_eval_conf

    return load_eval_conf()
