"""Two-stage training (encoder pre-training, frozen or fine-tuned), the free-running
validation loss and the gripper's hysteresis, on the tiny synthetic datasets."""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest
import torch

from movgrasp.errors import ConfigError
from movgrasp.models import JointNormalizer, Policy, build_model, save_checkpoint
from movgrasp.models.checkpoint import checkpoint_meta
from movgrasp.models.encoders import build_encoder
from movgrasp.models.lightning_module import TrainConfig, TrainerConfig, train_config_from_mapping
from movgrasp.models.training import train_model
from movgrasp.models.networks import GripperConfig, model_config_from_mapping
from movgrasp.models.pretrain import FrameDecoder, PretrainConfig, motion_weights, pretrain_encoder

from tiny_data import make_dataset, tiny_model_config


def _train(datasets_dir, out_dir, pretrain: PretrainConfig, epochs: int = 3, seed: int = 0, **train) -> dict:
    return train_model(
        name="lstm", method="proposed", seed=seed, model_cfg=tiny_model_config("lstm"),
        train_cfg=TrainConfig(max_epochs=epochs, lr=0.01, checkpoint_every_n_epochs=1, pretrain=pretrain, **train),
        trainer_cfg=TrainerConfig(), train_path=datasets_dir / "proposed.npz",
        val_path=datasets_dir / "test.npz", out_dir=out_dir,
    )


def _encoder_weights(path) -> dict[str, torch.Tensor]:
    state = torch.load(path, weights_only=True)["state_dict"]
    return {k: v for k, v in state.items() if ".encoder." in k}


def test_decoder_reconstructs_at_first_convolution_size():
    cfg = tiny_model_config("lstm")
    decoder = FrameDecoder(cfg.encoder.output_dim, cfg.encoder, 64, 128)
    assert decoder(torch.zeros(3, cfg.encoder.output_dim)).shape == (3, 3, 32, 64)


def test_motion_weights_mark_what_moves():
    ds = make_dataset()
    w = motion_weights(ds.frames, PretrainConfig(motion_weight=20.0)).numpy()[:, 0]
    assert set(np.unique(w)) == {1.0, 21.0}
    red = (ds.frames[..., 0] > 200)  # the moving square
    assert (w[red] == 21.0).mean() > 0.9 and (w[~red] == 1.0).mean() > 0.99


def test_pretraining_lowers_reconstruction_loss_and_leaves_global_rng():
    torch.manual_seed(3)
    cfg = tiny_model_config("lstm").encoder
    encoder = build_encoder(cfg, 64, 128)
    before = torch.get_rng_state()
    metrics = pretrain_encoder(encoder, cfg, make_dataset().frames, PretrainConfig(steps=60, batch_size=16, lr=0.01), 0, 64, 128)
    assert torch.equal(torch.get_rng_state(), before)
    assert metrics["pretrain_loss_last"] < 0.5 * metrics["pretrain_loss_first"]


def test_pretraining_is_deterministic():
    cfg = tiny_model_config("lstm").encoder
    outs = []
    for _ in range(2):
        torch.manual_seed(0)
        encoder = build_encoder(cfg, 64, 128)
        pretrain_encoder(encoder, cfg, make_dataset().frames, PretrainConfig(steps=5, batch_size=8), 1, 64, 128)
        outs.append(torch.cat([p.flatten() for p in encoder.parameters()]))
    assert torch.equal(outs[0], outs[1])


def test_zero_steps_is_the_end_to_end_training(datasets_dir, tmp_path):
    a = _train(datasets_dir, tmp_path / "a", PretrainConfig())
    b = _train(datasets_dir, tmp_path / "b", PretrainConfig(steps=0, lr=0.5, motion_weight=3.0))
    assert a["val_loss"] == b["val_loss"] and "pretrain_loss_last" not in a


def test_frozen_encoder_keeps_pretrained_weights(datasets_dir, tmp_path):
    pre = PretrainConfig(steps=5, batch_size=8, freeze=True)
    metrics = _train(datasets_dir, tmp_path / "frozen", pre, epochs=2)
    assert metrics["pretrain_loss_last"] > 0
    # The encoder after the policy stage equals the encoder right after pre-training.
    torch.manual_seed(0)
    model = build_model(tiny_model_config("lstm"))
    pretrain_encoder(model.encoder, tiny_model_config("lstm").encoder, make_dataset().frames, pre, 0, 64, 128)
    want = {f"model.encoder.{k}": v for k, v in model.encoder.state_dict().items()}
    got = _encoder_weights(tmp_path / "frozen" / "last.ckpt")
    assert set(got) == set(want) and all(torch.equal(got[k], want[k]) for k in want)
    tuned = _train(datasets_dir, tmp_path / "tuned", dataclasses.replace(pre, freeze=False), epochs=2)
    assert tuned["pretrain_loss_last"] == metrics["pretrain_loss_last"]
    got = _encoder_weights(tmp_path / "tuned" / "last.ckpt")
    assert not all(torch.equal(got[k], want[k]) for k in want)


