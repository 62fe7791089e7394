"""The ``train`` stage as DVC runs it: ``python -m movgrasp.train`` against a params file."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from omegaconf import OmegaConf

from movgrasp.errors import ConfigError, UpstreamMissingError
from movgrasp.models.lightning_module import TrainConfig, TrainerConfig
from movgrasp.train import train_from_config

from tiny_data import make_dataset, tiny_model_config


def params(datasets_dir: Path, root: Path, **train) -> dict:
    return {
        "seed": 0,
        "method": "proposed",
        "model": "lstm",
        "models": {kind: tiny_model_config(kind).to_dict() for kind in ("lstm", "gru")},
        "train": dataclasses.asdict(TrainConfig(**{"max_epochs": 2, **train})),
        "trainer": dataclasses.asdict(TrainerConfig()),
        "paths": {"datasets": str(datasets_dir), "models": str(root / "models")},
    }


def test_unknown_model_name(datasets_dir, tmp_path):
    cfg = OmegaConf.create({**params(datasets_dir, tmp_path), "model": "transformer"})
    with pytest.raises(ConfigError, match=r"model: 'transformer' is not in models \(known: gru, lstm\)"):
        train_from_config(cfg)


def test_missing_method_dataset(datasets_dir, tmp_path):
    cfg = OmegaConf.create({**params(datasets_dir, tmp_path), "method": "untaught"})
    with pytest.raises(UpstreamMissingError, match=r"untaught.npz not found: run the 'augment' stage"):
        train_from_config(cfg)


def _stage(tmp_path: Path, config: dict, *overrides: str) -> subprocess.CompletedProcess:
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(config))
    cmd = [
        sys.executable, "-m", "movgrasp.train", "--config-dir", str(tmp_path), "--config-name", "params",
        "hydra.run.dir=.", "hydra.output_subdir=null", "hydra/job_logging=disabled", "hydra/hydra_logging=disabled",
        *overrides,
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, env=env, timeout=300)


def _slow_demonstrations(folder: Path) -> Path:
    """Two raw logs of the tiny dataset's sources, as teach lays out ``data/raw/slow``."""
    from movgrasp.data.episode import Episode, write_episode

    ds = make_dataset()
    steps = ds.frames.shape[0] // 2
    for s, lane in enumerate("AE"):
        rows = slice(s * steps, (s + 1) * steps)
        write_episode(folder / f"slow_{s:02d}_{lane}_050rpm_d00.npz", Episode(
            images=ds.frames[rows], joints=ds.joints[s, :steps], commands=ds.commands[s, :steps],
            timestamps=np.arange(steps, dtype=np.float64) / 10.0, meta={"source": "sim", "lane": lane, "fps": 10}))
    return folder


@pytest.mark.slow
def test_stage_trains_one_run(datasets_dir, tmp_path):
    config = {**params(datasets_dir, tmp_path), "teach": {"slow_dir": str(_slow_demonstrations(tmp_path / "slow"))}}
    done = _stage(tmp_path, config, "method=proposed", "model=gru", "seed=3")
    assert done.returncode == 0, done.stderr
    out = tmp_path / "models" / "proposed-gru-s3"
    assert {p.name for p in out.iterdir()} >= {"last.ckpt", "best.ckpt", "metrics.csv", "metrics.json"}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["epochs"] == 2
    # The attention screen on each slow demonstration, and the free-running loss beside the teacher-forced one.
    assert set(metrics["attention"]["demonstrations"]) == {"slow_00_A_050rpm_d00", "slow_01_E_050rpm_d00"}
    assert metrics["attention"]["mean_object_sensitivity_rad"] >= 0 and "val_free_loss" in metrics
    assert not (tmp_path / "outputs").exists()


@pytest.mark.slow
def test_stage_error_is_one_line(datasets_dir, tmp_path):
    done = _stage(tmp_path, params(datasets_dir, tmp_path), "model=mlp")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == ["movgrasp train: error: model: 'mlp' is not in models (known: gru, lstm)"]
