"""models.tdnn.frames: a time-delay net reading the last K frames, in training and at run time."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from movgrasp.errors import ConfigError
from movgrasp.models import build_model
from movgrasp.models.networks import model_config_from_mapping

from tiny_data import assert_policy_steps_as_forward, make_dataset, tiny_model_config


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
    assert_policy_steps_as_forward(tmp_path / "p.ckpt", model, ds)


def test_the_paper_frames_leave_the_checkpoint_unchanged_and_bad_frames_are_refused():
    assert "frames" not in tiny_model_config("tdnn").to_dict()
    base = tiny_model_config("tdnn").to_dict()
    for value, kind in ((1, "tdnn"), (2.0, "tdnn"), (3, "lstm"), (3, "ffn")):
        with pytest.raises(ConfigError, match=r"^models\.m\.frames: "):
            model_config_from_mapping({**base, "kind": kind, "frames": value}, key="models.m")