def test_centroid_encoder_trains_end_to_end_and_refuses_pretraining(datasets_dir, tmp_path):
    def train(out, pretrain):
        return train_model(
            name="lstm", method="proposed", seed=0, model_cfg=tiny_model_config("lstm", encoder="centroid"),
            train_cfg=TrainConfig(max_epochs=2, lr=0.01, checkpoint_every_n_epochs=1, pretrain=pretrain),
            trainer_cfg=TrainerConfig(), train_path=datasets_dir / "proposed.npz",
            val_path=datasets_dir / "test.npz", out_dir=out,
        )

    with pytest.raises(ConfigError, match="train.pretrain.steps: 5, but the centroid encoder has no weights"):
        train(tmp_path / "pre", PretrainConfig(steps=5, batch_size=8))
    assert not (tmp_path / "pre" / "last.ckpt").exists()
    metrics = train(tmp_path / "run", PretrainConfig())
    assert np.isfinite(metrics["val_loss"])
    policy = Policy.from_checkpoint(tmp_path / "run" / "last.ckpt")
    frame = np.full((64, 128, 3), 90, dtype=np.uint8)
    frame[20:24, 60:64] = (220, 30, 30)
    assert policy.step(frame, np.zeros(5, np.float32)).shape == (5,)


def test_free_running_loss_is_reported(datasets_dir, tmp_path):
    metrics = _train(datasets_dir, tmp_path / "run", PretrainConfig(), epochs=2)
    stored = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert np.isfinite(stored["val_free_loss"]) and stored["val_free_loss"] != stored["val_loss"]
    assert stored["val_free_loss"] == metrics["val_free_loss"]


@pytest.mark.parametrize(
    "values, key",
    [
        ({"pretrain": {"steps": -1}}, "train.pretrain.steps"),
        ({"pretrain": {"freeze": True}}, "train.pretrain.freeze"),
        ({"pretrain": {"lr": 0}}, "train.pretrain.lr"),
        ({"pretrain": {"shift": 2}}, "train.pretrain: unknown keys ['shift']"),
    ],
)
def test_bad_pretrain_config_names_key(values, key):
    with pytest.raises(ConfigError, match=re.escape(key)):
        train_config_from_mapping(values)


def _checkpoint(tmp_path, gripper: GripperConfig):
    torch.manual_seed(0)
    cfg = dataclasses.replace(tiny_model_config("lstm"), gripper=gripper)
    model = build_model(cfg)
    ds = make_dataset()
    normalizer = JointNormalizer.fit([ds.joints, ds.commands], [ds.mask, ds.mask])
    meta = checkpoint_meta(name="lstm", method="proposed", seed=0, model_config=cfg, train_config={},
                           joint_input="measured", normalizer=normalizer)
    save_checkpoint(tmp_path / "p.ckpt", model, meta)
    return Policy.from_checkpoint(tmp_path / "p.ckpt"), normalizer


def test_gripper_hysteresis_switches_between_the_ends(tmp_path):
    policy, normalizer = _checkpoint(tmp_path, GripperConfig(mode="hysteresis", close_above=0.7, open_below=0.3))
    opened, closed = float(normalizer.upper[-1]), float(normalizer.lower[-1])
    policy.reset(2)
    # Predicted gripper commands as fractions of the way from open to closed, for two trials.
    fractions = [(0.5, 0.1), (0.8, 0.69), (0.4, 0.71), (0.29, 0.5), (0.5, 0.2)]
    want = [(False, False), (True, False), (True, True), (False, True), (False, False)]
    for (fa, fb), state in zip(fractions, want):
        command = np.zeros((2, 5), dtype=np.float32)
        command[:, -1] = [opened - f * (opened - closed) for f in (fa, fb)]
        sent = policy._send_gripper(command)
        np.testing.assert_array_equal(sent[:, -1], np.where(state, closed, opened).astype(np.float32))
    policy.reset(2)  # a new trial starts open
    command = np.full((2, 5), opened - 0.5 * (opened - closed), dtype=np.float32)
    assert (policy._send_gripper(command)[:, -1] == np.float32(opened)).all()


