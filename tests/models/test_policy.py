"""Policy: step-by-step control equals the batched forward; checkpoints are validated, never executed."""

from __future__ import annotations

import dataclasses
import json
import pathlib
from pathlib import Path

import numpy as np
import pytest
import torch

from movgrasp.errors import CheckpointError, DataFormatError
from movgrasp.models import JointNormalizer, Policy, build_model, save_checkpoint
from movgrasp.models.checkpoint import checkpoint_meta
from movgrasp.models.networks import MODEL_KINDS

from tiny_data import make_dataset, tiny_model_config


def write_checkpoint(path: Path, kind: str = "lstm", joint_input: str = "measured", seed: int = 0):
    torch.manual_seed(seed)
    cfg = tiny_model_config(kind)
    model = build_model(cfg)
    ds = make_dataset()
    normalizer = JointNormalizer.fit([ds.joints, ds.commands], [ds.mask, ds.mask])
    meta = checkpoint_meta(
        name=kind, method="proposed", seed=seed, model_config=cfg, train_config={}, joint_input=joint_input, normalizer=normalizer
    )
    save_checkpoint(path, model, meta)
    return model.eval(), normalizer, ds


def reference(model, normalizer, ds, ids, mixing=1.0):
    """The model's whole-sequence forward on sequences ``ids``, in real units."""
    with torch.no_grad():
        images = torch.from_numpy(ds.frames).permute(0, 3, 1, 2).float() / 255
        features = model.encode(images)[torch.from_numpy(ds.frame_index[ids]).long()]
        joints = normalizer.normalize(torch.from_numpy(ds.joints[ids]))
        out = model(features, joints, mixing=mixing)
    return normalizer.denormalize(out.joints).numpy(), out.states.numpy()


@pytest.mark.parametrize("kind", MODEL_KINDS)
@pytest.mark.parametrize("mixing", [1.0, 0.5])
def test_step_over_sequence_equals_batched_forward(tmp_path, kind, mixing):
    model, normalizer, ds = write_checkpoint(tmp_path / "p.ckpt", kind)
    policy = Policy.from_checkpoint(tmp_path / "p.ckpt", expected_kind=kind, input_mixing=mixing)
    ids = [0, 3]
    want, want_states = reference(model, normalizer, ds, ids, mixing)
    policy.reset(batch_size=2)
    got, states = [], []
    for t in range(ds.length):
        command = policy.step(ds.frames[ds.frame_index[ids, t]], ds.joints[ids, t])
        assert command.dtype == np.float32 and command.shape == (2, 5)
        got.append(command)
        states.append(policy.state)
    np.testing.assert_allclose(np.stack(got, 1), want, atol=1e-5, rtol=1e-4)
    np.testing.assert_allclose(np.stack(states, 1), want_states, atol=1e-5, rtol=1e-4)


def test_unbatched_step_and_reset(tmp_path):
    model, normalizer, ds = write_checkpoint(tmp_path / "p.ckpt")
    policy = Policy.from_checkpoint(tmp_path / "p.ckpt")
    assert policy.image_shape == (64, 128, 3) and policy.joint_dim == 5
    assert policy.name == "lstm" and policy.method == "proposed"
    want, _ = reference(model, normalizer, ds, [1])
    for _ in range(2):  # reset gives the same trial again
        policy.reset()
        first = policy.step(ds.frames[ds.frame_index[1, 0]], ds.joints[1, 0])
        second = policy.step(ds.frames[ds.frame_index[1, 1]], ds.joints[1, 1])
        assert first.shape == (5,) and policy.state.shape == (1, 12)
        np.testing.assert_allclose(np.stack([first, second]), want[0, :2], atol=1e-5, rtol=1e-4)


def test_previous_command_input_feeds_own_prediction(tmp_path):
    model, normalizer, ds = write_checkpoint(tmp_path / "p.ckpt", joint_input="previous_command")
    policy = Policy.from_checkpoint(tmp_path / "p.ckpt")
    want, _ = reference(model, normalizer, ds, [2], mixing=0.0)  # from t = 1 the input is the prediction
    got = [policy.step(ds.frames[ds.frame_index[2, t]], ds.joints[2, t] + (0 if t == 0 else 9.0)) for t in range(ds.length)]
    np.testing.assert_allclose(np.stack(got), want[0], atol=1e-5, rtol=1e-4)


