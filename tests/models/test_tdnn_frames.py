"""models.tdnn.frames: a time-delay net reading the last K frames, in training and at run time."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from movgrasp.errors import ConfigError
from movgrasp.models import JointNormalizer, Policy, build_model, save_checkpoint
from movgrasp.models.checkpoint import checkpoint_meta
from movgrasp.models.networks import model_config_from_mapping

from tiny_data import make_dataset, tiny_model_config


def _inputs(model, ds, ids):
    images = torch.from_numpy(ds.frames).permute(0, 3, 1, 2).float() / 255
    with torch.no_grad():
        features = model.encode(images)[torch.from_numpy(ds.frame_index[ids]).long()]
    return features, torch.from_numpy(ds.joints[ids]).float()


def test_a_tdnn_of_k_frames_reads_the_last_k_frames_and_its_policy_steps_alike(tmp_path):
    torch.manual_seed(0)
    cfg = dataclasses.replace(tiny_model_config("tdnn"), frames=4)
    model, ds = build_model(cfg).eval(), make_dataset()
    features, joints = _inputs(model, ds, [0, 2])
    changed = features.clone()
    changed[:, 5] += 0.3  # a different frame 5: seen by the outputs at steps 5..8 only
    with torch.no_grad():
        a, _ = model.forward_parallel(features, joints)
        b, _ = model.forward_parallel(changed, joints)
    assert torch.allclose(a[:, :5], b[:, :5]) and torch.allclose(a[:, 9:], b[:, 9:])
    assert not any(torch.allclose(a[:, t], b[:, t]) for t in range(5, 9))
    normalizer = JointNormalizer.fit([ds.joints, ds.commands], [ds.mask, ds.mask])
    meta = checkpoint_meta(name="tdnn", method="proposed", seed=0, model_config=cfg, train_config={},
                           joint_input="measured", normalizer=normalizer)
    save_checkpoint(tmp_path / "p.ckpt", model, meta)
    policy = Policy.from_checkpoint(tmp_path / "p.ckpt", expected_kind="tdnn", input_mixing=1.0)
    ids = [0, 3]
    images = torch.from_numpy(ds.frames).permute(0, 3, 1, 2).float() / 255
    with torch.no_grad():
        feats = model.encode(images)[torch.from_numpy(ds.frame_index[ids]).long()]
        want = normalizer.denormalize(model(feats, normalizer.normalize(torch.from_numpy(ds.joints[ids]))).joints).numpy()
    policy.reset(batch_size=2)
    got = np.stack([policy.step(ds.frames[ds.frame_index[ids, t]], ds.joints[ids, t]) for t in range(ds.length)], 1)
    np.testing.assert_allclose(got, want, atol=1e-5, rtol=1e-4)


def test_the_paper_frames_leave_the_checkpoint_unchanged_and_bad_frames_are_refused():
    assert "frames" not in tiny_model_config("tdnn").to_dict()
    base = tiny_model_config("tdnn").to_dict()
    for value, kind in ((1, "tdnn"), (2.0, "tdnn"), (3, "lstm"), (3, "ffn")):
        with pytest.raises(ConfigError, match=r"^models\.m\.frames: "):
            model_config_from_mapping({**base, "kind": kind, "frames": value}, key="models.m")