def test_continuous_gripper_is_the_prediction(tmp_path):
    policy, _ = _checkpoint(tmp_path, GripperConfig())
    ds = make_dataset()
    policy.reset(1)
    command = policy.step(ds.frames[0], ds.joints[0, 0])
    assert command.dtype == np.float32
    hyst_dir = tmp_path / "h"
    hyst_dir.mkdir()
    hysteresis, normalizer = _checkpoint(hyst_dir, GripperConfig(mode="hysteresis"))
    hysteresis.reset(1)
    sent = hysteresis.step(ds.frames[0], ds.joints[0, 0])
    np.testing.assert_array_equal(sent[:4], command[:4])  # the arm joints are untouched
    assert sent[4] in (np.float32(normalizer.upper[-1]), np.float32(normalizer.lower[-1]))


def test_gripper_config_round_trip_and_errors():
    cfg = model_config_from_mapping({"gripper": {"mode": "hysteresis", "close_above": 0.8, "open_below": 0.2}}, "models.lstm")
    assert cfg.gripper == GripperConfig("hysteresis", 0.8, 0.2)
    assert model_config_from_mapping(cfg.to_dict(), "m") == cfg
    with pytest.raises(ConfigError, match=r"models\.lstm\.gripper\.mode"):
        model_config_from_mapping({"gripper": {"mode": "binary"}}, "models.lstm").validate("models.lstm")
    with pytest.raises(ConfigError, match=r"models\.lstm\.gripper"):
        model_config_from_mapping({"gripper": {"close_above": 0.2, "open_below": 0.3}}, "models.lstm").validate("models.lstm")


def test_key_steps_are_the_worst_extrapolated_steps():
    from movgrasp.models.batches import key_step_weights

    # One joint: at rest, then a constant-speed ramp from step 5, stopping at step 12.
    c = torch.zeros(1, 16, 1)
    c[0, 5:13, 0] = torch.arange(1, 9, dtype=torch.float32)
    c[0, 13:, 0] = 8.0
    mask = torch.ones(1, 16, dtype=torch.bool)
    w = key_step_weights(c, mask, 4.0, 0.8)
    assert w.shape == (1, 16) and set(w.unique().tolist()) == {1.0, 5.0}
    assert w[0, 5] == 5.0 and w[0, 13] == 5.0  # the onset and the stop
    assert (w[0, 7:12] == 1.0).all() and (w[0, :2] == 1.0).all()  # steady motion; no second difference yet


def test_closing_window_weighs_the_steps_around_each_closing():
    from movgrasp.models.batches import close_steps, closing_window_weights

    c = torch.zeros(3, 12, 5)
    c[..., 4] = 0.02  # open
    c[0, 6:, 4] = -0.01  # closes at step 6
    c[2, 10:, 4] = -0.01  # "closes" at step 10, past its 9 real steps
    mask = torch.ones(3, 12, dtype=torch.bool)
    mask[2, 9:] = False
    assert close_steps(c, mask).tolist() == [6, -1, -1]
    w = closing_window_weights(c, mask, 4.0, before=3, after=1)
    assert w[0].tolist() == [1.0] * 3 + [5.0] * 5 + [1.0] * 4  # steps 3..7
    assert (w[1:] == 1.0).all()  # never closes (row 1), or only in its padding (row 2)


def test_closing_weighting_changes_training_only_when_on(datasets_dir, tmp_path):
    base = _train(datasets_dir, tmp_path / "a", PretrainConfig(), epochs=2)
    weighted = _train(datasets_dir, tmp_path / "b", PretrainConfig(), epochs=2, closing_weight=4.0)
    assert weighted["val_loss"] != base["val_loss"]
    assert train_config_from_mapping({"closing_window": [5, 0]}).closing_window == (5, 0)
    for bad in ([5], [5, -1], [2.5, 1]):
        with pytest.raises(ConfigError, match=r"train\.closing_window"):
            train_config_from_mapping({"closing_window": bad})
    with pytest.raises(ConfigError, match=r"train\.closing_weight"):
        train_config_from_mapping({"closing_weight": -1.0})


def test_key_step_weighting_changes_training_only_when_on(datasets_dir, tmp_path):
    base = _train(datasets_dir, tmp_path / "a", PretrainConfig(), epochs=2)
    weighted = _train(datasets_dir, tmp_path / "b", PretrainConfig(), epochs=2, key_step_weight=4.0)
    assert weighted["val_loss"] != base["val_loss"]
    with pytest.raises(ConfigError, match=r"train\.key_step_quantile"):
        train_config_from_mapping({"key_step_quantile": 1.0})
