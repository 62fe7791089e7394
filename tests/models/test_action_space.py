"""The tool-pose action space: kinematics round trip, training in it, the run-time policy's joints."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from movgrasp.errors import ConfigError
from movgrasp.models import Policy, load_checkpoint
from movgrasp.models.action_space import joints_from_tool, tool_from_joints
from movgrasp.models.datamodule import in_action_space
from movgrasp.models.lightning_module import TrainConfig, TrainerConfig
from movgrasp.models.networks import model_config_from_mapping
from movgrasp.models.training import train_model
from movgrasp.robot.kinematics import forward, inverse_down
from movgrasp.data.dataset import load_dataset

from tiny_data import tiny_model_config


def arm_postures() -> np.ndarray:
    """Joints [N, 5] of elbow-up postures over the belt's lanes, heights and pitches, gripper open or closed."""
    rows = []
    for x in (-0.10, -0.03, 0.05):
        for y in (0.12, 0.17, 0.22):
            for z in (0.02, 0.08):
                for pitch in (math.pi / 2, 1.2):
                    q = inverse_down(np.array([x, y, z]), pitch=pitch)
                    if q.reachable:
                        rows.append([*q.q, 0.017 if len(rows) % 2 else -0.01])
    assert len(rows) >= 24
    return np.asarray(rows)


def test_tool_pose_round_trip():
    q = arm_postures()
    pose = tool_from_joints(q)
    for row, p in zip(q, pose):
        np.testing.assert_allclose(p[:3], forward(row), atol=1e-12)
    np.testing.assert_allclose(pose[:, 3], q[:, 1] + q[:, 2] + q[:, 3], atol=1e-12)
    np.testing.assert_array_equal(pose[:, 4], q[:, 4])  # the gripper passes through
    np.testing.assert_allclose(joints_from_tool(pose), q, atol=1e-9)
    # any leading shape
    np.testing.assert_allclose(tool_from_joints(q[:24].reshape(4, 6, 5)).reshape(-1, 5), pose[:24], atol=0)


def test_the_paper_config_records_no_action_space():
    cfg = tiny_model_config()
    assert "action_space" not in cfg.to_dict()  # the paper config's checkpoints keep their bytes
    assert model_config_from_mapping(cfg.to_dict()).action_space == "joint"
    tool = dataclasses.replace(cfg, action_space="tool")
    assert tool.to_dict()["action_space"] == "tool"
    assert model_config_from_mapping(tool.to_dict()).action_space == "tool"


def test_bad_action_space_names_the_key():
    with pytest.raises(ConfigError, match=r"models.lstm.action_space: 'cartesian' \(allowed: joint, tool\)"):
        model_config_from_mapping({**tiny_model_config().to_dict(), "action_space": "cartesian"}, "models.lstm")
    with pytest.raises(ConfigError, match="models.lstm.action_space: tool needs joint_dim 5"):
        model_config_from_mapping({**tiny_model_config().to_dict(), "action_space": "tool", "joint_dim": 4}, "models.lstm")


def test_training_in_tool_space(datasets_dir, tmp_path):
    cfg = dataclasses.replace(tiny_model_config(), action_space="tool")
    out = tmp_path / "proposed-lstm-s0"
    metrics = train_model(
        name="lstm", method="proposed", seed=0, model_cfg=cfg,
        train_cfg=TrainConfig(max_epochs=3, lr=0.01, checkpoint_every_n_epochs=1), trainer_cfg=TrainerConfig(),
        train_path=datasets_dir / "proposed.npz", val_path=datasets_dir / "test.npz", out_dir=out,
    )
    assert np.isfinite(metrics["val_loss"])
    ckpt = load_checkpoint(out / "last.ckpt")
    assert ckpt.model_config.action_space == "tool"
    # The normaliser was fit in tool space: its bounds are the tool poses' (metres, pitch), not the joints'.
    ds = load_dataset(datasets_dir / "proposed.npz")
    tool = in_action_space(ds, "tool")
    real = np.concatenate([tool.joints[tool.mask], tool.commands[tool.mask]])
    np.testing.assert_allclose(np.asarray(ckpt.normalizer.lower), real.min(axis=0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(ckpt.normalizer.upper), real.max(axis=0), rtol=1e-5, atol=1e-6)
    assert in_action_space(ds, "joint") is ds
    # The run-time policy reads joints and sends joints: its command is the inverse kinematics of a tool pose.
    policy = Policy.from_checkpoint(out / "last.ckpt")
    policy.reset(1)
    frame_index = ds.frame_index[0]
    for t in range(3):
        command = policy.step(ds.frames[frame_index[t]], ds.joints[0, t])
        assert command.shape == (5,) and np.isfinite(command).all()
        np.testing.assert_allclose(joints_from_tool(tool_from_joints(command)), command, atol=1e-5)
