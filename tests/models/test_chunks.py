"""models.<name>.chunk: action chunks in the loss, temporal ensembling at run time (ACT)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest
import torch

from movgrasp.errors import ConfigError
from movgrasp.models import JointNormalizer, Policy, build_model, save_checkpoint
from movgrasp.models.checkpoint import checkpoint_meta
from movgrasp.models.lightning_module import TrainConfig, TrainerConfig, chunk_loss
from movgrasp.models.networks import model_config_from_mapping
from movgrasp.models.training import train_model

from tiny_data import make_dataset, tiny_model_config


def test_one_step_chunks_leave_the_checkpoint_unchanged_and_bad_values_are_refused():
    cfg = tiny_model_config("lstm")
    assert "chunk" not in cfg.to_dict() and "chunk_decay" not in cfg.to_dict()
    torch.manual_seed(0)
    assert build_model(cfg).chunk_head is None
    base = cfg.to_dict()
    for extra in ({"chunk": 0}, {"chunk": 2.0}, {"chunk": True}, {"chunk": 3, "chunk_decay": float("nan")}, {"chunk_decay": 0.5}):
        key = next(iter(extra)) if "chunk_decay" not in extra else "chunk_decay"
        with pytest.raises(ConfigError, match=rf"^models\.m\.{key}: "):
            model_config_from_mapping({**base, **extra}, key="models.m")


@pytest.mark.parametrize("kind", ["lstm", "tdnn"])
def test_the_chunk_head_is_added_last_and_reads_the_state(kind):
    cfg = tiny_model_config(kind)
    torch.manual_seed(0)
    plain = build_model(cfg)
    torch.manual_seed(0)
    chunked = build_model(dataclasses.replace(cfg, chunk=4))
    extra = set(chunked.state_dict()) - set(plain.state_dict())
    assert extra == {"chunk_head.weight", "chunk_head.bias"}
    for name, value in plain.state_dict().items():
        assert torch.equal(value, chunked.state_dict()[name]), name  # the other layers start as without the head
    ds = make_dataset()
    images = torch.from_numpy(ds.frames).permute(0, 3, 1, 2).float() / 255
    with torch.no_grad():
        features = chunked.encode(images)[torch.from_numpy(ds.frame_index).long()]
        out = chunked(features, torch.from_numpy(ds.joints))
        reference = plain(features, torch.from_numpy(ds.joints))
    assert out.chunks.shape == (len(ds), ds.length, 3, 5)
    assert torch.equal(out.joints, reference.joints) and reference.chunks is None
    torch.testing.assert_close(out.chunks, chunked.predict_chunk(out.states))


def test_chunk_loss_scores_each_offset_against_the_target_that_many_steps_later():
    torch.manual_seed(0)
    target = torch.randn(2, 6, 3)
    mask = torch.ones(2, 6, dtype=torch.bool)
    mask[1, 4:] = False
    chunks = torch.stack([torch.cat((target[:, j + 1:], torch.zeros(2, j + 1, 3)), 1) for j in range(2)], 2)  # exact
    assert chunk_loss(chunks, target, mask).item() == 0.0
    chunks[1, 3, 0] += 10.0  # predicts step 4 of sequence 1: padding, not scored
    chunks[0, 5, 1] += 10.0  # predicts step 7 of a 6-step sequence: not scored
    assert chunk_loss(chunks, target, mask).item() == 0.0
    chunks[0, 0, 1] += 3.0  # predicts step 2 of sequence 0: scored at offset 3
    # offset 2: all errors zero over 5 + 3 scored steps; offset 3: one step of error 9 per joint, 4 + 2 steps
    assert chunk_loss(chunks, target, mask).item() == pytest.approx(0.5 * (0.0 + 9.0 / 6))


def test_chunk_loss_leaves_out_what_a_window_before_a_change_would_foresee():
    torch.manual_seed(0)
    target = torch.randn(2, 8, 3)
    mask = torch.ones(2, 8, dtype=torch.bool)
    chunks = torch.stack([torch.cat((target[:, j + 1:], torch.zeros(2, j + 1, 3)), 1) for j in range(2)], 2)  # exact
    unseen_after = torch.tensor([3, -1])  # sequence 0's belt changes after step 3; sequence 1 never
    wrong = chunks.clone()
    wrong[0, 3, 0] += 10.0  # made at step 3 for step 4: past the change, left out
    wrong[0, 2, 1] += 10.0  # made at step 2 for step 5: left out
    assert chunk_loss(wrong, target, mask, unseen_after=unseen_after).item() == 0.0
    assert chunk_loss(wrong, target, mask).item() > 0.0  # scored without the change steps
    for t, j in ((4, 0), (1, 1), (3, 1)):  # made after the change / for a step up to it / ... (3, 1) is unseen
        probe = chunks.clone()
        probe[0, t, j] += 1.0
        scored = chunk_loss(probe, target, mask, unseen_after=unseen_after).item() > 0.0
        assert scored == ((t, j) != (3, 1)), (t, j)
    probe = chunks.clone()
    probe[1, 3, 0] += 1.0  # sequence 1 has no change: scored
    assert chunk_loss(probe, target, mask, unseen_after=unseen_after).item() > 0.0


def _change_losses(loss_mode: str, change_step: list[int], edit=None, skip_steps: int = 0, carry: bool = True) -> float:
    from movgrasp.models.batches import _GatherBatch
    from movgrasp.models.datamodule import fit_normalizer
    from movgrasp.models.lightning_module import MotionLightningModule

    ds = make_dataset()
    train_cfg = TrainConfig(speed_change_loss=loss_mode, speed_change_skip_steps=skip_steps, speed_change_carry=carry)
    torch.manual_seed(0)
    module = MotionLightningModule(dataclasses.replace(tiny_model_config("tdnn"), chunk=3), train_cfg,
                                   fit_normalizer(ds, train_cfg), name="tdnn", method="proposed", seed=0)
    batch = _GatherBatch(ds)(list(range(len(ds))))
    batch["change_step"] = torch.tensor(change_step)
    if edit is not None:
        batch["commands"] = batch["commands"].clone()
        edit(batch["commands"])
    torch.manual_seed(1)  # the same input noise in every call
    return module.losses(batch, train=True)["loss"].item()


def test_after_change_scores_only_the_steps_that_show_the_change():
    none = [-1, -1, -1, -1]
    assert _change_losses("after_change", none) == _change_losses("all", none) == _change_losses("seen", none)
    changed = [7, -1, -1, -1]  # sequence 0's belt changes after step 7
    base = _change_losses("after_change", changed)

    def before(commands):
        commands[0, :8] += 0.5

    def after(commands):
        commands[0, 8] += 0.5

    assert _change_losses("after_change", changed, before) == base  # steps 0-7 repeat a constant-speed sequence
    assert _change_losses("after_change", changed, after) != base
    assert _change_losses("all", changed, before) != _change_losses("all", changed)

    def skipped(commands):
        commands[0, 8:10] += 0.5

    def kept(commands):
        commands[0, 10] += 0.5

    skip = _change_losses("after_change", changed, skip_steps=2)
    assert _change_losses("after_change", changed, skipped, skip_steps=2) == skip  # the first two changed steps
    assert _change_losses("after_change", changed, kept, skip_steps=2) != skip
    assert _change_losses("after_change", none, skip_steps=2) == _change_losses("all", none)

    # the tiny dataset closes at step 15 (three quarters of 20): without the carry, steps after it are not scored
    def carry(commands):
        commands[0, 16:] += 0.5

    def closing(commands):
        commands[0, 15] += 0.5

    no_carry = _change_losses("after_change", changed, carry=False)
    assert _change_losses("after_change", changed, carry, carry=False) == no_carry
    assert _change_losses("after_change", changed, closing, carry=False) != no_carry
    assert _change_losses("after_change", changed, carry) != _change_losses("after_change", changed)
    assert _change_losses("after_change", [-1, 7, -1, -1], carry, carry=False) != _change_losses(
        "after_change", [-1, 7, -1, -1], carry=False)  # sequence 0 has no change: its carry is scored
    with pytest.raises(ConfigError, match="train.speed_change_loss: 'later'"):
        TrainConfig(speed_change_loss="later").validate()


def _policy_and_model(tmp_path, cfg):
    torch.manual_seed(0)
    model = build_model(cfg).eval()
    ds = make_dataset()
    normalizer = JointNormalizer.fit([ds.joints, ds.commands], [ds.mask, ds.mask])
    meta = checkpoint_meta(name=cfg.kind, method="proposed", seed=0, model_config=cfg, train_config={},
                           joint_input="measured", normalizer=normalizer)
    save_checkpoint(tmp_path / "p.ckpt", model, meta)
    return Policy.from_checkpoint(tmp_path / "p.ckpt"), model, ds, normalizer


@pytest.mark.parametrize("decay", [0.0, 0.7, -1.5])
def test_the_policy_sends_the_weighted_mean_of_every_prediction_made_for_the_step(tmp_path, decay):
    k = 3
    cfg = dataclasses.replace(tiny_model_config("lstm"), chunk=k, chunk_decay=decay)
    policy, model, ds, normalizer = _policy_and_model(tmp_path, cfg)
    ids = [0, 3]
    images = torch.from_numpy(ds.frames).permute(0, 3, 1, 2).float() / 255
    with torch.no_grad():
        features = model.encode(images)[torch.from_numpy(ds.frame_index[ids]).long()]
        out = model(features, normalizer.normalize(torch.from_numpy(ds.joints[ids])))
    full = torch.cat((out.joints[:, :, None], out.chunks), 2)  # [B, T, K, J]: offsets 1..K made at each step
    policy.reset(batch_size=len(ids))
    for t in range(ds.length):
        got = policy.step(ds.frames[ds.frame_index[ids, t]], ds.joints[ids, t])
        made = list(range(t, max(t - k, -1), -1))  # the steps whose chunk predicts step t + 1, newest first
        weights = [math.exp(-decay * i) for i in range(len(made))][::-1]  # i = 0 for the oldest
        want = sum(w * full[:, s, t - s] for w, s in zip(weights, made)) / sum(weights)
        np.testing.assert_allclose(got, normalizer.denormalize(want).numpy(), atol=1e-5, rtol=1e-4, err_msg=f"step {t}")
    with torch.no_grad():  # the same steps sent as predicted would be the first head's alone: the ensemble differs
        assert not np.allclose(got, normalizer.denormalize(out.joints[:, -1]).numpy(), atol=1e-4)


def test_a_chunked_model_trains_and_logs_its_chunk_loss(datasets_dir, tmp_path):
    cfg = dataclasses.replace(tiny_model_config("tdnn"), chunk=3)
    metrics = train_model(
        name="tdnn", method="proposed", seed=0, model_cfg=cfg,
        train_cfg=TrainConfig(max_epochs=3, lr=0.01, checkpoint_every_n_epochs=1, key_step_weight=2.0),
        trainer_cfg=TrainerConfig(), train_path=datasets_dir / "proposed.npz",
        val_path=datasets_dir / "test.npz", out_dir=tmp_path / "run",
    )
    assert np.isfinite(metrics["val_loss"])
    log = pd.read_csv(tmp_path / "run" / "metrics.csv")
    assert log["train_chunk_loss"].notna().all() and (log["train_chunk_loss"] > 0).all()
    policy = Policy.from_checkpoint(tmp_path / "run" / "last.ckpt")
    assert policy.checkpoint.model_config.chunk == 3
