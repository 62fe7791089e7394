"""models.<name>.memory_steps: a recurrent state that starts afresh every H steps, in training and at run time."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from movgrasp.errors import ConfigError
from movgrasp.models import build_model
from movgrasp.models.networks import model_config_from_mapping

from tiny_data import assert_policy_steps_as_forward, make_dataset, tiny_model_config

H = 3  # the tiny sequences have 20 steps: six windows and a short last one


def _model(kind: str, memory_steps: int, seed: int = 0):
    torch.manual_seed(seed)
    return build_model(dataclasses.replace(tiny_model_config(kind), memory_steps=memory_steps)).eval()


def _inputs(model, ds, ids):
    images = torch.from_numpy(ds.frames).permute(0, 3, 1, 2).float() / 255
    with torch.no_grad():
        features = model.encode(images)[torch.from_numpy(ds.frame_index[ids]).long()]
    return features, torch.from_numpy(ds.joints[ids]).float()


@pytest.mark.parametrize("kind", ["lstm", "gru"])
def test_each_window_of_the_sequence_runs_from_a_zero_state(kind):
    model, ds = _model(kind, H), make_dataset()
    assert model.velocity_gain == 0.0 and ds.length % H != 0  # f_t and a_t only; a short last window
    features, joints = _inputs(model, ds, [0, 2])
    free = build_model(dataclasses.replace(model.cfg, memory_steps=0)).eval()
    free.load_state_dict(model.state_dict())
    with torch.no_grad():
        got, _ = model.forward_parallel(features, joints)
        for start in range(0, ds.length, H):
            window = slice(start, start + H)
            want, _ = free.forward_parallel(features[:, window], joints[:, window])  # the window alone
            torch.testing.assert_close(got[:, window], want)


@pytest.mark.parametrize("kind", ["lstm", "gru"])
def test_the_output_forgets_inputs_older_than_the_memory(kind):
    model, ds = _model(kind, H), make_dataset()
    features, joints = _inputs(model, ds, [1])
    changed = joints.clone()
    changed[:, 1] += 0.5  # a different joint input at step 1, inside the first window [0, H)
    with torch.no_grad():
        a, _ = model.forward_parallel(features, joints)
        b, _ = model.forward_parallel(features, changed)
    assert not torch.allclose(a[:, 1:H], b[:, 1:H])  # remembered within its window
    torch.testing.assert_close(a[:, H:], b[:, H:])  # forgotten from the next window on
    with torch.no_grad():
        full = build_model(dataclasses.replace(model.cfg, memory_steps=0)).eval()
        full.load_state_dict(model.state_dict())
        c, _ = full.forward_parallel(features, joints)
        d, _ = full.forward_parallel(features, changed)
    assert not torch.allclose(c[:, H:], d[:, H:])  # the paper's model remembers it


@pytest.mark.parametrize("kind", ["lstm", "gru"])
def test_the_run_time_policy_resets_its_state_where_training_did(tmp_path, kind):
    assert_policy_steps_as_forward(tmp_path / "p.ckpt", _model(kind, H), make_dataset())


def test_the_paper_value_leaves_the_checkpoint_unchanged_and_bad_values_are_refused():
    assert "memory_steps" not in tiny_model_config("lstm").to_dict()
    assert dataclasses.replace(tiny_model_config("lstm"), memory_steps=10).to_dict()["memory_steps"] == 10
    base = tiny_model_config("lstm").to_dict()
    for value, kind in ((-1, "lstm"), (2.5, "lstm"), (True, "gru"), (10, "tdnn"), (10, "ffn")):
        with pytest.raises(ConfigError, match=r"^models\.m\.memory_steps: "):
            model_config_from_mapping({**base, "kind": kind, "memory_steps": value}, key="models.m")

