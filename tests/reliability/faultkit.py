"""Shared pieces of the fault tests: stage command lines, tiny inputs, file snapshots.

Every stage is run as DVC runs it (``python -m movgrasp.<stage>`` with Hydra's output
folders switched off), from a scratch working folder whose ``paths.*`` all point inside
it, so a test can list every file a failing stage left behind.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HYDRA = ("hydra.run.dir=.", "hydra.output_subdir=null", "hydra/job_logging=disabled", "hydra/hydra_logging=disabled")
STAGES = ("teach", "augment", "train", "evaluate", "report")


def stage_env() -> dict[str, str]:
    return {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "OMP_NUM_THREADS": "1",
            "PYTHONHASHSEED": "0"}


def stage_cmd(stage: str, *overrides: str, config_dir: Path | None = None) -> list[str]:
    """The command line of ``stage``: the repository's ``conf/`` unless ``config_dir`` holds a params.yaml."""
    cmd = [sys.executable, "-m", f"movgrasp.{stage}"]
    if config_dir is not None:
        cmd += ["--config-dir", str(config_dir), "--config-name", "params"]
    return cmd + [*HYDRA, *overrides]


def run_stage_cli(stage: str, cwd: Path, *overrides: str, config_dir: Path | None = None, timeout: float = 120):
    return subprocess.run(stage_cmd(stage, *overrides, config_dir=config_dir), cwd=cwd, capture_output=True,
                          text=True, env=stage_env(), timeout=timeout)


def scratch_paths(root: Path) -> list[str]:
    """Overrides pointing every stage's inputs and outputs inside ``root``."""
    return [f"paths.{key}={root / key}" for key in ("raw", "datasets", "models", "results", "reports")]


def snapshot(root: Path) -> dict[str, str]:
    """relative path -> sha256 of every file below ``root`` (what a stage left behind)."""
    return {str(p.relative_to(root)): sha256(p) for p in sorted(root.rglob("*")) if p.is_file()}


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def assert_one_line_error(done: subprocess.CompletedProcess, stage: str, *needles: str) -> str:
    """Exit status 2, exactly one stderr line ``movgrasp <stage>: error: ...`` holding every needle."""
    assert done.returncode == 2, (done.returncode, done.stderr[-2000:])
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr[-2000:]
    line = lines[0]
    assert line.startswith(f"movgrasp {stage}: error: "), line
    assert "Traceback" not in done.stderr
    for needle in needles:
        assert needle in line, (needle, line)
    return line


# --------------------------------------------------------------------------- raw logs


def make_episode(steps: int = 40, seed: int = 0, lane: str = "A"):
    from movgrasp.data.episode import Episode

    rng = np.random.default_rng(seed)
    return Episode(
        images=rng.integers(0, 256, size=(steps, 64, 128, 3), dtype=np.uint8),
        joints=rng.normal(size=(steps, 5)).astype(np.float32),
        commands=rng.normal(size=(steps, 5)).astype(np.float32),
        timestamps=np.arange(steps, dtype=np.float64) / 10.0,
        meta={"source": "sim", "lane": lane, "fps": 10, "seed": seed},
    )


def write_raw(raw: Path, slow: int = 3, manual: int = 1, steps: int = 40) -> list[Path]:
    """``raw/slow`` and ``raw/manual`` teaching logs, as the teach stage lays them out."""
    from movgrasp.data.episode import write_episode

    written = []
    for folder, n in (("slow", slow), ("manual", manual)):
        for k in range(n):
            written.append(write_episode(raw / folder / f"episode_{k:03d}.npz", make_episode(steps, k, "ACE"[k % 3])))
    return written


# --------------------------------------------------------------------------- datasets and models


def make_dataset(n_sequences: int = 4, steps: int = 12, name: str = "proposed", speed: int = 6):
    """A tiny valid dataset: a red square crosses the frame, commands follow it."""
    from movgrasp.data.dataset import SequenceDataset

    frames, commands = [], []
    for t in range(steps):
        image = np.full((64, 128, 3), 40, dtype=np.uint8)
        x = min(4 + speed * t, 119)
        image[8:16, x:x + 8] = (220, 30, 30)
        frames.append(image)
        commands.append([x / 128, 0.1, 0.05 * t, -0.3, 0.02 if t < steps * 3 // 4 else 0.005])
    frames = np.stack(frames)
    commands = np.asarray(commands, dtype=np.float32)
    joints = np.concatenate([commands[:1], commands[:-1]])
    delay = np.arange(n_sequences)
    frame_index = np.clip(np.arange(steps)[None, :] - delay[:, None], 0, steps - 1).astype(np.int32)
    return SequenceDataset(
        frames=frames, frame_index=frame_index, joints=joints[frame_index], commands=commands[frame_index],
        mask=np.ones((n_sequences, steps), dtype=bool), source=np.zeros(n_sequences, dtype=np.int32),
        speed_ratio=np.ones(n_sequences, dtype=np.float32), delay_steps=delay.astype(np.int32),
        meta={"format": 1, "name": name, "fps": 10.0, "length": steps, "config": {},
              "cropped_steps": [0] * n_sequences,
              "sources": [{"file": "slow/episode_000.npz", "steps": steps, "frame_offset": 0, "meta": {}}]},
    ).validate()


def write_datasets(folder: Path) -> Path:
    from movgrasp.data.dataset import save_dataset

    save_dataset(folder / "proposed.npz", make_dataset(name="proposed"))
    save_dataset(folder / "test.npz", make_dataset(n_sequences=2, name="test", speed=7))
    return folder


def tiny_model_config(kind: str = "lstm"):
    from movgrasp.models import EncoderConfig, ModelConfig

    return ModelConfig(kind=kind, hidden_dim=8, mlp_dims=[8],
                       encoder=EncoderConfig(kind="keypoint", channels=[4], strides=[2], num_keypoints=2, feature_dim=4))


def write_checkpoint(path: Path, kind: str = "lstm", name: str | None = None, method: str = "proposed") -> Path:
    """An untrained but valid policy checkpoint (the format the train stage writes)."""
    import torch

    from movgrasp.models import JointNormalizer, build_model, save_checkpoint
    from movgrasp.models.checkpoint import checkpoint_meta

    torch.manual_seed(0)
    cfg = tiny_model_config(kind)
    meta = checkpoint_meta(name=name or kind, method=method, seed=0, model_config=cfg, train_config={},
                           joint_input="measured",
                           normalizer=JointNormalizer(np.zeros(5, np.float32), np.ones(5, np.float32)))
    path.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(path, build_model(cfg), meta)
    return path


def train_params(datasets: Path, models: Path, max_epochs: int, every: int = 1) -> dict:
    """A params.yaml for the train stage: the tiny lstm, every epoch checkpointed."""
    from movgrasp.models.lightning_module import TrainConfig, TrainerConfig

    return {
        "seed": 0, "method": "proposed", "model": "lstm",
        "models": {"lstm": tiny_model_config("lstm").to_dict()},
        "train": dataclasses.asdict(TrainConfig(max_epochs=max_epochs, lr=0.01, checkpoint_every_n_epochs=every)),
        "trainer": dataclasses.asdict(TrainerConfig()),
        "paths": {"datasets": str(datasets), "models": str(models)},
    }
