"""Realistic synthetic inputs of the report stage: trials files, rollouts, training logs, states."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from movgrasp.io import save_npz, write_csv
from movgrasp.vocabulary import CONDITIONS, TRIAL_COLUMNS

TAUGHT = ("A", "C", "E")


def trial_rows(method, model, seed, rate, trials_per_cell=4, task="table1", conditions=CONDITIONS,
               lanes=("A", "B", "C", "D", "E"), obj="red_cylinder", rng=None, failure="late"):
    """Rows with ``rate(condition, lane)`` successes per cell (exact: round(rate * n))."""
    rows = []
    for condition in conditions:
        for lane in lanes:
            wins = int(round(rate(condition, lane) * trials_per_cell))
            for k in range(trials_per_cell):
                ok = k < wins
                rows.append({
                    "method": method, "model": model, "seed": seed, "task": task, "condition": condition,
                    "lane": lane, "positions": "taught" if lane in TAUGHT else "untaught", "object": obj,
                    "trial": k, "trial_seed": 100000 + 1000 * seed + k, "success": int(ok),
                    "failure": "" if ok else (failure(condition, lane, k) if callable(failure) else failure),
                    "grasp_time": f"{6.0 + 0.1 * k:.1f}" if ok else "", "episode_time": "14.0", "backend": "sim",
                })
    return rows


def write_trials(path: Path, rows) -> Path:
    frame = pd.DataFrame(rows, columns=list(TRIAL_COLUMNS))
    write_csv(path, frame)
    return path


def camera_frames(steps=140, speed_rpm=100.0, lane=2, grasp_step=60) -> np.ndarray:
    """A 64x128 camera view: grey belt, red object moving left to right, dark gripper closing on it."""
    images = np.zeros((steps, 64, 128, 3), dtype=np.uint8)
    images[:] = (200, 205, 210)
    images[:, 24:56, :] = (90, 90, 95)
    y = 28 + 6 * lane
    for t in range(steps):
        frame = images[t]
        x = int(min(t, grasp_step) * speed_rpm / 50.0 * 1.0)
        if t > grasp_step:
            yy = max(4, y - (t - grasp_step))
        else:
            yy = y
        frame[yy:yy + 6, max(0, x):max(0, x) + 6] = (200, 30, 30)
        gx = int(np.clip(100 - 0.5 * (t - grasp_step + 40), 60, 100))
        frame[max(0, yy - 12):yy - 2, gx:gx + 4] = (30, 30, 30)
    return images


def write_rollout(path: Path, images: np.ndarray, meta: dict) -> None:
    save_npz(path, images=images, meta=np.array(json.dumps(meta)))


def write_metrics(path: Path, epochs=30, start=0.2, decay=0.1, seed=0) -> None:
    """A Lightning CSVLogger file: train rows and val rows on separate lines, NaN elsewhere."""
    rng = np.random.default_rng(seed)
    rows = []
    step = 0
    for epoch in range(epochs):
        step += 4
        loss = start * np.exp(-decay * epoch) * (1 + 0.05 * rng.normal())
        rows.append({"epoch": epoch, "step": step, "train_loss": loss, "val_loss": np.nan})
        rows.append({"epoch": epoch, "step": step, "train_loss": np.nan, "val_loss": loss * 1.3})
    path.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(path, index=False)


def structured_states(seed=0, steps=140, dim=50, speed_weight=1.0, lane_weight=1.0, noise=0.02):
    """States of 9 patterns (3 speeds x 3 lanes) that start together and separate over time."""
    rng = np.random.default_rng(seed)
    speeds = np.repeat([1.0, 1.5, 2.0], 3)
    lanes = np.tile(np.array(["A", "C", "E"]), 3)
    lane_value = np.array([{"A": -1.0, "C": 0.0, "E": 1.0}[x] for x in lanes])
    t = np.linspace(0, 1, steps)
    basis = rng.normal(size=(4, dim)) / np.sqrt(dim) * 3
    ramp = 1 - np.exp(-5 * t)
    factors = np.stack([
        np.sin(2 * np.pi * t[None] * speeds[:, None]) * speed_weight * ramp,
        (speeds[:, None] - 1.5) * ramp * speed_weight,
        lane_value[:, None] * ramp * lane_weight,
        np.broadcast_to(t, (9, steps)),
    ], axis=-1)
    states = np.tanh(factors @ basis) + noise * rng.normal(size=(9, steps, dim))
    speed_labels = [f"{50 * s:g} rpm" for s in speeds]
    return states, speed_labels, list(lanes)


def write_slow_demos(folder: Path, lanes=("A", "C", "E"), steps=140) -> None:
    """Three slow (50 rpm) teaching logs, one per taught lane, with a reach-and-grasp joint path."""
    from movgrasp.data.episode import Episode, write_episode

    for k, lane in enumerate(lanes):
        images = camera_frames(steps, speed_rpm=50.0, lane=k, grasp_step=100)
        t = np.arange(steps) / 10.0
        reach = np.clip((t - 6.0) / 3.0, 0, 1)[:, None]
        joints = (np.array([0.2 * (k - 1), 0.6, -0.4, 0.3, 0.0], np.float32) * reach
                  + np.array([0, 0, 0, 0, 0.01], np.float32) * (t[:, None] > 10)).astype(np.float32)
        commands = np.roll(joints, -1, axis=0)
        commands[-1] = joints[-1]
        meta = {"source": "sim", "lane": lane, "fps": 10.0, "seed": k, "belt": {"condition": "fixed-50"}}
        write_episode(folder / f"slow_{lane}.npz",
                      Episode(images, joints, commands.astype(np.float32), t.astype(np.float64), meta))


def write_tiny_checkpoint(path: Path, kind: str, method: str, seed: int) -> None:
    """An untrained but valid policy checkpoint of ``kind`` (tiny encoder)."""
    import torch

    from movgrasp.models import EncoderConfig, JointNormalizer, ModelConfig, build_model, save_checkpoint
    from movgrasp.models.checkpoint import checkpoint_meta

    torch.manual_seed(seed)
    cfg = ModelConfig(kind=kind, encoder=EncoderConfig(kind="keypoint", channels=[4, 8], strides=[2, 2],
                                                       num_keypoints=4, feature_dim=6),
                      hidden_dim=12, mlp_dims=[16])
    model = build_model(cfg)
    normalizer = JointNormalizer(np.full(5, -1.0, np.float32), np.full(5, 1.0, np.float32))
    meta = checkpoint_meta(name=kind, method=method, seed=seed, model_config=cfg, train_config={},
                           joint_input="measured", normalizer=normalizer)
    save_checkpoint(path, model, meta)