def test_step_refuses_bad_input(tmp_path):
    write_checkpoint(tmp_path / "p.ckpt")
    policy = Policy.from_checkpoint(tmp_path / "p.ckpt")
    with pytest.raises(DataFormatError, match=r"image: expected uint8 \[64, 128, 3\]"):
        policy.step(np.zeros((32, 64, 3), np.uint8), np.zeros(5, np.float32))
    with pytest.raises(DataFormatError, match=r"joints: expected \[5\]"):
        policy.step(np.zeros((64, 128, 3), np.uint8), np.zeros(4, np.float32))
    with pytest.raises(DataFormatError, match=r"reset\(batch_size=1\)"):
        policy.step(np.zeros((2, 64, 128, 3), np.uint8), np.zeros((2, 5), np.float32))
    with pytest.raises(DataFormatError, match=r"joints: NaN"):
        policy.step(np.zeros((64, 128, 3), np.uint8), np.full(5, np.nan, np.float32))


class _Payload:
    """Pickles to a call that creates a file: loading must refuse it, not run it."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (self.marker,))


def test_tampered_checkpoint_is_refused_not_executed(tmp_path):
    write_checkpoint(tmp_path / "p.ckpt")
    data = torch.load(tmp_path / "p.ckpt", weights_only=True)
    marker = tmp_path / "executed"
    data["movgrasp"]["hook"] = _Payload(marker)
    torch.save(data, tmp_path / "evil.ckpt")
    with pytest.raises(CheckpointError, match=r"evil.ckpt: refused: the file holds objects other than tensors"):
        Policy.from_checkpoint(tmp_path / "evil.ckpt")
    assert not marker.exists()


def _edit(tmp_path: Path, edit) -> Path:
    write_checkpoint(tmp_path / "p.ckpt")
    data = torch.load(tmp_path / "p.ckpt", weights_only=True)
    edit(data)
    torch.save(data, tmp_path / "edited.ckpt")
    return tmp_path / "edited.ckpt"


def test_checkpoint_missing_meta_key(tmp_path):
    path = _edit(tmp_path, lambda d: d["movgrasp"].pop("normalization"))
    with pytest.raises(CheckpointError, match=r"edited.ckpt: key 'movgrasp.normalization' is missing"):
        Policy.from_checkpoint(path)


def test_checkpoint_missing_weight(tmp_path):
    path = _edit(tmp_path, lambda d: d["state_dict"].pop("model.head.bias"))
    with pytest.raises(CheckpointError, match=r"edited.ckpt: key 'state_dict.model.head.bias' is missing"):
        Policy.from_checkpoint(path)


def test_checkpoint_wrong_shape(tmp_path):
    def grow(d):
        d["state_dict"]["model.head.bias"] = torch.zeros(7)

    with pytest.raises(CheckpointError, match=r"key 'state_dict.model.head.bias' has shape \(7,\)"):
        Policy.from_checkpoint(_edit(tmp_path, grow))


def test_checkpoint_of_another_kind(tmp_path):
    write_checkpoint(tmp_path / "g.ckpt", kind="gru")
    with pytest.raises(CheckpointError, match=r"g.ckpt: key 'movgrasp.model_kind' is 'gru', expected a 'lstm' checkpoint"):
        Policy.from_checkpoint(tmp_path / "g.ckpt", expected_kind="lstm")


def test_checkpoint_config_disagrees_with_weights(tmp_path):
    def relabel(d):
        cfg = json.loads(d["movgrasp"]["model_config"])
        d["movgrasp"]["model_config"] = json.dumps({**cfg, "kind": "gru"})
        d["movgrasp"]["model_kind"] = "gru"

    with pytest.raises(CheckpointError, match=r"key 'state_dict.model.rnn.weight_ih_l0' has shape"):
        Policy.from_checkpoint(_edit(tmp_path, relabel))


def test_missing_and_truncated_checkpoint(tmp_path):
    with pytest.raises(CheckpointError, match=r"none.ckpt: checkpoint not found"):
        Policy.from_checkpoint(tmp_path / "none.ckpt")
    write_checkpoint(tmp_path / "p.ckpt")
    (tmp_path / "cut.ckpt").write_bytes((tmp_path / "p.ckpt").read_bytes()[:500])
    with pytest.raises(CheckpointError, match=r"cut.ckpt: not a readable torch checkpoint"):
        Policy.from_checkpoint(tmp_path / "cut.ckpt")


def test_model_config_round_trip(tmp_path):
    write_checkpoint(tmp_path / "p.ckpt", kind="tdnn")
    policy = Policy.from_checkpoint(tmp_path / "p.ckpt")
    assert policy.checkpoint.model_config == dataclasses.replace(tiny_model_config("tdnn"))
