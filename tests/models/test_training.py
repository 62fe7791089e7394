"""Real Lightning training on tiny synthetic datasets: loss, reproducibility, resume, bad input."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from movgrasp.data.dataset import save_dataset
from movgrasp.errors import CheckpointError, ConfigError, DataFormatError, UpstreamMissingError
from movgrasp.models import Policy, load_checkpoint
from movgrasp.models.lightning_module import TrainConfig, TrainerConfig, TrainingDivergedError
from movgrasp.models.training import train_model

from tiny_data import make_dataset, tiny_model_config

EPOCHS = 12


def run(datasets_dir: Path, out_dir: Path, kind: str = "lstm", seed: int = 0, model_cfg=None, **train) -> dict:
    cfg = TrainConfig(**{"max_epochs": EPOCHS, "lr": 0.01, "checkpoint_every_n_epochs": 1, **train})
    return train_model(
        name=kind,
        method="proposed",
        seed=seed,
        model_cfg=model_cfg or tiny_model_config(kind),
        train_cfg=cfg,
        trainer_cfg=TrainerConfig(),
        train_path=datasets_dir / "proposed.npz",
        val_path=datasets_dir / "test.npz",
        out_dir=out_dir,
    )


def weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=True)["state_dict"]


@pytest.fixture(scope="module")
def trained(datasets_dir, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run") / "proposed-lstm-s0"
    run(datasets_dir, out)
    return out


def test_training_lowers_loss_and_writes_outputs(trained):
    assert {p.name for p in trained.iterdir()} >= {"last.ckpt", "best.ckpt", "metrics.csv", "metrics.json"}
    log = pd.read_csv(trained / "metrics.csv")
    assert list(log["epoch"]) == list(range(EPOCHS))  # one row per epoch, validated every epoch
    assert log["val_loss"].notna().all() and log["train_loss"].notna().all()
    metrics = json.loads((trained / "metrics.json").read_text())
    assert metrics["epochs"] == EPOCHS
    assert metrics["val_loss"] < 0.5 * log["val_loss"].iloc[0]
    assert metrics["best_val_loss"] == pytest.approx(log["val_loss"].min())
    assert metrics["best_epoch"] == int(log["val_loss"].idxmin())
    assert metrics["val_loss"] == pytest.approx(log["val_loss"].iloc[-1], rel=1e-5)


def test_checkpoint_carries_training_bounds(trained, datasets_dir):
    ckpt = load_checkpoint(trained / "last.ckpt", expected_kind="lstm")
    from movgrasp.data.dataset import load_dataset

    train = load_dataset(datasets_dir / "proposed.npz")
    values = np.concatenate([train.joints[train.mask], train.commands[train.mask]])
    np.testing.assert_array_equal(ckpt.normalizer.lower, values.min(0))
    np.testing.assert_array_equal(ckpt.normalizer.upper, values.max(0))
    assert ckpt.method == "proposed" and ckpt.seed == 0 and ckpt.epoch == EPOCHS - 1
    assert Policy.from_checkpoint(trained / "best.ckpt").kind == "lstm"


def test_same_seed_same_weights(trained, datasets_dir, tmp_path):
    run(datasets_dir, tmp_path / "again")
    a, b = weights(trained / "last.ckpt"), weights(tmp_path / "again" / "last.ckpt")
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert (trained / "metrics.json").read_bytes() == (tmp_path / "again" / "metrics.json").read_bytes()


def test_saved_epochs_are_kept_and_change_nothing_else(trained, datasets_dir, tmp_path):
    """`snapshot_every_n_epochs` keeps epochs/epoch-<n>.ckpt; best and last hold the same weights as without."""
    out = tmp_path / "snapshots"
    metrics = run(datasets_dir, out, snapshot_every_n_epochs=5)
    assert sorted(p.name for p in (out / "epochs").iterdir()) == ["epoch-0005.ckpt", "epoch-0010.ckpt", "epoch-0012.ckpt"]
    out = tmp_path / "snapshots-4"
    metrics = run(datasets_dir, out, snapshot_every_n_epochs=4)
    assert sorted(p.name for p in (out / "epochs").iterdir()) == ["epoch-0004.ckpt", "epoch-0008.ckpt", "epoch-0012.ckpt"]
    assert load_checkpoint(out / "epochs" / "epoch-0004.ckpt").epoch + 1 == 4
    for name in ("best.ckpt", "last.ckpt"):
        a, b = weights(trained / name), weights(out / name)
        assert all(torch.equal(a[k], b[k]) for k in a), name
    assert all(torch.equal(v, weights(out / "last.ckpt")[k]) for k, v in weights(out / "epochs" / "epoch-0012.ckpt").items())
    assert [p.name for p in (trained / "epochs").iterdir()] == [f"epoch-{EPOCHS:04d}.ckpt"]  # 0: the final epoch only
    early, later = (weights(out / "epochs" / f"epoch-{n:04d}.ckpt") for n in (4, 8))
    assert not all(torch.equal(early[k], later[k]) for k in early)
    assert metrics == json.loads((trained / "metrics.json").read_text())
    # the same run elsewhere writes the same snapshot bytes (no absolute path inside)
    elsewhere = tmp_path / "another" / "folder"
    run(datasets_dir, elsewhere, snapshot_every_n_epochs=4)
    for f in (out / "epochs").iterdir():
        assert f.read_bytes() == (elsewhere / "epochs" / f.name).read_bytes(), f.name


def test_resume_continues_from_last_epoch(datasets_dir, tmp_path):
    out = tmp_path / "run"
    run(datasets_dir, out, max_epochs=3, checkpoint_every_n_epochs=2)
    assert load_checkpoint(out / "last.ckpt").epoch == 2  # written at epoch 2 of 3 and after the last
    first = weights(out / "last.ckpt")
    metrics = run(datasets_dir, out, max_epochs=5, checkpoint_every_n_epochs=2)
    assert metrics["epochs"] == 5
    assert load_checkpoint(out / "last.ckpt").epoch == 4
    assert list(pd.read_csv(out / "metrics.csv")["epoch"]) == [0, 1, 2, 3, 4]
    assert not all(torch.equal(first[k], v) for k, v in weights(out / "last.ckpt").items())
    # Finished: running again trains nothing more.
    assert run(datasets_dir, out, max_epochs=5, checkpoint_every_n_epochs=2)["epochs"] == 5


def test_resume_refuses_other_model(datasets_dir, tmp_path):
    out = tmp_path / "run"
    run(datasets_dir, out, max_epochs=1)
    with pytest.raises(CheckpointError, match=r"last.ckpt: key 'movgrasp.model_kind' is 'lstm', expected a 'gru'"):
        run(datasets_dir, out, kind="gru", max_epochs=2)


@pytest.mark.parametrize("kind", ["gru", "ffn", "tdnn"])
def test_other_models_train(datasets_dir, tmp_path, kind):
    metrics = run(datasets_dir, tmp_path / kind, kind=kind, max_epochs=2, input_mixing=1.0, joint_input="previous_command")
    assert np.isfinite(metrics["val_loss"])
    assert Policy.from_checkpoint(tmp_path / kind / "last.ckpt").joint_input == "previous_command"


def test_next_image_loss_option(datasets_dir, tmp_path):
    cfg = dataclasses.replace(tiny_model_config("lstm"), predict_image=True)
    train_model(
        name="lstm", method="proposed", seed=0, model_cfg=cfg, train_cfg=TrainConfig(max_epochs=1),
        trainer_cfg=TrainerConfig(), train_path=datasets_dir / "proposed.npz",
        val_path=datasets_dir / "test.npz", out_dir=tmp_path / "img",
    )
    assert "val_image_loss" in pd.read_csv(tmp_path / "img" / "metrics.csv").columns


def test_nan_loss_stops_naming_epoch_and_checkpoint(datasets_dir, tmp_path):
    with pytest.raises(TrainingDivergedError, match=r"training stopped at epoch \d+: .*last good checkpoint: .*last.ckpt \(epoch \d+\)"):
        run(datasets_dir, tmp_path / "nan", lr=1e30, max_epochs=20)


def test_missing_dataset(datasets_dir, tmp_path):
    with pytest.raises(UpstreamMissingError, match=r"nowhere.npz not found: run the 'augment' stage"):
        train_model(
            name="lstm", method="proposed", seed=0, model_cfg=tiny_model_config(), train_cfg=TrainConfig(),
            trainer_cfg=TrainerConfig(), train_path=tmp_path / "nowhere.npz",
            val_path=datasets_dir / "test.npz", out_dir=tmp_path / "x",
        )


def test_empty_dataset(datasets_dir, tmp_path):
    ds = make_dataset()
    path = tmp_path / "empty.npz"
    arrays = {k: getattr(ds, k)[:0] for k in ("frame_index", "joints", "commands", "mask", "source", "speed_ratio", "delay_steps")}
    from movgrasp.io import save_npz

    save_npz(path, frames=ds.frames, meta=np.array(json.dumps({**ds.meta, "cropped_steps": []})), **arrays)
    with pytest.raises(DataFormatError, match=r"empty.npz: key 'frame_index'.*at least 1 sequence"):
        train_model(
            name="lstm", method="proposed", seed=0, model_cfg=tiny_model_config(), train_cfg=TrainConfig(),
            trainer_cfg=TrainerConfig(), train_path=path, val_path=datasets_dir / "test.npz", out_dir=tmp_path / "x",
        )


def test_image_size_mismatch(datasets_dir, tmp_path):
    path = tmp_path / "small.npz"
    save_dataset(path, make_dataset(image_shape=(32, 64, 3)))
    with pytest.raises(ConfigError, match=r"small.npz: key 'frames' holds images of \[32, 64, 3\] but models.lstm.image_height"):
        train_model(
            name="lstm", method="proposed", seed=0, model_cfg=tiny_model_config(), train_cfg=TrainConfig(),
            trainer_cfg=TrainerConfig(), train_path=path, val_path=datasets_dir / "test.npz", out_dir=tmp_path / "x",
        )


def test_bad_train_config():
    from movgrasp.models.lightning_module import train_config_from_mapping

    with pytest.raises(ConfigError, match=r"train.input_mixing: 1.5 must lie in \[0, 1\]"):
        train_config_from_mapping({"input_mixing": 1.5})
    with pytest.raises(ConfigError, match=r"train.joint_input: 'commands'"):
        train_config_from_mapping({"joint_input": "commands"})
    with pytest.raises(ConfigError, match=r"train.snapshot_every_n_epochs: 15 must be 0 or a positive multiple of "
                                          r"train.checkpoint_every_n_epochs \(10\)"):
        train_config_from_mapping({"snapshot_every_n_epochs": 15})
    with pytest.raises(ConfigError, match=r"train: unknown keys \[.max_epoch.\]"):
        train_config_from_mapping({"max_epoch": 3})


def _keypoint_distance(run_dir: Path, datasets_dir: Path) -> float:
    """Mean distance of the first keypoint to the red square over the training frames."""
    from movgrasp.data.dataset import load_dataset
    from movgrasp.models.encoders import image_input, red_centroid

    policy = Policy.from_checkpoint(run_dir / "last.ckpt")
    frames = image_input(torch.from_numpy(load_dataset(datasets_dir / "proposed.npz").frames))
    with torch.no_grad():
        points = policy.model.encode(frames)[:, :2]
    return float((points - red_centroid(frames)[:, :2]).norm(dim=1).mean())


def test_object_keypoint_loss_pulls_the_first_keypoint_onto_the_object(datasets_dir, tmp_path):
    # The project's softer spatial softmax (conf/design/project.yaml): at EIPL's 1e-4 the
    # maps are one-hot and no gradient reaches the keypoints.
    model = tiny_model_config()
    model = dataclasses.replace(model, encoder=dataclasses.replace(model.encoder, temperature=0.05))
    common = {"max_epochs": 40, "input_mixing": 1.0, "model_cfg": model}
    run(datasets_dir, tmp_path / "off", **common)
    run(datasets_dir, tmp_path / "on", object_keypoint_weight=10.0, **common)
    off, on = _keypoint_distance(tmp_path / "off", datasets_dir), _keypoint_distance(tmp_path / "on", datasets_dir)
    assert on < 0.5 * off and on < 0.1, (on, off)
    assert "train_object_loss" in pd.read_csv(tmp_path / "on" / "metrics.csv").columns


def test_object_keypoint_loss_values():
    from movgrasp.models.lightning_module import object_keypoint_loss

    images = torch.zeros(3, 3, 8, 16)
    images[0, 0, 2:4, 4:8] = 1.0  # a red patch in frame 0; frames 1 and 2 show nothing red
    label_x, label_y = 5.5 / 15, 2.5 / 7
    exact = torch.tensor([[label_x, label_y, 0.9, 0.9]] + [[0.1, 0.1, 0.5, 0.5]] * 2)
    assert float(object_keypoint_loss(exact, images)) == pytest.approx(0.0, abs=1e-6)  # frames without the object don't count
    off = exact.clone()
    off[0, 0] += 0.3
    assert float(object_keypoint_loss(off, images)) == pytest.approx(0.09, rel=1e-4)
    assert float(object_keypoint_loss(off, torch.zeros(3, 3, 8, 16))) == 0.0


def test_object_keypoint_loss_needs_keypoints(datasets_dir, tmp_path):
    with pytest.raises(ConfigError, match=r"train.object_keypoint_weight: 1.0, but the cnn encoder has no keypoints"):
        train_model(
            name="lstm", method="proposed", seed=0, model_cfg=tiny_model_config("lstm", encoder="cnn"),
            train_cfg=TrainConfig(max_epochs=1, object_keypoint_weight=1.0), trainer_cfg=TrainerConfig(),
            train_path=datasets_dir / "proposed.npz", val_path=datasets_dir / "test.npz", out_dir=tmp_path / "cnn",
        )
    assert not (tmp_path / "cnn").exists()
