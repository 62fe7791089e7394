"""The multi-process training path on a CPU: two ``ddp_spawn`` processes (``trainer.devices=2``)."""

from __future__ import annotations

import json

import pytest
import torch

from movgrasp.models import Policy, load_checkpoint
from movgrasp.models.lightning_module import TrainConfig, TrainerConfig
from movgrasp.models.training import train_model

from tiny_data import tiny_model_config

EPOCHS = 2


@pytest.mark.slow
def test_ddp_spawn_on_two_cpu_processes_writes_a_loadable_checkpoint(datasets_dir, tmp_path):
    out = tmp_path / "proposed-lstm-s0"
    metrics = train_model(
        name="lstm", method="proposed", seed=0, model_cfg=tiny_model_config("lstm"),
        train_cfg=TrainConfig(max_epochs=EPOCHS, lr=0.01, checkpoint_every_n_epochs=1, num_threads=1),
        trainer_cfg=TrainerConfig(accelerator="cpu", devices=2, strategy="ddp_spawn"),
        train_path=datasets_dir / "proposed.npz", val_path=datasets_dir / "test.npz", out_dir=out,
    )
    for name in ("best.ckpt", "last.ckpt"):
        policy = Policy.from_checkpoint(out / name)
        assert policy.name == "lstm" and policy.method == "proposed"
        state = torch.load(out / name, weights_only=True)["state_dict"]
        assert state and all(torch.isfinite(v).all() for v in state.values() if v.is_floating_point())
    assert load_checkpoint(out / "last.ckpt").epoch == EPOCHS - 1   # 0-based index of the last epoch
    assert json.loads((out / "metrics.json").read_text()) == metrics
    assert metrics["epochs"] == EPOCHS and all(v == v for v in metrics.values())   # no NaN
